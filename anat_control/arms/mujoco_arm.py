"""Any rigid-body arm from a URDF or MJCF file, simulated with MuJoCo.

The arm is eq. (1), ``M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + τ_d``, with M, C and G from the
file's inertials (MuJoCo's M includes the joints' armature), F the file's joint damping and
friction loss (plus the ``robust`` scenario's friction, see :class:`ArmPerturbation`), gravity
as the file gives it (−z by default), and joint limits as MuJoCo's soft limit constraints.

The torque is applied as joint forces (``qfrc_applied``), clamped to the effort limits first
(MuJoCo does not clamp applied forces), and held over each control period: a period is
integrated in ``ceil(duration / max_step)`` equal physics steps, so every period is an integer
number of steps and the sample instant is hit exactly (the convention of
:func:`anat_control.arms.anat3.rk4_hold`). Same model, same inputs → bit-identical states.

Integrator: MuJoCo's ``implicitfast`` by default (semi-implicit Euler with the velocity-
dependent forces, e.g. joint damping, implicit: stable on light wrist links with damping, and
MuJoCo's recommended default). ``rk4`` (classic 4th order, as the ANAT-3 plant), ``implicit``
and ``euler`` can be chosen. Measured at the 1 ms step (``bench/bench_arms.py``, figures in
``bench/results/arms.json``): over a 2 s computed-torque run at 100 Hz on the Panda,
``implicitfast`` stays within 5.6e-4 rad of an RK4 run at a 10 µs step, RK4 within 1.5e-12 rad
(in a free fall of the 2-link test arm, 1 % against 6e-11 of the energy after 1 s); but RK4
evaluates the model four times a step: about 90 µs of CPU per 10 ms period on the Panda,
i.e. at most ~100x real time, against about 30 µs (over 300x) for ``implicitfast``.

What is refused, with the file named: a file that is missing, not XML, or that MuJoCo cannot
load (its message is given); a model with no joints, with free or ball joints (only hinge and
slide joints of a fixed-base serial or branched chain), or with an unnamed joint (joints are
mapped by name).
"""
from __future__ import annotations

import math
from pathlib import Path
import xml.etree.ElementTree as ET

import mujoco
import numba
import numpy as np

from .base import ArmModel, ArmPerturbation
from .disturbance import disturbance_row

#: Integrators by name (see the module docstring for the choice of the default).
INTEGRATORS = {
    'rk4': mujoco.mjtIntegrator.mjINT_RK4,
    'implicitfast': mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    'implicit': mujoco.mjtIntegrator.mjINT_IMPLICIT,
    'euler': mujoco.mjtIntegrator.mjINT_EULER,
}
DEFAULT_INTEGRATOR = 'implicitfast'

#: Where the payload goes: the first site, then the first body, of these names; else the
#: origin of the last body. (A URDF has no sites: its tool point is a link on a fixed joint,
#: kept as a body because the file is compiled with ``fusestatic`` off.)
TOOL_NAMES = ('tool', 'tip', 'tool0')

#: Name of the MJCF ``<custom><numeric>`` that holds the joints' velocity limits (rad/s or
#: m/s, one per joint): MJCF has no velocity limit of its own.
VELOCITY_LIMITS_NUMERIC = 'velocity_limits'

_JOINT_TYPE_NAMES = {
    int(mujoco.mjtJoint.mjJNT_FREE): 'free',
    int(mujoco.mjtJoint.mjJNT_BALL): 'ball',
    int(mujoco.mjtJoint.mjJNT_SLIDE): 'slide',
    int(mujoco.mjtJoint.mjJNT_HINGE): 'hinge',
}


@numba.njit(cache=True)
def _disturbance_table(t0, dt, steps, scale, n):
    """τ_d of eq. (31) at each physics step's start ``t0 + i dt``, (steps, n)."""
    table = np.empty((steps, n))
    for i in range(steps):
        t = t0 + i * dt
        for j in range(n):
            table[i, j] = disturbance_row(t, scale, j)
    return table


