"""Computed torque with the nominal model: the model-based baseline of the robustness lab.

    τ_k = M̂(q_k) (q̈_d,k − K_d ε̇_k − K_p ε_k) + ĥ(q_k, q̇_k),       ĥ = Ĉ(q, q̇) q̇ + Ĝ(q) + D̂ q̇

(the inverse dynamics, or computed torque, law of robot control texts, e.g. Siciliano et al.,
*Robotics: Modelling, Planning and Control*, Springer 2009, §8.5.2). With an exact model
and a continuous law it makes the error obey ε̈ + K_d ε̇ + K_p ε = 0; the defaults
K_p = 25, K_d = 10 are TDC's (critically damped at 5 rad/s), so the two laws differ only in
where the inverse dynamics comes from: the model here, the time delay estimate in TDC.

**The model and its stated error.** The model is the arm the plant simulates
(:func:`anat_control.arms.load_arm`: ANAT-3 in closed form, or the MuJoCo model of the file),
*without* the perturbations of the run (payload, added friction, eq. (31) disturbance, sensor
noise): those are what a nominal model does not know. Its error is one number e
(``model_error``): every inertial parameter of the model is multiplied by (1 + e), i.e.

* ANAT-3: the link masses, the armatures and the axial inertias (so every lumped coefficient,
  hence M, C and G, is exactly (1 + e) times the nominal one);
* a MuJoCo arm: every body's mass and inertia tensor and every joint's armature (the same:
  M̂ = (1 + e) M, Ĉ = (1 + e) C, Ĝ = (1 + e) G, because the rigid-body terms are linear in the
  inertial parameters); the file's joint damping D is modelled as it is (not scaled), its
  friction loss (a constraint in MuJoCo) is not modelled.

e = 0 is the exact nominal model; e = 0.1 overestimates every mass and inertia by 10 %.

**Offline only.** The law needs the arm model in the loop, which the controller node does not
have: it is not a registry law (no ``law: ct``) and runs only offline, in the closed loop of
:func:`anat_control.sim.simulate.simulate` (:func:`anat_control.tuning.robustness.
simulate_computed_torque`). Its interface is that of :class:`~anat_control.laws.TdeLaw` as
that loop uses it (``update``, ``signals``, ``reset``); it keeps no state but the last sample
time.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
import math

import numpy as np

from ..arms import load_arm, model_path
from ..arms.base import per_joint_array
from . import LawError

NAME = 'ct'


@dataclass(frozen=True)
class ComputedTorqueSettings:
    """Gains and model error of the computed torque law.

    Attributes
    ----------
    kp : 1/s², one number or one per joint (default 25, TDC's K_p).
    kd : 1/s, one number or one per joint (default 10, TDC's K_d).
    model_error : e, every inertial parameter of the model × (1 + e); > −1 (default 0).
    """

    kp: object = 25.0
    kd: object = 10.0
    model_error: float = 0.0

    def __post_init__(self):
        error = self.model_error
        if isinstance(error, bool) or not isinstance(error, (int, float)) \
                or not (math.isfinite(error) and error > -1.0):
            raise ValueError(f'model_error must be a finite number > -1, got {error!r}')

    def gains(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(K_p, K_d) as arrays of n, validated (finite, >= 0)."""
        return per_joint_array('kp', self.kp, n), per_joint_array('kd', self.kd, n)

    def to_dict(self) -> dict:
        return {k: (np.asarray(v).tolist() if not isinstance(v, (int, float)) else v)
                for k, v in asdict(self).items()}


class NominalModel:
    """M̂(q) and ĥ(q, q̇) of an arm, every inertial parameter × (1 + ``model_error``).

    Parameters
    ----------
    arm : str
        ``anat3``, ``ur5e``, ``panda`` or a URDF/MJCF file: the arm the plant simulates.
    model_error : float
        e > −1 (see the module docstring for exactly what it scales).

    The model is an instance of its own (for MuJoCo a second ``MujocoArm`` with its own
    ``MjData``), never the plant's: evaluating it does not touch the simulated state.
    """

    def __init__(self, arm: str = 'anat3', model_error: float = 0.0):
        ComputedTorqueSettings(model_error=model_error)  # validates the error
        self.arm_name = arm
        self.model_error = float(model_error)
        scale = 1.0 + self.model_error
        if model_path(arm) is None:
            from ..arms.anat3 import Anat3, ArmParameters

            nominal = ArmParameters()
            self._anat3 = Anat3(ArmParameters(
                **{**nominal.to_dict(),
                   'link_masses': tuple(np.multiply(nominal.link_masses, scale)),
                   'armature': tuple(np.multiply(nominal.armature, scale)),
                   'axial_inertia': tuple(np.multiply(nominal.axial_inertia, scale))}))
            self._mujoco = None
            self.n_joints = 3
            self._damping = np.zeros(3)  # ANAT-3's nominal friction is none
        else:
            import mujoco

            self._anat3 = None
            self._mujoco = load_arm(arm)  # nominal: no perturbation
            model = self._mujoco.model
            model.body_mass[:] *= scale
            model.body_inertia[:] *= scale
            model.dof_armature[:] *= scale
            mujoco.mj_setConst(model, mujoco.MjData(model))
            self.n_joints = self._mujoco.n_joints
            self._damping = model.dof_damping.copy()

    def mass_matrix(self, q) -> np.ndarray:
        """M̂(q) = (1 + e) M(q), (n, n)."""
        if self._anat3 is not None:
            return self._anat3.mass_matrix(q)
        return self._mujoco.mass_matrix(q)

    def bias(self, q, dq) -> np.ndarray:
        """ĥ(q, q̇) = Ĉ(q, q̇) q̇ + Ĝ(q) + D q̇ (D: the model's joint damping; ANAT-3: none)."""
        dq = np.asarray(dq, dtype=float)
        if self._anat3 is not None:
            return bias_force(self._anat3, q, dq)
        return self._mujoco.bias(q, dq) + self._damping * dq


def bias_force(model, q, dq) -> np.ndarray:
    """C(q, q̇) q̇ + G(q) of eq. (1) of an arm model that has no ``bias`` method of its own.

    ``model`` is an :class:`~anat_control.arms.anat3.Anat3` (its closed-form C and G), an
    :class:`~anat_control.arms.anat3.Anat3Arm`, or any arm with ``bias(q, dq)`` (MuJoCo arms).
    """
    if hasattr(model, 'bias'):
        return np.asarray(model.bias(q, dq), dtype=float)
    inner = getattr(model, 'model', model)  # Anat3Arm keeps its Anat3 as .model
    dq = np.asarray(dq, dtype=float)
    return inner.coriolis_matrix(q, dq) @ dq + inner.gravity(q)


class ComputedTorqueLaw:
    """τ = M̂(q)(q̈_d − K_d ε̇ − K_p ε) + ĥ(q, q̇), with the interface of ``TdeLaw``.

    Parameters
    ----------
    model : NominalModel or ArmModel-like
        Anything with ``mass_matrix(q)`` and ``bias(q, dq)`` (or an ANAT-3 model, see
        :func:`bias_force`); its joint count sets the law's.
    settings : ComputedTorqueSettings, optional
        The gains (model_error is the model's business: it is recorded, not applied here).
    """

    name = NAME

    def __init__(self, model, settings: ComputedTorqueSettings | None = None):
        self.model = model
        self.settings = settings or ComputedTorqueSettings()
        n = getattr(model, 'n_joints', None)
        if n is None:
            n = model.mass_matrix(np.zeros(3)).shape[0]
        self.n_joints = int(n)
        self._kp, self._kd = self.settings.gains(self.n_joints)
        self._signals = {name: np.full(self.n_joints, math.nan)
                         for name in ('tau', 'eps', 'sigma', 'S', 'h_hat')}
        self.reset()

    def reset(self) -> None:
        """Forget the last sample time (the law has no other state)."""
        self._t_prev = None
        self.samples = 0

    def update(self, t, q, dq, q_d, dq_d, ddq_d, effort=None) -> np.ndarray:
        """Torque for the sample at time t (s), shape (n,); ``effort`` (the torque a driver
        reports, which a TDE law takes) is not used: the model gives the torque.

        Raises
        ------
        LawError
            For a non-finite input, a time not after the previous sample, or a non-finite
            torque; the law's state (the last sample time) is then unchanged.
        """
        n = self.n_joints
        arrays = []
        for label, value in (('q', q), ('dq', dq), ('q_d', q_d), ('dq_d', dq_d),
                             ('ddq_d', ddq_d)):
            array = np.asarray(value, dtype=float)
            if array.shape != (n,):
                raise LawError(f'{label} must have {n} values, got shape {array.shape}')
            arrays.append(array)
        q, dq, q_d, dq_d, ddq_d = arrays
        t = float(t)
        if not (math.isfinite(t) and all(np.all(np.isfinite(a)) for a in arrays)):
            raise LawError(f'sample at t={t:.9g} s refused: a non-finite input (state or '
                           f'reference)')
        if self._t_prev is not None and not t > self._t_prev:
            raise LawError(f'sample at t={t:.9g} s refused: a sample time not after the '
                           f'previous one')
        eps, deps = q - q_d, dq - dq_d
        h_hat = self.model.bias(q, dq) if hasattr(self.model, 'bias') \
            else bias_force(self.model, q, dq)
        tau = self.model.mass_matrix(q) @ (ddq_d - self._kd * deps - self._kp * eps) + h_hat
        if not np.all(np.isfinite(tau)):
            raise LawError(f'sample at t={t:.9g} s refused: a non-finite torque')
        self._t_prev = t
        self.samples += 1
        self._signals = {'tau': tau.copy(), 'eps': eps, 'sigma': np.full(n, math.nan),
                         'S': np.full(n, math.nan), 'h_hat': np.asarray(h_hat, dtype=float)}
        return tau

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The last sample's τ, ε, ĥ (as ``h_hat``); σ and S are NaN (copies)."""
        return {name: value.copy() for name, value in self._signals.items()}


def make_computed_torque(arm: str = 'anat3',
                         settings: ComputedTorqueSettings | None = None) -> ComputedTorqueLaw:
    """The law with its nominal model of ``arm`` and the settings' model error."""
    settings = settings or ComputedTorqueSettings()
    return ComputedTorqueLaw(NominalModel(arm, settings.model_error), settings)


__all__ = ['NAME', 'ComputedTorqueLaw', 'ComputedTorqueSettings', 'NominalModel',
           'bias_force', 'make_computed_torque']
