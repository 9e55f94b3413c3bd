"""ANAT-3, the documented stand-in for the paper's 3-DOF ANAT arm (docs/method.md, "ANAT-3").

The rigid-body model of eq. (1), ``M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + τ_d``, with
optional viscous and smooth Coulomb friction F and the disturbance τ_d of eq. (31).

Geometry: joint 1 turns about the vertical z axis; joints 2 and 3 turn about horizontal axes
parallel to y, so links 2 and 3 move in a vertical plane that joint 1 spins. Positive q2, q3
turn the links downwards (a right-handed rotation about +y takes +x towards −z). Because the
rods' principal axes lie along and across that plane, M has no coupling between joint 1 and
joints 2-3, and the whole model reduces to a handful of lumped coefficients (``coefficients``).

The kernels are compiled with numba, because the simulator evaluates them 8,000 times per
simulated second per plant (RK4 at 0.5 ms) and plain numpy costs microseconds per call.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math

import numba
import numpy as np

from ..settings import check_known_keys
from .base import ArmModel, ArmPerturbation
from .disturbance import disturbance_row as _disturbance

N_JOINTS = 3
#: The largest RK4 step (s) by default: eq. (31)'s 100 Hz term needs steps well below 10 ms.
MAX_STEP = 5e-4
JOINT_NAMES = ('joint1', 'joint2', 'joint3')


def _vector3(name: str, value, positive: bool = False) -> tuple[float, float, float]:
    array = np.asarray(value, dtype=float)
    if array.shape != (N_JOINTS,):
        raise ValueError(f'{name} must have {N_JOINTS} values, got {array.tolist()!r}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()!r}')
    if positive and np.any(array <= 0):
        raise ValueError(f'{name} must be > 0, got {array.tolist()!r}')
    if not positive and np.any(array < 0):
        raise ValueError(f'{name} must be >= 0, got {array.tolist()!r}')
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of ANAT-3 (defaults: the table of docs/offline.md, section 1).

    Every field can come from YAML (see :meth:`from_dict`); values are validated on creation.

    Attributes
    ----------
    link_lengths : m, links 1-3.
    link_masses : kg, uniform slender rods.
    armature : kg·m², reflected rotor inertia added on the diagonal of M.
    axial_inertia : kg·m², each rod about its own long axis.
    gravity : m/s², along −z.
    payload_mass : kg, a point mass at the tip of link 3.
    viscous_friction : N·m·s/rad per joint.
    coulomb_friction : N·m per joint, smoothed as ``f_c tanh(q̇ / coulomb_velocity)``.
    coulomb_velocity : rad/s, the smoothing width of the Coulomb term.
    """

    link_lengths: tuple[float, float, float] = (0.30, 0.40, 0.35)
    link_masses: tuple[float, float, float] = (2.0, 1.5, 1.0)
    armature: tuple[float, float, float] = (0.15, 0.25, 0.10)
    axial_inertia: tuple[float, float, float] = (1e-3, 1e-4, 1e-4)
    gravity: float = 9.81
    payload_mass: float = 0.0
    viscous_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_friction: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coulomb_velocity: float = 0.01

    def __post_init__(self):
        for name in ('link_lengths', 'link_masses'):
            object.__setattr__(self, name, _vector3(name, getattr(self, name), positive=True))
        for name in ('armature', 'axial_inertia', 'viscous_friction', 'coulomb_friction'):
            object.__setattr__(self, name, _vector3(name, getattr(self, name)))
        for name, low in (('gravity', 0.0), ('payload_mass', 0.0)):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= low):
                raise ValueError(f'{name} must be a finite number >= {low}, got {value!r}')
            object.__setattr__(self, name, value)
        if not (math.isfinite(self.coulomb_velocity) and self.coulomb_velocity > 0):
            raise ValueError(f'coulomb_velocity must be > 0, got {self.coulomb_velocity!r}')

    @classmethod
    def from_dict(cls, values: dict) -> ArmParameters:
        """Build from a mapping (e.g. YAML); unknown keys are refused by name."""
        check_known_keys(cls, values, 'arm parameter')
        return cls(**values)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def coefficients(self) -> np.ndarray:
        """The lumped coefficients the kernels use (layout: ``_C_*`` indices below)."""
        l1, l2, l3 = self.link_lengths
        m1, m2, m3 = self.link_masses
        del l1, m1  # link 1 lies on joint 1's axis: only its axial inertia matters
        transverse2 = m2 * l2**2 / 12.0
        transverse3 = m3 * l3**2 / 12.0
        mass3 = m3 + self.payload_mass  # link 3 and payload, lumped
        moment3 = m3 * l3 / 2.0 + self.payload_mass * l3  # first moment about joint 3
        inertia3 = m3 * (l3 / 2.0) ** 2 + transverse3 + self.payload_mass * l3**2
        coef = np.zeros(_N_COEF)
        coef[_C_M11] = self.armature[0] + self.axial_inertia[0]
        coef[_C_A2] = m2 * (l2 / 2.0) ** 2 + transverse2 + mass3 * l2**2
        coef[_C_IA2] = self.axial_inertia[1]
        coef[_C_B] = l2 * moment3
        coef[_C_J3] = inertia3
        coef[_C_IA3] = self.axial_inertia[2]
        coef[_C_ARM2] = self.armature[1]
        coef[_C_ARM3] = self.armature[2]
        coef[_C_G2] = self.gravity * (m2 * l2 / 2.0 + mass3 * l2)
        coef[_C_G3] = self.gravity * moment3
        coef[_C_VISC:_C_VISC + 3] = self.viscous_friction
        coef[_C_COUL:_C_COUL + 3] = self.coulomb_friction
        coef[_C_VS] = self.coulomb_velocity
        return coef