def _shown_path(path: Path) -> str:
    """A file of the package as ``anat_control/...`` (no machine's install path in the docs
    and results), any other file as given."""
    try:
        return str(path.resolve().relative_to(_PACKAGE_PARENT))
    except ValueError:
        return str(path)


_PACKAGE_PARENT = Path(__file__).resolve().parents[2]


def _finite(array: np.ndarray) -> bool:
    """Every entry finite (a sum of the Python floats: far cheaper than numpy for n ~ 7;
    it also flags values so huge that they add up to inf, which only a diverged state has)."""
    return math.isfinite(sum(array.tolist()))


def _steps(duration: float, max_step: float) -> int:
    """Equal steps of at most ``max_step`` in ``duration`` (as anat3's rk4_hold)."""
    return max(1, int(math.ceil(duration / max_step - 1e-9)))


class MujocoArm(ArmModel):
    """An arm from a URDF or MJCF file, advanced by MuJoCo with the torque held.

    Parameters
    ----------
    path : str or Path
        The URDF (root ``<robot>``) or MJCF (root ``<mujoco>``) file. Meshes are not needed:
        MuJoCo drops a URDF's visual meshes, and a model with inertials only is complete.
        ``package://`` URIs are not resolved by MuJoCo (give paths relative to the file).
    perturbation : ArmPerturbation, optional
        Payload at the tool point and friction added to the file's (``robust`` scenario);
        default none.
    max_step : float
        Largest physics step (s); a control period is split into equal steps of at most this.
    integrator : str
        One of :data:`INTEGRATORS`.
    name : str, optional
        The arm's name (default: the file's stem).

    The arm starts at rest at the file's first keyframe (e.g. the Panda's "ready" pose), else
    at q = 0.

    Attributes
    ----------
    joint_names, position_limits, velocity_limits, effort_limits : see :class:`ArmModel`.
    notes : list of str
        What was decided while loading (e.g. an asymmetric effort range taken at its smaller
        magnitude), shown by :meth:`describe`.
    """

    def __init__(self, path, perturbation: ArmPerturbation | None = None,
                 max_step: float = 1e-3, integrator: str = DEFAULT_INTEGRATOR,
                 name: str | None = None):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f'arm model file {str(path)!r} does not exist '
                                    f'(or is not a file)')
        self._setup(path.read_bytes(), _shown_path(path), path, perturbation, max_step,
                    integrator, name or path.stem)

    @classmethod
    def from_string(cls, xml: str, perturbation: ArmPerturbation | None = None,
                    max_step: float = 1e-3, integrator: str = DEFAULT_INTEGRATOR,
                    name: str = 'arm') -> MujocoArm:
        """The arm from URDF or MJCF text (files it names resolve from the working dir)."""
        arm = cls.__new__(cls)
        arm._setup(xml.encode() if isinstance(xml, str) else bytes(xml), f'<string {name}>',
                   None, perturbation, max_step, integrator, name)
        return arm

    # --- loading ------------------------------------------------------------------------

    def _setup(self, text: bytes, source: str, path: Path | None,
               perturbation: ArmPerturbation, max_step: float, integrator: str, name: str):
        perturbation = ArmPerturbation() if perturbation is None else perturbation
        if not isinstance(perturbation, ArmPerturbation):
            raise TypeError(f'perturbation must be an ArmPerturbation, got '
                            f'{type(perturbation).__name__}')
        if not (isinstance(max_step, (int, float)) and math.isfinite(max_step)
                and max_step > 0):
            raise ValueError(f'max_step must be a finite number > 0 s, got {max_step!r}')
        if integrator not in INTEGRATORS:
            raise ValueError(f'unknown integrator {integrator!r}; known: '
                             f'{", ".join(INTEGRATORS)}')
        self.name = name
        self.source = source
        self.max_step = float(max_step)
        self.integrator = integrator
        self.perturbation = perturbation
        self.notes: list[str] = []

        try:
            root = ET.fromstring(text)
        except ET.ParseError as err:
            raise ValueError(f'arm model {source} is not an XML file: {err}') from None
        if root.tag not in ('robot', 'mujoco'):
            raise ValueError(f'arm model {source}: root element <{root.tag}> is neither URDF '
                             f'<robot> nor MJCF <mujoco>')
        self.format = 'urdf' if root.tag == 'robot' else 'mjcf'
        model = self._compile(text, source, path)
        self._model = model
        self._check_joints(model, source)
        self.joint_names = tuple(model.joint(j).name for j in range(model.njnt))
        self.joint_types = tuple(_JOINT_TYPE_NAMES[int(t)] for t in model.jnt_type)
        n = model.njnt

        self.position_limits = np.where(model.jnt_limited[:, None].astype(bool),
                                        model.jnt_range, [-np.inf, np.inf]).astype(float)
        self.effort_limits = self._effort_limits(model)
        self._negative_effort_limits = -self.effort_limits
        self.velocity_limits = self._velocity_limits(model, root, source)

        # The controller's torque is the only actuation: a file's actuators (e.g. position
        # servos) would otherwise add forces of their own at ctrl = 0.
        if model.nu:
            model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
            self.notes.append(f'{model.nu} actuator(s) of the file disabled: the torque is '
                              f'applied as joint forces')
        # A diverging simulation must show, not be silently reset to qpos0.
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        # No geom can touch another (inertials only, or viewing geoms with contype and
        # conaffinity 0): skip collision detection, which changes nothing but the cost.
        self.contacts = bool(np.any(model.geom_contype) or np.any(model.geom_conaffinity))
        if not self.contacts:
            model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        model.opt.integrator = INTEGRATORS[integrator]
        model.opt.timestep = self.max_step

        self._nominal = {'damping': model.dof_damping.copy(),
                         'frictionloss': model.dof_frictionloss.copy()}
        viscous, coulomb = perturbation.friction(n)
        model.dof_damping[:] += viscous
        model.dof_frictionloss[:] += coulomb
        self._data = mujoco.MjData(model)
        self._scratch = mujoco.MjData(model)  # for M(q) and G(q), leaves the state alone
        self.payload_body, self.payload_point = self._tool_point(model)
        if perturbation.changes_inertia:
            self._scale_inertia(model, perturbation)
        if perturbation.payload_mass > 0:
            self._add_point_mass(model, self.payload_body, self.payload_point,
                                 perturbation.payload_mass)
        if perturbation.changes_inertia or perturbation.payload_mass > 0:
            mujoco.mj_setConst(model, self._data)
        self._mass_buffer = np.zeros((n, n))
        start = next(iter(self.keyframes.values()), np.zeros(n))
        self.reset(start, np.zeros(n))

    def _compile(self, text: bytes, source: str, path: Path | None) -> mujoco.MjModel:
        try:
            spec = (mujoco.MjSpec.from_file(str(path)) if path is not None
                    else mujoco.MjSpec.from_string(text.decode()))
            if self.format == 'urdf':
                # Keep the links on fixed joints (tool0, tip, ...) as bodies: the payload's
                # tool point is one of them. Their masses weld to the parent as before.
                spec.compiler.fusestatic = False
            return spec.compile()
        except ValueError as err:
            hint = (' (MuJoCo does not resolve package:// URIs: use paths relative to the '
                    'file)' if b'package://' in text else '')
            raise ValueError(f'MuJoCo could not load arm model {source}: '
                             f'{str(err).strip()}{hint}') from None

    @staticmethod
    def _check_joints(model: mujoco.MjModel, source: str) -> None:
        if model.njnt == 0:
            raise ValueError(f'arm model {source} has no joints: an arm needs at least one '
                             f'hinge or slide joint')
        bad = [f'{model.joint(j).name or f"#{j}"} ({_JOINT_TYPE_NAMES[int(t)]})'
               for j, t in enumerate(model.jnt_type)
               if _JOINT_TYPE_NAMES[int(t)] in ('free', 'ball')]
        if bad:
            raise ValueError(f'arm model {source} has free or ball joints: {", ".join(bad)}; '
                             f'only hinge and slide joints of a fixed-base chain are supported')
        unnamed = [str(j) for j in range(model.njnt) if not model.joint(j).name]
        if unnamed:
            raise ValueError(f'arm model {source}: joint(s) #{", #".join(unnamed)} have no '
                             f'name (joints are mapped by name)')

    def _effort_limits(self, model: mujoco.MjModel) -> np.ndarray:
        """|τ| limits from ``actuatorfrcrange`` (a URDF's ``<limit effort>``); inf if none."""
        limits = np.full(model.njnt, np.inf)
        for j in range(model.njnt):
            if not model.jnt_actfrclimited[j]:
                continue
            low, high = model.jnt_actfrcrange[j]
            limits[j] = min(-low, high)
            if low != -high:
                self.notes.append(f'joint {self.joint_names[j]}: asymmetric effort range '
                                  f'[{low:g}, {high:g}], taken as ±{limits[j]:g}')
            if limits[j] < 0:
                raise ValueError(f'arm model {self.source}: joint {self.joint_names[j]} has '
                                 f'an effort range [{low:g}, {high:g}] that excludes 0')
        return limits

    def _velocity_limits(self, model: mujoco.MjModel, root: ET.Element,
                         source: str) -> np.ndarray:
        """From MJCF ``<custom><numeric name="velocity_limits">`` or URDF ``<limit velocity>``
        (MuJoCo keeps neither as a limit), else inf."""
        n = model.njnt
        limits = np.full(n, np.inf)
        numeric = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC,
                                     VELOCITY_LIMITS_NUMERIC)
        if numeric >= 0:
            values = model.numeric(numeric).data
            if values.shape == (1,):
                values = np.full(n, values[0])
            if values.shape != (n,) or not np.all(values > 0):
                raise ValueError(f'arm model {source}: custom numeric {VELOCITY_LIMITS_NUMERIC!r}'
                                 f' must hold one value > 0 or {n} (one per joint, in the order '
                                 f'{", ".join(self.joint_names)}), got {values.tolist()}')
            return values.astype(float)
        if self.format == 'urdf':
            index = {name: j for j, name in enumerate(self.joint_names)}
            for joint in root.iter('joint'):
                limit = joint.find('limit')
                j = index.get(joint.get('name'))
                if j is None or limit is None or limit.get('velocity') is None:
                    continue
                try:
                    value = float(limit.get('velocity'))
                except ValueError:
                    raise ValueError(f'arm model {source}: joint {joint.get("name")} has a '
                                     f'velocity limit {limit.get("velocity")!r} that is not '
                                     f'a number') from None
                if value > 0:  # URDF uses 0 for "not given" in practice
                    limits[j] = value
        return limits

    @staticmethod
    def _moving_ancestor(model: mujoco.MjModel, body: int) -> int:
        """The body itself if it has a joint, else its nearest ancestor that has one."""
        while body > 0 and model.body_dofnum[body] == 0:
            body = int(model.body_parentid[body])
        return body

    def _tool_point(self, model: mujoco.MjModel) -> tuple[int, np.ndarray]:
        """(moving body, point in its frame) where the payload goes (see :data:`TOOL_NAMES`)."""
        data = self._scratch
        mujoco.mj_kinematics(model, data)
        world = None
        for kind, obj in (('site', mujoco.mjtObj.mjOBJ_SITE), ('body', mujoco.mjtObj.mjOBJ_BODY)):
            for label in TOOL_NAMES:
                index = mujoco.mj_name2id(model, obj, label)
                if index < 0:
                    continue
                if kind == 'site':
                    holder, world = int(model.site_bodyid[index]), data.site_xpos[index].copy()
                else:
                    holder, world = index, data.xpos[index].copy()
                self.payload_at = f'{kind} {label!r}'
                break
            if world is not None:
                break
        if world is None:
            holder = model.nbody - 1
            world = data.xpos[holder].copy()
            self.payload_at = f'origin of the last body {model.body(holder).name!r}'
        body = self._moving_ancestor(model, holder)
        if body == 0:
            raise ValueError(f'arm model {self.source}: the tool point ({self.payload_at}) '
                             f'does not move with any joint')
        rotation = data.xmat[body].reshape(3, 3)
        return body, rotation.T @ (world - data.xpos[body])

    def _scale_inertia(self, model: mujoco.MjModel, perturbation: ArmPerturbation) -> None:
        """The perturbation's armature and link mass/inertia scales, in the compiled model."""
        n = self.n_joints
        armature = perturbation.armature_values(n)
        if armature is not None:
            model.dof_armature[:] = armature
        wrist = {int(model.jnt_dofadr[j]) for j in perturbation.wrist_joints(n)}
        for body in range(1, model.nbody):
            moving = self._moving_ancestor(model, body)
            if moving == 0:
                continue  # fixed to the world: moves with no joint
            scale = perturbation.mass_scale
            if int(model.body_dofadr[moving]) in wrist:
                scale *= perturbation.wrist_inertia_scale
            model.body_mass[body] *= scale
            model.body_inertia[body] *= scale

    @staticmethod
    def _add_point_mass(model: mujoco.MjModel, body: int, point: np.ndarray,
                        mass: float) -> None:
        """Add a point mass at ``point`` (body frame) to the body's mass, centre of mass and
        inertia (parallel-axis theorem), in the compiled model."""
        m0, c0 = float(model.body_mass[body]), model.body_ipos[body].copy()
        frame = np.zeros(9)
        mujoco.mju_quat2Mat(frame, model.body_iquat[body])
        frame = frame.reshape(3, 3)
        inertia0 = frame @ np.diag(model.body_inertia[body]) @ frame.T  # about c0, body axes
        total = m0 + mass
        centre = (m0 * c0 + mass * point) / total

        def shift(m, r):  # inertia of mass m at offset r from the new centre
            return m * (float(r @ r) * np.eye(3) - np.outer(r, r))

        inertia = inertia0 + shift(m0, c0 - centre) + shift(mass, point - centre)
        principal, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, axes.flatten())
        model.body_mass[body] = total
        model.body_ipos[body] = centre
        model.body_inertia[body] = np.maximum(principal, 0.0)
        model.body_iquat[body] = quat

    # --- state and stepping -------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        return self._data.qpos.copy()

    @property
    def dq(self) -> np.ndarray:
        return self._data.qvel.copy()

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (perturbation applied)."""
        return self._model

    @property
    def keyframes(self) -> dict[str, np.ndarray]:
        """The file's keyframes (e.g. a "ready" pose) as joint positions, by name."""
        model = self._model
        return {model.key(k).name or f'key{k}': model.key_qpos[k].copy()
                for k in range(model.nkey)}

    def _joint_vector(self, label: str, value) -> np.ndarray:
        array = np.asarray(value, dtype=float)
        if array.shape != (self.n_joints,) or not np.all(np.isfinite(array)):
            raise ValueError(f'{label} must be {self.n_joints} finite numbers (joints '
                             f'{", ".join(self.joint_names)}), got {np.asarray(value).tolist()!r}')
        return array

    def reset(self, q, dq) -> None:
        """Start over at ``q``, ``dq``: all of MuJoCo's state (solver warm start, time) too,
        so a run depends only on its inputs."""
        q, dq = self._joint_vector('q', q), self._joint_vector('dq', dq)
        mujoco.mj_resetData(self._model, self._data)
        self._data.qpos[:] = q
        self._data.qvel[:] = dq
        mujoco.mj_forward(self._model, self._data)

    def advance(self, tau, t0: float, duration: float, disturbance_scale: float = 0.0) -> None:
        """Hold ``tau`` (clamped to the effort limits) for ``duration`` s from ``t0``.

        The interval is ``ceil(duration / max_step)`` equal physics steps. With a
        ``disturbance_scale``, τ_d of eq. (31) is evaluated at each step's start and held
        over that step; without, the steps run in one MuJoCo call.
        """
        # The checks and the clamp are written out (not _joint_vector and clamp): with 10
        # physics steps a period costing ~30 µs, numpy's per-call overhead would be a third.
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n_joints,) or not _finite(tau):
            self._joint_vector('tau', tau)  # raises the message
        tau = np.minimum(np.maximum(tau, self._negative_effort_limits), self.effort_limits)
        if not (math.isfinite(duration) and duration >= 0):
            raise ValueError(f'duration must be a finite number >= 0 s, got {duration!r}')
        if duration == 0:
            return
        model, data = self._model, self._data
        steps = _steps(duration, self.max_step)
        dt = duration / steps
        model.opt.timestep = dt
        data.time = t0
        if disturbance_scale == 0:
            data.qfrc_applied[:] = tau
            mujoco.mj_step(model, data, nstep=steps)
        else:
            table = _disturbance_table(float(t0), dt, steps, float(disturbance_scale),
                                       self.n_joints)
            for i in range(steps):
                np.add(tau, table[i], out=data.qfrc_applied)
                mujoco.mj_step(model, data)
        if not (_finite(data.qpos) and _finite(data.qvel)):
            raise FloatingPointError(f'arm {self.name}: the simulation diverged between '
                                     f't = {t0:g} and {t0 + duration:g} s (state not finite)')

    # --- model quantities ---------------------------------------------------------------

    def _at(self, q, dq=None) -> mujoco.MjData:
        scratch = self._scratch
        scratch.qpos[:] = self._joint_vector('q', q)
        scratch.qvel[:] = 0.0 if dq is None else self._joint_vector('dq', dq)
        scratch.qfrc_applied[:] = 0.0
        mujoco.mj_forward(self._model, scratch)
        return scratch

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (n, n) including armature (Property 1), from ``mj_fullM``; the arm's own state
        is not touched."""
        scratch = self._scratch
        scratch.qpos[:] = self._joint_vector('q', q)
        # Only what M needs (positions, then the composite rigid bodies): a seventh of the
        # cost of mj_forward, for an M̄ taken from the model at every sample.
        mujoco.mj_kinematics(self._model, scratch)
        mujoco.mj_comPos(self._model, scratch)
        mujoco.mj_crb(self._model, scratch)
        mujoco.mj_fullM(self._model, scratch, self._mass_buffer)
        return self._mass_buffer.copy()

    def gravity(self, q) -> np.ndarray:
        """G(q) of eq. (1): MuJoCo's bias force at zero velocity (the torque that holds the
        arm still at ``q``, apart from the file's gravity compensation if any)."""
        return self._at(q).qfrc_bias.copy()

    def bias(self, q, dq) -> np.ndarray:
        """C(q, q̇) q̇ + G(q) of eq. (1)."""
        return self._at(q, dq).qfrc_bias.copy()

    def describe(self) -> dict:
        model = self._model
        bodies = {model.body(b).name or f'body{b}': float(model.body_mass[b])
                  for b in range(1, model.nbody)}
        moving = [b for b in range(1, model.nbody) if self._moving_ancestor(model, b) > 0]
        return {
            'model': 'mujoco',
            'name': self.name,
            'source': self.source,
            'format': self.format,
            'mujoco_version': mujoco.__version__,
            'integrator': self.integrator,
            'max_step_s': self.max_step,
            'joint_names': list(self.joint_names),
            'joint_types': list(self.joint_types),
            'gravity_m_s2': model.opt.gravity.tolist(),
            'total_mass_kg': float(sum(model.body_mass[b] for b in moving)),
            'body_masses_kg': bodies,
            'position_limits': self.position_limits.tolist(),
            'velocity_limits': self.velocity_limits.tolist(),
            'effort_limits': self.effort_limits.tolist(),
            'armature': model.dof_armature.tolist(),
            'damping': model.dof_damping.tolist(),
            'frictionloss': model.dof_frictionloss.tolist(),
            'damping_nominal': self._nominal['damping'].tolist(),
            'frictionloss_nominal': self._nominal['frictionloss'].tolist(),
            'perturbation': self.perturbation.to_dict(),
            'payload_at': f'{self.payload_at}, on body {model.body(self.payload_body).name!r}',
            'contacts': self.contacts,
            'keyframes': {name: q.tolist() for name, q in self.keyframes.items()},
            'notes': list(self.notes),
        }


def warm_up() -> None:
    """Compile (or load from numba's cache) the disturbance kernel now."""
    _disturbance_table(0.0, 1e-3, 2, 1.0, 3)
