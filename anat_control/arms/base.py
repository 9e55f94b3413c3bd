"""The arm interface: what the plant (offline and in the plant node) and the tuning tools need.

An arm is the rigid-body model of eq. (1), ``M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) = τ + τ_d``,
with joint names, limits and a state it advances with a torque held over an interval (the
zero-order hold of a sampled controller). Implementations:

* :class:`anat_control.arms.anat3.Anat3Arm`: the ANAT-3 stand-in in closed form (numba RK4);
* :class:`anat_control.arms.mujoco_arm.MujocoArm`: any URDF or MJCF file, through MuJoCo.

:func:`anat_control.arms.load_arm` builds either from a name or a file path. The perturbations
of the ``robust`` scenario (payload, friction) are given as an :class:`ArmPerturbation` when
the arm is built, so that every arm takes the same options.
"""
from __future__ import annotations

import abc
from dataclasses import asdict, dataclass
import math

import numpy as np

from ..settings import check_known_keys


def per_joint_array(name: str, value, n: int, low: float = 0.0) -> np.ndarray:
    """One number (every joint) or a list of n, each finite and >= ``low``."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(n, float(array))
    if array.shape != (n,):
        raise ValueError(f'{name} must be one number or a list of {n} (one per joint), '
                         f'got {np.asarray(value).tolist()!r}')
    if not np.all(np.isfinite(array)) or np.any(array < low):
        raise ValueError(f'{name} must be finite and >= {low} on every joint, '
                         f'got {array.tolist()!r}')
    return array


@dataclass(frozen=True)
class ArmPerturbation:
    """Changes to the nominal arm that the controller does not know of (``robust`` scenario).

    Attributes
    ----------
    payload_mass : kg, a point mass at the tip (the last link's tool point).
    viscous_friction : N·m·s/rad, one number or one per joint, added to the model's damping.
    coulomb_friction : N·m, one number or one per joint, added to the model's friction.
    armature : kg·m², None (the model's) or one number or one per joint: the reflected rotor
        inertia of each joint, *replacing* the model's (no vendor publishes it; an ideal
        link-side torque interface is armature 0).
    mass_scale : multiplies the mass and the inertia tensor of every link (1 = the model).
    wrist_inertia_scale : multiplies, on top of ``mass_scale``, the mass and inertia of the
        links the wrist moves (those moved by the last three joints; by the last joint on an
        arm of fewer than six): a similar arm with lighter or heavier wrists.
    """

    payload_mass: float = 0.0
    viscous_friction: object = 0.0
    coulomb_friction: object = 0.0
    armature: object = None
    mass_scale: float = 1.0
    wrist_inertia_scale: float = 1.0

    def __post_init__(self):
        if not (math.isfinite(self.payload_mass) and self.payload_mass >= 0):
            raise ValueError(f'payload_mass must be a finite number >= 0 kg, '
                             f'got {self.payload_mass!r}')
        for name in ('mass_scale', 'wrist_inertia_scale'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        if isinstance(self.armature, list):
            object.__setattr__(self, 'armature', tuple(self.armature))

    def armature_values(self, n: int) -> np.ndarray | None:
        """The armature per joint (validated for n joints), or None to keep the model's."""
        return None if self.armature is None else per_joint_array('armature', self.armature, n)

    def wrist_joints(self, n: int) -> range:
        """The joints whose links ``wrist_inertia_scale`` scales: the last three (last one
        below six joints)."""
        return range(n - 3, n) if n >= 6 else range(n - 1, n)

    @property
    def changes_inertia(self) -> bool:
        return self.armature is not None or self.mass_scale != 1.0 \
            or self.wrist_inertia_scale != 1.0

    def friction(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(viscous, Coulomb) per joint, validated for n joints."""
        return (per_joint_array('viscous_friction', self.viscous_friction, n),
                per_joint_array('coulomb_friction', self.coulomb_friction, n))

    @classmethod
    def from_dict(cls, values: dict) -> ArmPerturbation:
        check_known_keys(cls, values, 'arm perturbation')
        return cls(**values)

    def to_dict(self) -> dict:
        return {k: (np.asarray(v).tolist() if not isinstance(v, (int, float, type(None)))
                    else v) for k, v in asdict(self).items()}


class ArmModel(abc.ABC):
    """A simulated arm: joints, limits, a state, a step with a held torque, and M(q).

    Subclasses set ``name``, ``joint_names``, ``position_limits`` (n, 2), ``velocity_limits``
    (n,) and ``effort_limits`` (n,) (``inf`` where there is none) and implement the methods.
    The torque an arm applies is the command clamped to its effort limits (a real drive
    saturates; MuJoCo does not clamp applied forces itself).
    """

    name: str
    joint_names: tuple[str, ...]
    position_limits: np.ndarray
    velocity_limits: np.ndarray
    effort_limits: np.ndarray

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def clamp(self, tau) -> np.ndarray:
        """The torque the arm applies for command ``tau``: clamped to the effort limits."""
        limits = self.effort_limits  # (np.clip costs 3x more per call: a hot path)
        return np.minimum(np.maximum(np.asarray(tau, dtype=float), -limits), limits)

    @property
    @abc.abstractmethod
    def q(self) -> np.ndarray:
        """Joint positions (rad), shape (n,) (a copy)."""

    @property
    @abc.abstractmethod
    def dq(self) -> np.ndarray:
        """Joint velocities (rad/s), shape (n,) (a copy)."""

    @abc.abstractmethod
    def reset(self, q, dq) -> None:
        """Put the arm at positions ``q`` and velocities ``dq``."""

    @abc.abstractmethod
    def advance(self, tau, t0: float, duration: float, disturbance_scale: float = 0.0) -> None:
        """Hold the (already clamped) torque ``tau`` for ``duration`` s from time ``t0``.

        ``disturbance_scale`` multiplies the external disturbance τ_d of eq. (31) (joint i
        takes row i mod 3 of eq. (31)); it is evaluated at the integrator's own steps.
        """

    @abc.abstractmethod
    def mass_matrix(self, q) -> np.ndarray:
        """M(q), (n, n), symmetric positive definite (Property 1)."""

    @abc.abstractmethod
    def describe(self) -> dict:
        """What the docs show of the model: source, integrator and step, masses, limits."""