# Layout of the coefficient vector.
(_C_M11, _C_A2, _C_IA2, _C_B, _C_J3, _C_IA3, _C_ARM2, _C_ARM3, _C_G2, _C_G3) = range(10)
_C_VISC, _C_COUL, _C_VS = 10, 13, 16
_N_COEF = 17


@numba.njit(cache=True, inline='always')
def _terms(coef, q2, q3, w1, w2, w3):
    """Entries of M, C(q, q̇) q̇ and G for ANAT-3 (Christoffel symbols of M)."""
    s2, c2 = math.sin(q2), math.cos(q2)
    s3, c3 = math.sin(q3), math.cos(q3)
    s23 = s2 * c3 + c2 * s3
    c23 = c2 * c3 - s2 * s3
    a2, ia2, b, j3, ia3 = coef[1], coef[2], coef[3], coef[4], coef[5]
    m11 = coef[0] + a2 * c2 * c2 + ia2 * s2 * s2 + 2.0 * b * c2 * c23 + j3 * c23 * c23 \
        + ia3 * s23 * s23
    m22 = coef[6] + a2 + j3 + 2.0 * b * c3
    m23 = j3 + b * c3
    m33 = coef[7] + j3
    # ∂M11/∂q2 and ∂M11/∂q3; M22, M23 depend on q3 through b·cos q3.
    d12 = -2.0 * (a2 - ia2) * s2 * c2 - 2.0 * b * (s2 * c23 + c2 * s23) \
        - 2.0 * (j3 - ia3) * s23 * c23
    d13 = -2.0 * b * c2 * s23 - 2.0 * (j3 - ia3) * s23 * c23
    h = b * s3
    cqd1 = w1 * (d12 * w2 + d13 * w3)
    cqd2 = -0.5 * d12 * w1 * w1 - h * (2.0 * w2 * w3 + w3 * w3)
    cqd3 = -0.5 * d13 * w1 * w1 + h * w2 * w2
    g2 = -coef[8] * c2 - coef[9] * c23
    g3 = -coef[9] * c23
    return m11, m22, m23, m33, d12, d13, h, cqd1, cqd2, cqd3, g2, g3


