"""The goal of a joint trajectory: the message as plain data and the checks of its form.

Stamps are integer nanoseconds on the clock of the joint-state stamps; times inside a
trajectory are float seconds from its start.

Validation (a refused goal raises :class:`TrajectoryRefused`, whose message says why, and
nothing changes), as JTC's ``validate_trajectory_msg`` unless noted:

- no joint names, a duplicate name, a joint the controller does not control;
- only some of the controller's joints, unless ``allow_partial_joints_goal`` (the joints left
  out then hold the desired position they have when the trajectory starts, with zero velocity
  and acceleration in every point that gives them, as JTC's ``fill_partial_goal``);
- no points; a point whose ``positions`` do not have one value per joint name, or whose
  ``velocities`` / ``accelerations`` are neither empty nor one per joint; accelerations without
  velocities (JTC samples such a point as zeros; refused here); efforts (JTC too, unless it
  drives an effort interface: here the law computes the torque);
- NaN or inf anywhere (not checked by JTC);
- a negative ``time_from_start`` (not checked by JTC) or times that do not strictly increase;
- a position outside the per-joint limits (``±inf`` = no limit). Only the points are checked:
  a cubic or quintic segment may overshoot between them;
- a last point with a velocity, or (here only) an acceleration, of magnitude above the float32
  epsilon, unless ``allow_nonzero_velocity_at_trajectory_end`` (JTC's default is false);
- a non-zero ``start_time_ns`` whose last point lies in the past when the goal arrives
  (JTC: ``start + time_from_start(last) < now``; here also ``== now``, nothing would be left);
- here only: a first point at the start time (``time_from_start`` 0) farther than
  ``start_tolerance`` from the desired position at that time. JTC jumps to such a point; here
  it is taken as "start from where you are": the spline starts from the current desired state
  instead, so q_d never jumps, and a point far from it is refused rather than silently moved.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .tolerances import TrajectorySettings

NS_PER_S = 1_000_000_000
# JTC calls a final velocity zero up to the float32 epsilon (std::numeric_limits<float>).
NONZERO_AT_END = float(np.finfo(np.float32).eps)


#: GoalStatus.cause of a goal refused for its joints (FollowJointTrajectory INVALID_JOINTS)
CAUSE_JOINTS = 'joints'
#: ... refused because it ended before it arrived (OLD_HEADER_TIMESTAMP)
CAUSE_OLD_STAMP = 'old_header_timestamp'
#: ... aborted on its path tolerance (PATH_TOLERANCE_VIOLATED)
CAUSE_PATH = 'path_tolerance'
#: ... aborted on its goal tolerance or goal time (GOAL_TOLERANCE_VIOLATED)
CAUSE_GOAL = 'goal_tolerance'


class TrajectoryRefused(ValueError):  # noqa: N818 - says what happened to the goal
    """A goal the controller will not follow; the message says why, ``cause`` what kind
    (``''``, :data:`CAUSE_JOINTS` or :data:`CAUSE_OLD_STAMP`)."""

    def __init__(self, message: str, cause: str = ''):
        super().__init__(message)
        self.cause = cause


def seconds_to_ns(seconds: float) -> int:
    """Nanoseconds, rounded, of a time in seconds."""
    return int(round(seconds * NS_PER_S))


def _floats(values, what: str) -> tuple | None:
    """A tuple of floats, ``None`` for an absent or empty field (the message's "not given")."""
    if values is None:
        return None
    try:
        numbers = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise TrajectoryRefused(f'{what} must be a list of numbers, got {values!r}') from None
    return numbers or None


# --- the goal ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrajectoryPoint:
    """One waypoint: its time after the trajectory's start (s) and the joints' values there.

    ``velocities``, ``accelerations`` and ``effort`` are ``None`` (or empty) when not given.
    Nothing is validated here beyond "numbers"; :func:`check_goal` says what is wrong with a
    point (an effort is always refused: the law computes the torque).
    """

    time_from_start: float
    positions: tuple
    velocities: tuple | None = None
    accelerations: tuple | None = None
    effort: tuple | None = None

    def __post_init__(self):
        try:
            time_from_start = float(self.time_from_start)
        except (TypeError, ValueError):
            raise TrajectoryRefused('time_from_start must be a number of seconds, got '
                                    f'{self.time_from_start!r}') from None
        object.__setattr__(self, 'time_from_start', time_from_start)
        object.__setattr__(self, 'positions', _floats(self.positions, 'positions') or ())
        object.__setattr__(self, 'velocities', _floats(self.velocities, 'velocities'))
        object.__setattr__(self, 'accelerations', _floats(self.accelerations, 'accelerations'))
        object.__setattr__(self, 'effort', _floats(self.effort, 'effort'))


@dataclass(frozen=True)
class TrajectoryGoal:
    """A ``JointTrajectory`` as plain data, with a FollowJointTrajectory goal's tolerances.

    Parameters
    ----------
    joint_names : sequence of str
        The joints the points give values for, in the points' order.
    points : sequence of TrajectoryPoint or of tuples
        ``(time_from_start_s, positions[, velocities[, accelerations]])`` tuples are converted.
    start_time_ns : int
        ``header.stamp`` in ns on the state-stamp clock; 0 = start when it arrives.
    path_tolerance : sequence of (joint name, position tolerance)
        Overrides of ``TrajectorySettings.path_tolerance`` for this goal, as control_msgs'
        JointTolerance means them: 0 keeps the setting, a negative value checks nothing.
    goal_tolerance : sequence of (joint name, position tolerance, velocity tolerance)
        The same for ``goal_tolerance`` and (velocity) ``stopped_velocity_tolerance``.
    goal_time_tolerance : float
        Override of ``goal_time`` (s): 0 keeps the setting, negative = wait without limit.
    """

    joint_names: tuple
    points: tuple
    start_time_ns: int = 0
    path_tolerance: tuple = ()
    goal_tolerance: tuple = ()
    goal_time_tolerance: float = 0.0

    def __post_init__(self):
        names = tuple(self.joint_names)
        if not all(isinstance(name, str) for name in names):
            raise TrajectoryRefused(f'joint_names must be strings, got {list(names)!r}')
        points = []
        for point in self.points:
            if not isinstance(point, TrajectoryPoint):
                if not 2 <= len(point) <= 5:
                    raise TrajectoryRefused('a point is (time_from_start, positions[, velocities'
                                            f'[, accelerations[, effort]]]), got {point!r}')
                point = TrajectoryPoint(*point)
            points.append(point)
        if isinstance(self.start_time_ns, float) or int(self.start_time_ns) != self.start_time_ns:
            raise TrajectoryRefused('start_time_ns must be an integer number of nanoseconds, '
                                    f'got {self.start_time_ns!r}')
        object.__setattr__(self, 'joint_names', names)
        object.__setattr__(self, 'points', tuple(points))
        object.__setattr__(self, 'start_time_ns', int(self.start_time_ns))
        for name, width in (('path_tolerance', 2), ('goal_tolerance', 3)):
            entries = []
            for entry in getattr(self, name):
                entry = tuple(entry)
                if len(entry) != width or not isinstance(entry[0], str):
                    raise TrajectoryRefused(f'{name} entries are (joint name, '
                                            + ('position)' if width == 2 else
                                               'position, velocity)') + f', got {entry!r}')
                values = _floats(entry[1:], name)
                if not all(math.isfinite(v) for v in values):
                    raise TrajectoryRefused(f'{name} of joint {entry[0]} is not finite: '
                                            f'{list(values)}')
                entries.append((entry[0], *values))
            object.__setattr__(self, name, tuple(entries))
        try:
            goal_time = float(self.goal_time_tolerance)
        except (TypeError, ValueError):
            goal_time = math.nan
        if not math.isfinite(goal_time):
            raise TrajectoryRefused('goal_time_tolerance must be a finite number of seconds, got '
                                    f'{self.goal_time_tolerance!r}')
        object.__setattr__(self, 'goal_time_tolerance', goal_time)


def check_goal(goal: TrajectoryGoal) -> None:
    """Refuse a goal that is malformed whatever the controller (JTC's message checks).

    Raises
    ------
    TrajectoryRefused
        For no joint names, duplicate names, an empty name, no points, wrong lengths,
        accelerations without velocities, efforts, NaN/inf, negative or non-increasing times,
        or a negative start time.
    """
    names = goal.joint_names
    if not names:
        raise TrajectoryRefused('the trajectory names no joints (joint_names is empty)')
    if not all(names):
        raise TrajectoryRefused(f'joint_names holds an empty name: {list(names)}')
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise TrajectoryRefused(f'joint(s) {duplicates} appear more than once in joint_names')
    if goal.start_time_ns < 0:
        raise TrajectoryRefused(f'header.stamp is negative ({goal.start_time_ns} ns)')
    if not goal.points:
        raise TrajectoryRefused('the trajectory has no points')
    n = len(names)
    previous = None
    for k, point in enumerate(goal.points):
        t = point.time_from_start
        if not math.isfinite(t):
            raise TrajectoryRefused(f'point {k}: time_from_start is {t}')
        if t < 0:
            raise TrajectoryRefused(f'point {k}: time_from_start is negative ({t:g} s)')
        if previous is not None and t <= previous:
            raise TrajectoryRefused(f'time_from_start must strictly increase: point {k - 1} at '
                                    f'{previous:g} s, point {k} at {t:g} s')
        previous = t
        for field_name, values, required in (('positions', point.positions, True),
                                             ('velocities', point.velocities, False),
                                             ('accelerations', point.accelerations, False)):
            if values is None and not required:
                continue
            if len(values) != n:
                raise TrajectoryRefused(f'point {k}: {len(values)} {field_name} for {n} joint '
                                        f'names {list(names)}')
            bad = [names[i] for i, v in enumerate(values) if not math.isfinite(v)]
            if bad:
                raise TrajectoryRefused(f'point {k}: {field_name} of joint(s) {bad} are not '
                                        f'finite: {list(values)}')
        if point.accelerations is not None and point.velocities is None:
            raise TrajectoryRefused(f'point {k} gives accelerations but no velocities')
        if point.effort is not None:
            # JTC takes efforts only as a feed-forward of an effort interface with PIDs
            raise TrajectoryRefused(f'point {k} gives efforts; this controller computes the '
                                    'torque itself and takes no effort feed-forward')



def controller_index(goal: TrajectoryGoal, settings: TrajectorySettings) -> np.ndarray:
    """The controller's index of each of the goal's joints, in the goal's order.

    Raises
    ------
    TrajectoryRefused
        (cause :data:`CAUSE_JOINTS`) for a joint the controller does not control, or a goal
        that leaves some of its joints out unless ``allow_partial_joints_goal`` (the joints
        left out then hold, as JTC's ``fill_partial_goal``: the follower does it).
    """
    names = goal.joint_names
    unknown = [name for name in names if name not in settings.joints]
    if unknown:
        raise TrajectoryRefused(f'joint(s) {unknown} are not controlled by this controller '
                                f'(it controls {list(settings.joints)})', CAUSE_JOINTS)
    missing = [j for j in settings.joints if j not in names]
    if missing and not settings.allow_partial_joints_goal:
        raise TrajectoryRefused(f'the trajectory leaves out joint(s) {missing}; partial goals '
                                'are not allowed (allow_partial_joints_goal is false)',
                                CAUSE_JOINTS)
    return np.array([settings.joints.index(name) for name in names], dtype=np.intp)


def check_points(goal: TrajectoryGoal, settings: TrajectorySettings,
                 index: np.ndarray) -> None:
    """Refuse a point outside the joint limits, or a last point not at rest unless
    ``allow_nonzero_velocity_at_trajectory_end`` (``index``: :func:`controller_index`).

    Raises
    ------
    TrajectoryRefused
    """
    names = goal.joint_names
    low = np.array(settings.position_min)[index]
    high = np.array(settings.position_max)[index]
    for k, point in enumerate(goal.points):
        p = np.array(point.positions)
        outside = np.flatnonzero((p < low) | (p > high))
        if outside.size:
            i = outside[0]
            raise TrajectoryRefused(
                f'point {k}: position {p[i]:.6g} rad of joint {names[i]} is outside its '
                f'limits [{low[i]:.6g}, {high[i]:.6g}] rad')
    last = goal.points[-1]
    if not settings.allow_nonzero_velocity_at_trajectory_end:
        for field_name, values in (('a velocity', last.velocities),
                                   ('an acceleration', last.accelerations)):
            for name, value in zip(names, values or (), strict=False):
                if abs(value) > NONZERO_AT_END:
                    raise TrajectoryRefused(
                        f'the last point gives joint {name} {field_name} of {value:.6g}, '
                        'not zero (allow_nonzero_velocity_at_trajectory_end is false)')


# --- the client side -----------------------------------------------------------------------
def goal_to_pose(joint_names, positions, duration: float, start_time_ns: int = 0):
    """A goal that moves to ``positions`` in ``duration`` seconds and stops there.

    One point with zero velocity and acceleration: the follower makes it a quintic from the
    desired state at the start (rest to rest when holding).
    """
    names = tuple(joint_names)
    q = _floats(positions, 'positions') or ()
    if len(q) != len(names):
        raise TrajectoryRefused(f'{len(q)} positions for {len(names)} joints {list(names)}')
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise TrajectoryRefused(f'the duration must be > 0 s, got {duration!r}')
    zeros = (0.0,) * len(names)
    goal = TrajectoryGoal(names, [(duration, q, zeros, zeros)], start_time_ns)
    check_goal(goal)
    return goal
