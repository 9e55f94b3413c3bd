"""What the controller accepts and checks: the settings, a goal's tolerances, angle
wrapping.

Tolerances (JTC's ``constraints``; 0 = not checked). While a trajectory runs (from its start
to its last point, and on its first sample in any case), ``|ε_i| = |q_i − q_d,i|`` above
``path_tolerance[i]`` aborts it. From the last point's time on, the goal succeeds once every
``|ε_i| ≤ goal_tolerance[i]`` and ``|q̇_i − q̇_d,i| ≤ stopped_velocity_tolerance``; with
``goal_time > 0`` it is aborted when that has not happened ``goal_time`` seconds after the
last point's time, and with ``goal_time = 0`` it waits (JTC's meaning). An aborted goal holds
the measured position (JTC's ``set_hold_position``) and drops a goal still waiting to start.
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from ...params import per_joint_list
from ..trajectory_parameters import (  # noqa: F401 - INTERPOLATION_METHODS: re-exported
    INTERPOLATION_METHODS,
    TRAJECTORY_SETTINGS_PARAMETERS,
)
from .goal import CAUSE_JOINTS, TrajectoryGoal, TrajectoryRefused


# --- settings ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrajectorySettings:
    """What the controller accepts and checks; names follow JTC's parameters.

    Per-joint values take one number (every joint) or one per joint, in ``joints`` order.

    Attributes
    ----------
    joints : the controlled joints.
    position_min, position_max : joint limits (rad); ``-inf`` / ``inf`` = none.
    path_tolerance : JTC ``constraints.<joint>.trajectory``: largest |ε| while moving (rad).
    goal_tolerance : JTC ``constraints.<joint>.goal``: largest |ε| at the end (rad).
    stopped_velocity_tolerance : largest |q̇ − q̇_d| at the end (rad/s); JTC's default 0.01.
    goal_time : JTC ``constraints.goal_time``: time after the last point to meet the goal (s).
    start_tolerance : largest distance of a first point at ``time_from_start`` 0 from the
        desired position (rad); ``inf`` = any.
    allow_partial_joints_goal, allow_nonzero_velocity_at_trajectory_end : as JTC's.
    interpolation_method : ``'splines'`` (JTC's default) or ``'none'``: the desired state
        is the start's until the first point's time, then each point's as given (steps).
    cmd_timeout : JTC's: a goal still unfinished this long after its last point (s) is
        aborted and the arm holds the measured position; 0 = never. Must exceed ``goal_time``
        when both are set.
    continuous_joints : the joints that turn without limit (angles that wrap at ±π): a goal
        takes the short way to each point and errors are wrapped (JTC reads them from the
        URDF's ``continuous`` joints).

    Tolerances of 0 are not checked.
    """

    joints: tuple
    position_min: object = -math.inf
    position_max: object = math.inf
    path_tolerance: object = 0.0
    goal_tolerance: object = 0.0
    stopped_velocity_tolerance: float = 0.01
    goal_time: float = 0.0
    start_tolerance: object = 0.01
    allow_partial_joints_goal: bool = False
    allow_nonzero_velocity_at_trajectory_end: bool = False
    interpolation_method: str = 'splines'
    cmd_timeout: float = 0.0
    continuous_joints: tuple = ()

    def __post_init__(self):
        joints = tuple(self.joints)
        if not joints or len(set(joints)) != len(joints) or not all(
                isinstance(j, str) and j for j in joints):
            raise ValueError(f'joints must be distinct non-empty names, got {list(joints)!r}')
        n = len(joints)
        object.__setattr__(self, 'joints', joints)
        for param in TRAJECTORY_SETTINGS_PARAMETERS:  # each field checked by its Param, once
            value = param.validate(getattr(self, param.name), n)
            if param.type in ('per_joint', 'str_list'):
                value = tuple(per_joint_list(param.name, value, n)
                              if param.type == 'per_joint' else value)
            object.__setattr__(self, param.name, value)
        low, high = np.array(self.position_min), np.array(self.position_max)
        if (low > high).any():
            wrong = [joints[i] for i in np.flatnonzero(low > high)]
            raise ValueError(f'position_min > position_max for joint(s) {wrong}')
        cmd_timeout = self.cmd_timeout
        if 0 < cmd_timeout <= self.goal_time:
            raise ValueError(f'cmd_timeout ({cmd_timeout:g} s) must be longer than goal_time '
                             f'({self.goal_time:g} s), or 0')
        unknown = [j for j in self.continuous_joints if j not in joints]
        if unknown:
            raise ValueError(f'continuous_joints {unknown} are not among the joints '
                             f'{list(joints)}')

    @property
    def continuous_mask(self) -> np.ndarray:
        """True for each continuous joint, in ``joints`` order."""
        return np.array([j in self.continuous_joints for j in self.joints], dtype=bool)


def wrap_angle(angle):
    """Angles in [-π, π) (the shortest way of a difference of two angles)."""
    return np.mod(np.asarray(angle, dtype=float) + math.pi, 2 * math.pi) - math.pi


def near(q, q_d, continuous: np.ndarray):
    """``q`` with each continuous joint's angle moved by whole turns to lie within π of
    ``q_d`` (its other joints as they are): the measured angle in the reference's frame, so
    that q − q_d is the wrapped error."""
    q = np.asarray(q, dtype=float)
    if not continuous.any():
        return q
    return np.where(continuous, q_d + wrap_angle(q - q_d), q)


@dataclass(frozen=True)
class _GoalLimits:
    """A goal's own tolerances in controller order: NaN = the setting's, 0 = not checked;
    ``goal_time`` None = the setting's."""

    path: np.ndarray
    goal: np.ndarray
    stopped: np.ndarray
    goal_time: float | None


def _override(default: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """A setting with a goal's overrides (NaN = keep) applied."""
    return np.where(np.isnan(limits), default, limits)


def _describe(names, values, limits, what: str, unit: str) -> str:
    return ', '.join(f'joint {names[i]}: {what} = {values[i]:.4g} {unit} > {limits[i]:.4g} {unit}'
                     for i in np.argsort(-(values - limits)) if values[i] > limits[i])


def goal_limits(goal: TrajectoryGoal, settings: TrajectorySettings) -> _GoalLimits:
    """A goal's tolerance overrides in controller order (control_msgs' meaning: 0 keeps the
    setting, negative = no limit, here 0 = not checked).

    Raises
    ------
    TrajectoryRefused
        (cause :data:`CAUSE_JOINTS`) for a tolerance of a joint the controller does not
        control.
    """
    index = {name: i for i, name in enumerate(settings.joints)}
    arrays = {}
    for field_name, entries, columns in (('path_tolerance', goal.path_tolerance, (1,)),
                                         ('goal_tolerance', goal.goal_tolerance, (1, 2))):
        unknown = sorted({e[0] for e in entries if e[0] not in index})
        if unknown:
            raise TrajectoryRefused(f'{field_name} names joint(s) {unknown} this controller '
                                    f'does not control (it controls {list(settings.joints)})',
                                    CAUSE_JOINTS)
        for column in columns:
            values = np.full(len(index), np.nan)
            for entry in entries:
                value = entry[column]
                if value != 0:
                    values[index[entry[0]]] = max(value, 0.0)
            arrays[field_name, column] = values
    goal_time = goal.goal_time_tolerance
    return _GoalLimits(arrays['path_tolerance', 1], arrays['goal_tolerance', 1],
                       arrays['goal_tolerance', 2],
                       None if goal_time == 0 else max(goal_time, 0.0))