@numba.njit(cache=True, inline='always')
def _friction(coef, j, w):
    return coef[10 + j] * w + coef[13 + j] * math.tanh(w / coef[16])


@numba.njit(cache=True, inline='always')
def _acceleration(coef, q2, q3, w1, w2, w3, u1, u2, u3):
    """q̈ for generalised forces u = τ + τ_d (friction is subtracted here)."""
    m11, m22, m23, m33, _, _, _, cqd1, cqd2, cqd3, g2, g3 = _terms(coef, q2, q3, w1, w2, w3)
    r1 = u1 - _friction(coef, 0, w1) - cqd1
    r2 = u2 - _friction(coef, 1, w2) - cqd2 - g2
    r3 = u3 - _friction(coef, 2, w3) - cqd3 - g3
    det = m22 * m33 - m23 * m23
    return r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m23 * r2) / det


# The RK4 kernels divide only by M's diagonal block entries, its 2×2 determinant and the
# Stribeck velocity, none of which can be zero for the validated parameters: numpy's error
# model (IEEE division, no zero test before each) gives the same bits ~10 % faster
# (bench/bench_lab.py, plant.numpy_over_python_error_model).
FAST_DIVISION = 'numpy'


@numba.njit(cache=True, error_model=FAST_DIVISION)
def rk4_hold(coef, q, dq, tau, t0, duration, max_step, disturbance_scale):
    """Advance (q, dq) in place over ``duration`` s with τ held, by RK4 steps ≤ ``max_step``.

    The step is ``duration / ceil(duration / max_step)``, so a control period is always an
    integer number of equal RK4 steps and the sample instant is hit exactly.
    """
    steps = max(1, int(math.ceil(duration / max_step - 1e-9)))
    dt = duration / steps
    x = np.empty(6)
    k = np.empty((4, 6))
    for step in range(steps):
        t = t0 + step * dt
        for stage in range(4):
            if stage == 0:
                ts, frac = t, 0.0
            elif stage == 3:
                ts, frac = t + dt, dt
            else:
                ts, frac = t + 0.5 * dt, 0.5 * dt
            for i in range(3):
                if stage == 0:
                    x[i], x[3 + i] = q[i], dq[i]
                else:
                    x[i] = q[i] + frac * k[stage - 1, i]
                    x[3 + i] = dq[i] + frac * k[stage - 1, 3 + i]
            a1, a2, a3 = _acceleration(
                coef, x[1], x[2], x[3], x[4], x[5],
                tau[0] + _disturbance(ts, disturbance_scale, 0),
                tau[1] + _disturbance(ts, disturbance_scale, 1),
                tau[2] + _disturbance(ts, disturbance_scale, 2))
            k[stage, 0], k[stage, 1], k[stage, 2] = x[3], x[4], x[5]
            k[stage, 3], k[stage, 4], k[stage, 5] = a1, a2, a3
        for i in range(3):
            q[i] += dt / 6.0 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
            dq[i] += dt / 6.0 * (k[0, 3 + i] + 2.0 * k[1, 3 + i] + 2.0 * k[2, 3 + i]
                                 + k[3, 3 + i])


#: |x| from which tanh(x) is ±1 exactly in double precision (1 − tanh(22) ≈ 1.6e-19, far below
#: half an ulp of 1; glibc's tanh returns ±1 from there on without computing).
_TANH_SATURATED = 22.0


@numba.njit(cache=True, inline='always')
def _friction_unrolled(coef, j, w):
    """:func:`_friction`, the same number, skipping what cannot change it: the tanh of a
    saturated argument is ±1, and a Coulomb coefficient of 0 adds a zero of w's sign, which
    leaves the viscous term as it is (signed zeros included)."""
    coulomb = coef[13 + j]
    if coulomb == 0.0:
        return coef[10 + j] * w
    x = w / coef[16]
    if x >= _TANH_SATURATED:
        smooth = 1.0
    elif x <= -_TANH_SATURATED:
        smooth = -1.0
    else:
        smooth = math.tanh(x)
    return coef[10 + j] * w + coulomb * smooth


@numba.njit(cache=True, inline='always')
def _derivative(coef, x1, x2, x3, x4, x5, tau, d0, d1, d2):
    """q̈ of one RK4 stage at positions (·, x1, x2), velocities (x3, x4, x5), τ + τ_d:
    :func:`_acceleration` with :func:`_friction_unrolled`, operation for operation."""
    m11, m22, m23, m33, _, _, _, cqd1, cqd2, cqd3, g2, g3 = _terms(coef, x1, x2, x3, x4, x5)
    r1 = tau[0] + d0 - _friction_unrolled(coef, 0, x3) - cqd1
    r2 = tau[1] + d1 - _friction_unrolled(coef, 1, x4) - cqd2 - g2
    r3 = tau[2] + d2 - _friction_unrolled(coef, 2, x5) - cqd3 - g3
    det = m22 * m33 - m23 * m23
    return r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m23 * r2) / det


@numba.njit(cache=True, error_model=FAST_DIVISION)
def rk4_hold_unrolled(coef, q, dq, tau, t0, duration, max_step, disturbance_scale):
    """:func:`rk4_hold`, the same arithmetic in the same order, written for speed.

    The four stages are unrolled into scalars (no stage arrays); τ_d of eq. (31), a
    function of time only, is evaluated once per distinct stage time (stages 2 and 3 share
    t + dt/2, and a step's last stage time t + dt is reused as the next step's first when
    the two are the same number); the Coulomb term's tanh is skipped where it cannot change
    the result (:func:`_friction_unrolled`). Every result is bit-identical to :func:`rk4_hold`'s
    (``test/test_montecarlo.py`` checks it); the Monte-Carlo loop of
    :mod:`anat_control.sim.montecarlo` uses it, where the RK4 is most of the cost.
    """
    steps = max(1, int(math.ceil(duration / max_step - 1e-9)))
    dt = duration / steps
    q0, q1, q2 = q[0], q[1], q[2]
    w0, w1, w2 = dq[0], dq[1], dq[2]
    cached_t = math.nan  # the time of the disturbance values held in d0, d1, d2
    d0 = d1 = d2 = 0.0
    for step in range(steps):
        t = t0 + step * dt
        if t != cached_t:
            d0 = _disturbance(t, disturbance_scale, 0)
            d1 = _disturbance(t, disturbance_scale, 1)
            d2 = _disturbance(t, disturbance_scale, 2)
        a0, a1, a2 = _derivative(coef, q1, q2, w0, w1, w2, tau, d0, d1, d2)
        k0 = (w0, w1, w2, a0, a1, a2)
        ts, frac = t + 0.5 * dt, 0.5 * dt
        d0 = _disturbance(ts, disturbance_scale, 0)
        d1 = _disturbance(ts, disturbance_scale, 1)
        d2 = _disturbance(ts, disturbance_scale, 2)
        x1, x2 = q1 + frac * k0[1], q2 + frac * k0[2]
        x3, x4, x5 = w0 + frac * k0[3], w1 + frac * k0[4], w2 + frac * k0[5]
        a0, a1, a2 = _derivative(coef, x1, x2, x3, x4, x5, tau, d0, d1, d2)
        k1 = (x3, x4, x5, a0, a1, a2)
        x1, x2 = q1 + frac * k1[1], q2 + frac * k1[2]
        x3, x4, x5 = w0 + frac * k1[3], w1 + frac * k1[4], w2 + frac * k1[5]
        a0, a1, a2 = _derivative(coef, x1, x2, x3, x4, x5, tau, d0, d1, d2)
        k2 = (x3, x4, x5, a0, a1, a2)
        ts, frac = t + dt, dt
        d0 = _disturbance(ts, disturbance_scale, 0)
        d1 = _disturbance(ts, disturbance_scale, 1)
        d2 = _disturbance(ts, disturbance_scale, 2)
        cached_t = ts
        x1, x2 = q1 + frac * k2[1], q2 + frac * k2[2]
        x3, x4, x5 = w0 + frac * k2[3], w1 + frac * k2[4], w2 + frac * k2[5]
        a0, a1, a2 = _derivative(coef, x1, x2, x3, x4, x5, tau, d0, d1, d2)
        k3 = (x3, x4, x5, a0, a1, a2)
        sixth = dt / 6.0
        q0 += sixth * (k0[0] + 2.0 * k1[0] + 2.0 * k2[0] + k3[0])
        q1 += sixth * (k0[1] + 2.0 * k1[1] + 2.0 * k2[1] + k3[1])
        q2 += sixth * (k0[2] + 2.0 * k1[2] + 2.0 * k2[2] + k3[2])
        w0 += sixth * (k0[3] + 2.0 * k1[3] + 2.0 * k2[3] + k3[3])
        w1 += sixth * (k0[4] + 2.0 * k1[4] + 2.0 * k2[4] + k3[4])
        w2 += sixth * (k0[5] + 2.0 * k1[5] + 2.0 * k2[5] + k3[5])
    q[0], q[1], q[2] = q0, q1, q2
    dq[0], dq[1], dq[2] = w0, w1, w2


@numba.njit(cache=True)
def _matrices(coef, q, dq):
    m11, m22, m23, m33, d12, d13, h, _, _, _, g2, g3 = _terms(coef, q[1], q[2], dq[0], dq[1],
                                                              dq[2])
    mass = np.zeros((3, 3))
    mass[0, 0], mass[1, 1], mass[1, 2], mass[2, 1], mass[2, 2] = m11, m22, m23, m23, m33
    w1, w2, w3 = dq[0], dq[1], dq[2]
    cor = np.zeros((3, 3))
    cor[0, 0] = 0.5 * (d12 * w2 + d13 * w3)
    cor[0, 1] = 0.5 * d12 * w1
    cor[0, 2] = 0.5 * d13 * w1
    cor[1, 0] = -0.5 * d12 * w1
    cor[1, 1] = -h * w3
    cor[1, 2] = -h * (w2 + w3)
    cor[2, 0] = -0.5 * d13 * w1
    cor[2, 1] = h * w2
    grav = np.array([0.0, g2, g3])
    return mass, cor, grav


@dataclass
class Anat3:
    """The ANAT-3 arm: M(q), C(q, q̇), G(q) and forward dynamics of eq. (1).

    Parameters
    ----------
    params : ArmParameters
    """

    params: ArmParameters = field(default_factory=ArmParameters)

    def __post_init__(self):
        self.coef = self.params.coefficients()

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), symmetric positive definite (Property 1)."""
        return _matrices(self.coef, _as3(q), np.zeros(3))[0]

    def coriolis_matrix(self, q, dq) -> np.ndarray:
        """C(q, q̇) from the Christoffel symbols of M, so that Ṁ − 2C is skew-symmetric."""
        return _matrices(self.coef, _as3(q), _as3(dq))[1]

    def gravity(self, q) -> np.ndarray:
        """G(q) = ∂V/∂q."""
        return _matrices(self.coef, _as3(q), np.zeros(3))[2]

    def friction(self, dq) -> np.ndarray:
        dq = _as3(dq)
        return np.array([_friction(self.coef, j, dq[j]) for j in range(N_JOINTS)])

    def forward_dynamics(self, q, dq, tau, tau_d=None) -> np.ndarray:
        """q̈ = M⁻¹ (τ + τ_d − C q̇ − G − F(q̇)), eq. (1)."""
        u = _as3(tau) + (0.0 if tau_d is None else _as3(tau_d))
        q, dq = _as3(q), _as3(dq)
        return np.array(_acceleration(self.coef, q[1], q[2], dq[0], dq[1], dq[2], *u))

    def kinetic_energy(self, q, dq) -> float:
        dq = _as3(dq)
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)

    def potential_energy(self, q) -> float:
        """V(q), zero with links 2-3 horizontal (gravity along −z)."""
        q = _as3(q)
        g2, g3 = self.coef[_C_G2], self.coef[_C_G3]
        return -g2 * math.sin(q[1]) - g3 * math.sin(q[1] + q[2])


class Anat3Arm(ArmModel):
    """ANAT-3 behind the arm interface: the closed-form model, advanced by :func:`rk4_hold`.

    Parameters
    ----------
    params : ArmParameters
        The nominal arm (default: the documented stand-in).
    perturbation : ArmPerturbation
        Payload and friction the controller does not know of; they set the fields of the same
        names in ``params`` (a point payload at the tip of link 3, viscous and smooth Coulomb
        friction per joint).
    max_step : float
        Largest RK4 step (s); a held interval is split into equal steps no longer than this.

    Notes
    -----
    ANAT-3 has no position, velocity or effort limits (the paper gives none): they are inf.
    """

    name = 'anat3'
    joint_names = JOINT_NAMES

    def __init__(self, params: ArmParameters | None = None,
                 perturbation: ArmPerturbation | None = None, max_step: float = MAX_STEP):
        params = params or ArmParameters()
        if perturbation is not None:
            viscous, coulomb = perturbation.friction(N_JOINTS)
            values = params.to_dict()
            values.update(payload_mass=perturbation.payload_mass,
                          viscous_friction=tuple(viscous), coulomb_friction=tuple(coulomb))
            scales = np.full(N_JOINTS, perturbation.mass_scale)
            scales[list(perturbation.wrist_joints(N_JOINTS))] *= perturbation.wrist_inertia_scale
            values.update(link_masses=tuple(np.multiply(values['link_masses'], scales)),
                          axial_inertia=tuple(np.multiply(values['axial_inertia'], scales)))
            armature = perturbation.armature_values(N_JOINTS)
            if armature is not None:
                values.update(armature=tuple(armature))
            params = ArmParameters(**values)
        if not (math.isfinite(max_step) and max_step > 0):
            raise ValueError(f'max_step must be > 0 s, got {max_step!r}')
        self.params = params
        self.model = Anat3(params)
        self.max_step = float(max_step)
        self.position_limits = np.tile([-math.inf, math.inf], (N_JOINTS, 1))
        self.velocity_limits = np.full(N_JOINTS, math.inf)
        self.effort_limits = np.full(N_JOINTS, math.inf)
        self._q = np.zeros(N_JOINTS)
        self._dq = np.zeros(N_JOINTS)

    @property
    def q(self) -> np.ndarray:
        return self._q.copy()

    @property
    def dq(self) -> np.ndarray:
        return self._dq.copy()

    def reset(self, q, dq) -> None:
        self._q = np.array(_as3(q), dtype=float)
        self._dq = np.array(_as3(dq), dtype=float)

    def advance(self, tau, t0: float, duration: float, disturbance_scale: float = 0.0) -> None:
        rk4_hold(self.model.coef, self._q, self._dq, np.asarray(tau, dtype=float), float(t0),
                 float(duration), self.max_step, float(disturbance_scale))

    def mass_matrix(self, q) -> np.ndarray:
        return self.model.mass_matrix(q)

    def gravity(self, q) -> np.ndarray:
        return self.model.gravity(q)

    def describe(self) -> dict:
        return {'model': 'ANAT-3 (closed form, documented stand-in for the paper\'s ANAT arm)',
                'integrator': f'RK4, step <= {self.max_step:g} s', 'joints': list(JOINT_NAMES),
                'total_mass_kg': float(sum(self.params.link_masses) + self.params.payload_mass),
                'parameters': self.params.to_dict()}


def _as3(value) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (N_JOINTS,):
        raise ValueError(f'expected {N_JOINTS} joint values, got shape {array.shape}')
    return array


def warm_up() -> None:
    """Compile (or load from numba's cache) the RK4 kernel now, not at the first step."""
    rk4_hold(ArmParameters().coefficients(), np.zeros(3), np.zeros(3), np.zeros(3), 0.0, 1e-3,
             MAX_STEP, 1.0)
