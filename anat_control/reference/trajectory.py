"""Joint trajectories with the semantics of ros2_control's joint_trajectory_controller (JTC).

Pure logic: plain numbers in, no rclpy and no message types. The node turns a
``trajectory_msgs/JointTrajectory`` into a :class:`TrajectoryGoal` (``joint_names``,
``points`` of ``(time_from_start_s, positions, velocities | None, accelerations | None)`` with
an empty list meaning "not given", ``header.stamp`` as ``start_time_ns``), hands it to a
:class:`TrajectoryFollower`, and asks the follower each control cycle for q_d, q̇_d, q̈_d and
q_d⁽³⁾ (from which the law forms ε, ε̇, ε̈ of the surface, eq. (4)) and for the goals that
finished.

Stamps are integer nanoseconds on the clock of the joint-state stamps; times inside a
trajectory are float seconds from its start.

The follower's cycle: ``hold(q_measured, stamp)`` at the first state and after a restart;
``submit(goal, now_ns)`` when a message arrives (``ACCEPTED`` or ``REFUSED`` with the reason);
``update(stamp, q, q̇)`` per state, giving a :class:`FollowerSample` (q_d … q_d⁽³⁾ and the
outcomes decided: ``SUCCEEDED``, ``ABORTED``, ``REPLACED``, each with its reason);
``configure(settings)`` for run-time changes of limits and tolerances.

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

Sampling (JTC's spline interpolation). The first knot is the desired state (q_d, q̇_d, q̈_d) at
the start time, so q_d is continuous when a trajectory starts or replaces another. Each
segment's degree follows what both of its end points give: positions only → linear,
positions and velocities → cubic Hermite, and accelerations → quintic. In a linear segment
q̈_d = q_d⁽³⁾ = 0 (the velocity steps at the waypoints, why JTC discourages it); in a cubic one
q_d⁽³⁾ is the constant third derivative; at a knot the segment that starts there is used.
After the last point its position is held with q̇_d = q̈_d = q_d⁽³⁾ = 0 (JTC keeps the last
point's velocity in its output; a held pose has none).

Timing. ``start_time_ns`` 0 = start now. A start in the future keeps the current reference
until then; a start in the past (ending in the future) starts now from the current desired
state towards the first point still ahead, the earlier points dropped (the ROS 1
"trajectory replacement" semantics JTC's docs describe; JTC in ROS 2 would jump into the
segment under way). One goal waits at a time: a newer one replaces a waiting one (JTC). A new
goal replaces the running one at its start time, from the desired state of that time.

Tolerances (JTC's ``constraints``; 0 = not checked). While a trajectory runs (from its start
to its last point, and on its first sample in any case), ``|ε_i| = |q_i − q_d,i|`` above
``path_tolerance[i]`` aborts it. From the last point's time on, the goal succeeds once every
``|ε_i| ≤ goal_tolerance[i]`` and ``|q̇_i − q̇_d,i| ≤ stopped_velocity_tolerance``; with
``goal_time > 0`` it is aborted when that has not happened ``goal_time`` seconds after the
last point's time, and with ``goal_time = 0`` it waits (JTC's meaning). An aborted goal holds
the measured position (JTC's ``set_hold_position``) and drops a goal still waiting to start.

Waypoint files (:func:`load_waypoints`) for the client:

CSV: a header row naming the columns, one row per point. ``time_from_start`` (seconds) and
one column per joint, named after the joint, for the positions (rad); optional
``<joint>/velocity`` (rad/s) and ``<joint>/acceleration`` (rad/s²) columns, for every joint or
none. Blank lines and lines starting with ``#`` are skipped. For example::

    time_from_start, shoulder, elbow, shoulder/velocity, elbow/velocity
    1.0,             0.5,      -0.2,  0.0,               0.0
    3.0,             0.0,       0.4,  0.0,               0.0

YAML: the message's own layout, with ``time_from_start`` in seconds::

    joint_names: [shoulder, elbow]
    points:
      - {time_from_start: 1.0, positions: [0.5, -0.2], velocities: [0.0, 0.0]}
      - {time_from_start: 3.0, positions: [0.0, 0.4], velocities: [0.0, 0.0]}
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, replace
import enum
import io
import math
from pathlib import Path

import numpy as np

from ..params import per_joint_list
from . import Hold
from .trajectory_parameters import TRAJECTORY_SETTINGS_PARAMETERS

NS_PER_S = 1_000_000_000
# JTC calls a final velocity zero up to the float32 epsilon (std::numeric_limits<float>).
NONZERO_AT_END = float(np.finfo(np.float32).eps)
VELOCITY_SUFFIX = '/velocity'
ACCELERATION_SUFFIX = '/acceleration'
TIME_COLUMN = 'time_from_start'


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


# --- the spline ----------------------------------------------------------------------------
def _segment_coefficients(T, p0, v0, a0, p1, v1, a1, degree) -> np.ndarray:
    """Coefficients c_0..c_5 of q(τ) = Σ c_k τ^k on every segment at once.

    Linear through the positions; cubic Hermite matching positions and velocities at both
    ends; quintic matching positions, velocities and accelerations (the textbook polynomials
    JTC's ``interpolate_between_points`` also uses). ``T`` is (m, 1), the end values (m, n),
    ``degree`` (m,); the result is (m, 6, n).
    """
    dp = p1 - p0
    c = np.zeros((p0.shape[0], 6, p0.shape[1]))
    c[:, 0] = p0
    linear, cubic, quintic = degree == 1, degree == 3, degree == 5
    c[linear, 1] = (dp / T)[linear]
    c[cubic, 1] = v0[cubic]
    c[cubic, 2] = ((3.0 * dp - (2.0 * v0 + v1) * T) / T**2)[cubic]
    c[cubic, 3] = ((-2.0 * dp + (v0 + v1) * T) / T**3)[cubic]
    c[quintic, 1] = v0[quintic]
    c[quintic, 2] = 0.5 * a0[quintic]
    c[quintic, 3] = ((20.0 * dp - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T**2)
                     / (2.0 * T**3))[quintic]
    c[quintic, 4] = ((-30.0 * dp + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T**2)
                     / (2.0 * T**4))[quintic]
    c[quintic, 5] = ((12.0 * dp - 6.0 * (v1 + v0) * T + (a1 - a0) * T**2)
                     / (2.0 * T**5))[quintic]
    return c


# d^r/dτ^r of τ^k is FALLING[r, k] τ^(k−r) (0 for k < r), r = 0..3; POWER_OF[r, k] picks
# τ^max(k−r, 0) out of the powers τ^max(j, 0), j = −3..5.
_FALLING = np.array([[math.perm(k, r) for k in range(6)] for r in range(4)], dtype=float)
_EXPONENTS = np.arange(-3, 6).clip(0).astype(float)
_POWER_OF = np.array([[k - r + 3 for k in range(6)] for r in range(4)])


class SplineTrajectory:
    """q_d(t) through knots by linear, cubic or quintic segments; t in s from the first knot.

    Parameters
    ----------
    knots : sequence of (t, q, q̇ | None, q̈ | None)
        Strictly increasing times (s); ``q`` one value per joint; ``q̇`` and ``q̈`` ``None``
        when not given (``q̈`` needs ``q̇``). A segment is linear unless both of its knots give
        velocities (cubic), or velocities and accelerations (quintic).

    Before the first knot its position is held, after the last knot the last position, both
    with zero velocity, acceleration and jerk. :meth:`from_arrays` takes the same as arrays.
    """

    def __init__(self, knots):
        knots = list(knots)
        if not knots:
            raise ValueError('a spline needs at least one knot')
        try:
            times = np.array([float(k[0]) for k in knots])
            positions = np.array([k[1] for k in knots], dtype=float)
        except ValueError:
            raise ValueError('every knot needs a time and the same number of positions') \
                from None
        if positions.ndim != 2 or positions.shape[1] == 0:
            raise ValueError('every knot needs the same number (>= 1) of positions')
        n = positions.shape[1]

        def optional(column):
            given = np.array([len(k) > column and k[column] is not None for k in knots])
            values = np.zeros_like(positions)
            for row in np.flatnonzero(given):
                value = np.asarray(knots[row][column], dtype=float)
                if value.shape != (n,):
                    raise ValueError(f'a knot velocity or acceleration needs {n} values, got '
                                     f'{knots[row][column]!r}')
                values[row] = value
            return values, given

        velocities, has_velocity = optional(2)
        accelerations, has_acceleration = optional(3)
        self._build(times, positions, velocities, has_velocity, accelerations, has_acceleration)

    @classmethod
    def from_arrays(cls, times, positions, velocities, has_velocity, accelerations,
                    has_acceleration) -> SplineTrajectory:
        """The spline of knots given as arrays: times (m,), values (m, n), ``has_*`` (m,)
        saying which knots give velocities / accelerations (other rows are ignored)."""
        spline = cls.__new__(cls)
        spline._build(np.asarray(times, dtype=float), np.asarray(positions, dtype=float),
                      np.asarray(velocities, dtype=float), np.asarray(has_velocity, dtype=bool),
                      np.asarray(accelerations, dtype=float),
                      np.asarray(has_acceleration, dtype=bool))
        return spline

    def _build(self, times, positions, velocities, has_velocity, accelerations,
               has_acceleration):
        m = times.shape[0]
        if m == 0 or positions.ndim != 2 or positions.shape[0] != m or positions.shape[1] == 0:
            raise ValueError('a spline needs at least one knot, each with the same number '
                             '(>= 1) of positions')
        if not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0):
            raise ValueError(f'knot times must be finite and strictly increase, got {times}')
        if (has_acceleration & ~has_velocity).any():
            raise ValueError('a knot with accelerations needs velocities')
        velocities = np.where(has_velocity[:, None], velocities, 0.0)
        accelerations = np.where(has_acceleration[:, None], accelerations, 0.0)
        if not (np.isfinite(positions).all() and np.isfinite(velocities).all()
                and np.isfinite(accelerations).all()):
            raise ValueError('knot values must be finite')
        cubic = has_velocity[:-1] & has_velocity[1:]
        quintic = cubic & has_acceleration[:-1] & has_acceleration[1:]
        degrees = np.where(quintic, 5, np.where(cubic, 3, 1))
        self._times = times.copy()
        self._degrees = tuple(int(d) for d in degrees)
        self._coefficients = _segment_coefficients(
            np.diff(times)[:, None], positions[:-1], velocities[:-1], accelerations[:-1],
            positions[1:], velocities[1:], accelerations[1:], degrees)
        self._first, self._last = positions[0].copy(), positions[-1].copy()
        self._zero = np.zeros(positions.shape[1])

    @property
    def n_joints(self) -> int:
        return self._zero.shape[0]

    @property
    def knot_times(self) -> np.ndarray:
        """The knot times (s), a copy."""
        return self._times.copy()

    @property
    def degrees(self) -> tuple:
        """The polynomial degree of each segment: 1 linear, 3 cubic, 5 quintic."""
        return self._degrees

    @property
    def duration(self) -> float:
        """Time from the first knot to the last (s)."""
        return float(self._times[-1] - self._times[0])

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        times = self._times
        if t < times[0] or not self._degrees:
            return self._first.copy(), self._zero.copy(), self._zero.copy(), self._zero.copy()
        if t >= times[-1]:
            return self._last.copy(), self._zero.copy(), self._zero.copy(), self._zero.copy()
        k = int(np.searchsorted(times, t, side='right')) - 1
        powers = (t - times[k]) ** _EXPONENTS
        # row r = Σ_k FALLING[r, k] c_k τ^(k−r): q_d, q̇_d, q̈_d, q_d⁽³⁾
        values = (_FALLING * powers[_POWER_OF]) @ self._coefficients[k]
        return values[0], values[1], values[2], values[3]


# --- the follower --------------------------------------------------------------------------
class HeldPoints:
    """interpolation_method ``none`` (JTC's): the first knot's state until the next knot's
    time, then each knot's positions, velocities and accelerations as given, held until the
    next one (no interpolation, no derivative deduced)."""

    def __init__(self, times, positions, velocities, accelerations):
        self._times = np.asarray(times, dtype=float)
        self._p, self._v, self._a = (np.asarray(x, dtype=float) for x in
                                     (positions, velocities, accelerations))

    @property
    def n_joints(self) -> int:
        return self._p.shape[1]

    def evaluate(self, t: float):
        k = max(int(np.searchsorted(self._times, t, side='right')) - 1, 0)
        if k == len(self._times) - 1:  # after the last point: held at rest, as the splines
            zero = np.zeros(self.n_joints)
            return self._p[k].copy(), zero, zero.copy(), zero.copy()
        return (self._p[k].copy(), self._v[k].copy(), self._a[k].copy(),
                np.zeros(self.n_joints))


class Outcome(enum.Enum):
    """What became of a goal. ``ACCEPTED`` is the only one that is not final."""

    ACCEPTED = 'accepted'
    REFUSED = 'refused'
    SUCCEEDED = 'succeeded'
    ABORTED = 'aborted'
    REPLACED = 'replaced'
    CANCELED = 'canceled'


@dataclass(frozen=True)
class GoalStatus:
    """One goal's outcome, decided at ``stamp_ns`` (state-stamp clock); ``reason`` says why,
    ``cause`` what kind of refusal or abort it is (one of the ``CAUSE_*``, or ``''``)."""

    goal_id: int
    outcome: Outcome
    reason: str
    stamp_ns: int
    cause: str = ''

    @property
    def final(self) -> bool:
        return self.outcome is not Outcome.ACCEPTED


@dataclass(frozen=True)
class FollowerSample:
    """The reference at one state: q_d, q̇_d, q̈_d, q_d⁽³⁾, the goal being followed (``None``
    when holding or once the goal has ended) and the outcomes decided since the last sample."""

    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    dddq_d: np.ndarray
    goal_id: int | None
    statuses: tuple

    def reference(self):
        """(q_d, q̇_d, q̈_d, q_d⁽³⁾), the shape of ``evaluate`` of the other references."""
        return self.q_d, self.dq_d, self.ddq_d, self.dddq_d


@dataclass(frozen=True)
class _GoalLimits:
    """A goal's own tolerances in controller order: NaN = the setting's, 0 = not checked;
    ``goal_time`` None = the setting's."""

    path: np.ndarray
    goal: np.ndarray
    stopped: np.ndarray
    goal_time: float | None


@dataclass
class _Prepared:
    """An accepted goal in controller terms, waiting for its start time ``anchor_ns``."""

    goal_id: int
    anchor_ns: int
    end_ns: int
    limits: _GoalLimits
    index: np.ndarray          # controller index of each of the goal's joints
    offsets_s: np.ndarray      # (k,) knot times after the anchor (s), all > 0
    positions: np.ndarray      # (k, goal joints), the kept points, in the goal's joint order
    velocities: np.ndarray     # (k, goal joints), rows of points without velocities are 0
    has_velocity: np.ndarray   # (k,)
    accelerations: np.ndarray
    has_acceleration: np.ndarray


@dataclass
class _Running:
    goal_id: int
    end_ns: int
    limits: _GoalLimits
    first_sample: bool = True


def _override(default: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """A setting with a goal's overrides (NaN = keep) applied."""
    return np.where(np.isnan(limits), default, limits)


def _describe(names, values, limits, what: str, unit: str) -> str:
    return ', '.join(f'joint {names[i]}: {what} = {values[i]:.4g} {unit} > {limits[i]:.4g} {unit}'
                     for i in np.argsort(-(values - limits)) if values[i] > limits[i])


class TrajectoryFollower:
    """The active reference of the controller, switched between hold and trajectories.

    It starts without a reference: :meth:`hold` at the first state (the measured position)
    gives it one. :meth:`submit` accepts or refuses goals; :meth:`update`, once per state,
    starts a goal whose time has come, returns the reference and checks the tolerances.
    The outcomes of goals come back from :meth:`update` and :meth:`hold`.

    Parameters
    ----------
    settings : TrajectorySettings
    """

    def __init__(self, settings: TrajectorySettings):
        self.configure(settings)
        self._index = {name: i for i, name in enumerate(settings.joints)}
        self._reference = None
        self._reference_ns = 0       # the reference's t = 0 on the stamp clock
        self._running: _Running | None = None
        self._pending: _Prepared | None = None
        self._last_ns: int | None = None
        self._queued: list = []      # outcomes decided in submit(), reported by the next call
        self._next_id = 1

    def configure(self, settings: TrajectorySettings) -> None:
        """New limits and tolerances (a run-time parameter change), for the same joints.

        They apply from the next goal (limits) and the next sample (tolerances) on, as JTC
        re-reads its constraints each cycle.
        """
        current = getattr(self, 'settings', None)
        if current is not None and settings.joints != current.joints:
            raise ValueError(f'the joints cannot change (they are {list(current.joints)}, got '
                             f'{list(settings.joints)})')
        self.settings = settings
        self._min = np.array(settings.position_min)
        self._max = np.array(settings.position_max)
        self._path = np.array(settings.path_tolerance)
        self._goal = np.array(settings.goal_tolerance)
        self._start = np.array(settings.start_tolerance)
        self._continuous = settings.continuous_mask

    # --- what it holds ---------------------------------------------------------------------
    @property
    def joints(self) -> tuple:
        return self.settings.joints

    @property
    def n_joints(self) -> int:
        return len(self.settings.joints)

    @property
    def reference(self):
        """The reference now followed (a ``Hold`` or a :class:`SplineTrajectory`), or None."""
        return self._reference

    @property
    def continuous(self) -> np.ndarray:
        """True for each continuous joint (angles that wrap), in ``joints`` order."""
        return self._continuous

    @property
    def active_goal_id(self) -> int | None:
        """The goal being followed and checked, None when holding or once it has ended."""
        return None if self._running is None else self._running.goal_id

    @property
    def pending_goal_id(self) -> int | None:
        """The accepted goal waiting for its start time, if any."""
        return None if self._pending is None else self._pending.goal_id

    def snapshot(self):
        """What :meth:`update` may change, for :meth:`restore` to undo it (the controller undoes
        a sample whose torque the law then refuses, so that a refused state changes nothing)."""
        running = None if self._running is None else replace(self._running)  # it is mutated
        return (self._reference, self._reference_ns, self._last_ns, self._pending, running,
                list(self._queued))

    def restore(self, saved) -> None:
        """Back to a :meth:`snapshot`."""
        (self._reference, self._reference_ns, self._last_ns, self._pending, running,
         queued) = saved
        self._running, self._queued = running, list(queued)

    def desired(self, stamp_ns: int):
        """(q_d, q̇_d, q̈_d, q_d⁽³⁾) of the current reference at a stamp, changing nothing.

        A goal waiting to start is not taken into account (see :meth:`update`).
        """
        if self._reference is None:
            raise RuntimeError('no reference yet: call hold() with the first measured position')
        return self._reference.evaluate((int(stamp_ns) - self._reference_ns) / NS_PER_S)

    # --- switching -------------------------------------------------------------------------
    def hold(self, position, stamp_ns: int, reason: str = 'hold requested') -> tuple:
        """Hold ``position`` from ``stamp_ns`` on: at the first state, after a restart, on a stop.

        A running goal is aborted and a waiting one dropped, both with ``reason``.

        Returns
        -------
        tuple of GoalStatus
            Their outcomes, and any decided since the last call.
        """
        stamp_ns = int(stamp_ns)
        hold = self._make_hold(position)  # before anything changes: a wrong pose changes nothing
        statuses = self._take_queued()
        statuses += self._abort_all(stamp_ns, reason)
        self._reference, self._reference_ns = hold, stamp_ns
        self._last_ns = stamp_ns  # stamps may start again lower after a driver restart
        return tuple(statuses)

    def submit(self, goal: TrajectoryGoal, now_ns: int) -> GoalStatus:
        """Accept a goal (to start at its start time) or refuse it, changing nothing then.

        Parameters
        ----------
        goal : TrajectoryGoal
        now_ns : int
            The time the goal arrives, on the state-stamp clock (e.g. the last state's stamp).

        Returns
        -------
        GoalStatus
            ``ACCEPTED`` with the new goal's id, or ``REFUSED`` with the reason. A goal that was
            waiting to start and is now replaced is reported by the next :meth:`update`.
        """
        goal_id = self._next_id
        self._next_id += 1
        now_ns = int(now_ns)
        try:
            prepared = self._prepare(goal, now_ns, goal_id)
        except TrajectoryRefused as refusal:
            return GoalStatus(goal_id, Outcome.REFUSED, str(refusal), now_ns, refusal.cause)
        if self._pending is not None:
            self._queued.append(GoalStatus(
                self._pending.goal_id, Outcome.REPLACED,
                f'replaced by goal {goal_id} before it started', now_ns))
        self._pending = prepared
        return GoalStatus(goal_id, Outcome.ACCEPTED,
                          f'{len(prepared.offsets_s)} point(s) ahead, starts at '
                          f'{prepared.anchor_ns} ns, ends at {prepared.end_ns} ns', now_ns)

    def update(self, stamp_ns: int, position, velocity=None) -> FollowerSample:
        """The reference at a state, after starting a goal whose time has come; tolerances.

        Parameters
        ----------
        stamp_ns : int
            The state's stamp.
        position, velocity : array_like, shape (n,)
            Measured q and q̇ in the controller's joint order (``velocity`` None: the stopped
            velocity is not checked).

        Returns
        -------
        FollowerSample
        """
        if self._reference is None:
            raise RuntimeError('no reference yet: call hold() with the first measured position')
        stamp_ns = int(stamp_ns)
        q = np.asarray(position, dtype=float)
        if q.shape != (self.n_joints,):
            raise ValueError(f'position must have {self.n_joints} values, got {position!r}')
        dq = None if velocity is None else np.asarray(velocity, dtype=float)
        if dq is not None and dq.shape != (self.n_joints,):
            raise ValueError(f'velocity must have {self.n_joints} values, got {velocity!r}')
        statuses = self._take_queued()
        if self._pending is not None and stamp_ns >= self._pending.anchor_ns:
            statuses += self._activate(self._pending)
        self._last_ns = stamp_ns
        desired = self.desired(stamp_ns)
        if self._running is not None:
            verdict = self._check(stamp_ns, q, dq, desired)
            if verdict is not None:
                statuses.append(verdict)
                if verdict.outcome is Outcome.ABORTED:
                    statuses += self._drop_pending(
                        stamp_ns, f'dropped: goal {verdict.goal_id} before it was aborted')
                    # hold the measured position, as JTC's set_hold_position
                    self._reference, self._reference_ns = self._make_hold(
                        near(q, desired[0], self._continuous)), stamp_ns
                    desired = self.desired(stamp_ns)
        return FollowerSample(*desired, self.active_goal_id, tuple(statuses))

    def cancel(self, goal_id: int, reason: str = 'canceled') -> tuple:
        """Cancel a goal: a running one stops where the reference is now (the desired position
        at the last sample, held at rest), a waiting one is dropped.

        Returns
        -------
        tuple of GoalStatus
            The goal's ``CANCELED`` status, or nothing when it is neither running nor waiting.
        """
        stamp_ns = self._last_ns if self._last_ns is not None else 0
        if self._running is not None and self._running.goal_id == goal_id:
            q_d = self.desired(stamp_ns)[0]
            self._running = None
            self._reference, self._reference_ns = self._make_hold(q_d), stamp_ns
            return (GoalStatus(goal_id, Outcome.CANCELED,
                               f'{reason}: holding the desired position of the cancel',
                               stamp_ns),)
        if self._pending is not None and self._pending.goal_id == goal_id:
            self._pending = None
            return (GoalStatus(goal_id, Outcome.CANCELED, f'{reason} before it started',
                               stamp_ns),)
        return ()

    # --- inside ----------------------------------------------------------------------------
    def _take_queued(self) -> list:
        queued, self._queued = self._queued, []
        return queued

    def _make_hold(self, position) -> Hold:
        hold = Hold(position)
        if hold.n_joints != self.n_joints:
            raise ValueError(f'position must have {self.n_joints} values, got {position!r}')
        return hold

    def _drop_pending(self, stamp_ns, reason) -> list:
        if self._pending is None:
            return []
        status = GoalStatus(self._pending.goal_id, Outcome.ABORTED, reason, stamp_ns)
        self._pending = None
        return [status]

    def _abort_all(self, stamp_ns, reason) -> list:
        statuses = []
        if self._running is not None:
            statuses.append(GoalStatus(self._running.goal_id, Outcome.ABORTED, reason, stamp_ns))
            self._running = None
        return statuses + self._drop_pending(stamp_ns, f'dropped before it started: {reason}')

    def _prepare(self, goal: TrajectoryGoal, now_ns: int, goal_id: int) -> _Prepared:
        """Every check; the goal in controller terms. Changes nothing."""
        if self._reference is None:
            raise TrajectoryRefused('no joint state received yet: there is no desired state '
                                    'to start from')
        check_goal(goal)
        settings, names = self.settings, goal.joint_names
        unknown = [name for name in names if name not in self._index]
        if unknown:
            raise TrajectoryRefused(f'joint(s) {unknown} are not controlled by this controller '
                                    f'(it controls {list(settings.joints)})', CAUSE_JOINTS)
        missing = [j for j in settings.joints if j not in names]
        if missing and not settings.allow_partial_joints_goal:
            raise TrajectoryRefused(f'the trajectory leaves out joint(s) {missing}; partial goals '
                                    'are not allowed (allow_partial_joints_goal is false)',
                                    CAUSE_JOINTS)
        limits = self._goal_limits(goal)
        index = np.array([self._index[name] for name in names], dtype=np.intp)
        low, high = self._min[index], self._max[index]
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
        # when: stamp 0 = now; never before a state already answered (no time travel of q_d)
        now_ns = max(now_ns, self._last_ns if self._last_ns is not None else now_ns)
        start_ns = goal.start_time_ns or now_ns
        offsets_ns = [seconds_to_ns(p.time_from_start) for p in goal.points]
        end_ns = start_ns + offsets_ns[-1]
        if goal.start_time_ns and end_ns <= now_ns:
            raise TrajectoryRefused(
                f'the trajectory has already ended: it starts at {start_ns} ns and ends at '
                f'{end_ns} ns, {(now_ns - end_ns) / NS_PER_S:.6g} s before it arrived at '
                f'{now_ns} ns', CAUSE_OLD_STAMP)
        anchor_ns = max(start_ns, now_ns)
        kept = [k for k, offset in enumerate(offsets_ns) if start_ns + offset > anchor_ns]
        continuous = self._continuous[index]
        if continuous.any():  # the short way: each point within π of the one before
            previous = self.desired(anchor_ns)[0][index]
            unwrapped = []
            for point in goal.points:
                p = near(point.positions, previous, continuous)
                unwrapped.append(replace(point, positions=tuple(p)))
                previous = p
            goal = replace(goal, points=tuple(unwrapped))
        if start_ns + offsets_ns[0] == anchor_ns:
            # A first point at the start time: the spline starts from the desired state then,
            # which must be near the point (JTC would jump to the point).
            q_d = self.desired(anchor_ns)[0][index]
            gap = np.abs(np.array(goal.points[0].positions) - q_d)
            tolerance = self._start[index]
            if (gap > tolerance).any():
                raise TrajectoryRefused(
                    'the first point is at the start time (time_from_start 0) but away from '
                    'the desired position there: '
                    + _describe(names, gap, tolerance, '|q − q_d|', 'rad')
                    + ' (start_tolerance); give it a time_from_start > 0 to move there')
        points = [goal.points[k] for k in kept]
        zeros = (0.0,) * len(names)
        return _Prepared(
            goal_id=goal_id, anchor_ns=anchor_ns, end_ns=end_ns, limits=limits, index=index,
            offsets_s=np.array([(start_ns + offsets_ns[k] - anchor_ns) / NS_PER_S
                                for k in kept]),
            positions=np.array([p.positions for p in points]).reshape(len(kept), len(names)),
            velocities=np.array([p.velocities or zeros for p in points]).reshape(
                len(kept), len(names)),
            has_velocity=np.array([p.velocities is not None for p in points], dtype=bool),
            accelerations=np.array([p.accelerations or zeros for p in points]).reshape(
                len(kept), len(names)),
            has_acceleration=np.array([p.accelerations is not None for p in points],
                                      dtype=bool))

    def _goal_limits(self, goal: TrajectoryGoal) -> _GoalLimits:
        """A goal's tolerance overrides in controller order (control_msgs' meaning: 0 keeps
        the setting, negative = no limit, here 0 = not checked)."""
        arrays = {}
        for field_name, entries, columns in (('path_tolerance', goal.path_tolerance, (1,)),
                                             ('goal_tolerance', goal.goal_tolerance, (1, 2))):
            unknown = sorted({e[0] for e in entries if e[0] not in self._index})
            if unknown:
                raise TrajectoryRefused(f'{field_name} names joint(s) {unknown} this controller '
                                        f'does not control (it controls {list(self.joints)})',
                                        CAUSE_JOINTS)
            for column in columns:
                values = np.full(self.n_joints, np.nan)
                for entry in entries:
                    value = entry[column]
                    if value != 0:
                        values[self._index[entry[0]]] = max(value, 0.0)
                arrays[field_name, column] = values
        goal_time = goal.goal_time_tolerance
        return _GoalLimits(arrays['path_tolerance', 1], arrays['goal_tolerance', 1],
                           arrays['goal_tolerance', 2],
                           None if goal_time == 0 else max(goal_time, 0.0))

    def _activate(self, prepared: _Prepared) -> list:
        """Start a goal from the desired state at its start time; the running one is replaced."""
        statuses = []
        if self._running is not None:
            statuses.append(GoalStatus(self._running.goal_id, Outcome.REPLACED,
                                       f'replaced by goal {prepared.goal_id}', prepared.anchor_ns))
        q_a, dq_a, ddq_a, _ = self.desired(prepared.anchor_ns)
        k, index = prepared.offsets_s.shape[0], prepared.index
        # the first knot: the desired state at the start; then the points, where the joints
        # the goal leaves out hold the start's desired position, at rest (JTC)
        positions = np.tile(q_a, (k + 1, 1))
        positions[1:, index] = prepared.positions
        velocities, accelerations = np.zeros_like(positions), np.zeros_like(positions)
        velocities[0], accelerations[0] = dq_a, ddq_a
        velocities[1:, index] = prepared.velocities
        accelerations[1:, index] = prepared.accelerations
        times = np.concatenate(([0.0], prepared.offsets_s))
        if self.settings.interpolation_method == 'none':
            self._reference = HeldPoints(times, positions, velocities, accelerations)
        else:
            self._reference = SplineTrajectory.from_arrays(
                times, positions, velocities, np.concatenate(([True], prepared.has_velocity)),
                accelerations, np.concatenate(([True], prepared.has_acceleration)))
        self._reference_ns = prepared.anchor_ns
        self._running = _Running(prepared.goal_id, prepared.end_ns, prepared.limits)
        self._pending = None
        return statuses

    def _check(self, stamp_ns, q, dq, desired) -> GoalStatus | None:
        """JTC's tolerance checks on one sample; a final status, or None to go on."""
        running, limits = self._running, self._running.limits
        q_d, dq_d = desired[0], desired[1]
        error = np.abs(near(q, q_d, self._continuous) - q_d)
        names = self.joints
        moving = stamp_ns < running.end_ns
        if moving or running.first_sample:
            running.first_sample = False
            path = _override(self._path, limits.path)
            path = np.where(path > 0, path, np.inf)
            if (error > path).any():
                self._running = None
                return GoalStatus(running.goal_id, Outcome.ABORTED, 'path tolerance violated on '
                                  + _describe(names, error, path, '|ε|', 'rad'), stamp_ns,
                                  CAUSE_PATH)
        if moving:
            return None
        goal = _override(self._goal, limits.goal)
        goal = np.where(goal > 0, goal, np.inf)
        stopped = _override(np.full(self.n_joints, self.settings.stopped_velocity_tolerance),
                            limits.stopped)
        speed_limit = np.where(stopped > 0, stopped, np.inf)
        speed = np.zeros(self.n_joints) if dq is None else np.abs(dq - dq_d)
        if not (error > goal).any() and not (speed > speed_limit).any():
            self._running = None
            return GoalStatus(running.goal_id, Outcome.SUCCEEDED,
                              f'goal reached: largest |ε| {error.max():.3g} rad', stamp_ns)
        late = (stamp_ns - running.end_ns) / NS_PER_S
        cmd_timeout = self.settings.cmd_timeout
        if 0 < cmd_timeout < late:
            self._running = None
            return GoalStatus(running.goal_id, Outcome.ABORTED,
                              f'cmd_timeout: not finished {cmd_timeout:g} s after its last '
                              'point (' + _describe(names, error, goal, '|ε|', 'rad') + ')',
                              stamp_ns, CAUSE_GOAL)
        goal_time = self.settings.goal_time if limits.goal_time is None else limits.goal_time
        if goal_time > 0 and late > goal_time:
            self._running = None
            misses = [m for m in (_describe(names, error, goal, '|ε|', 'rad'),
                                  _describe(names, speed, speed_limit, '|q̇ − q̇_d|', 'rad/s'))
                      if m]
            return GoalStatus(running.goal_id, Outcome.ABORTED,
                              f'goal not reached within goal_time {goal_time:g} s of the last '
                              f'point: ' + '; '.join(misses), stamp_ns, CAUSE_GOAL)
        return None


# --- offline: a waypoint goal as the controller would follow it --------------------------
@dataclass(frozen=True)
class FollowedWaypoints:
    """q_d(t) of a waypoint goal as the controller's ``trajectory`` mode follows it, offline.

    The arm holds ``start`` (its pose at t = 0, in the order of ``joints``) until ``t_start``:
    the goal arrives just after the state of that time and starts at once ("start now", stamp
    0; in the node a goal starts from the last state's stamp). Then q_d is the spline the
    node's :class:`TrajectoryFollower` makes of it (this is that follower, so the offline
    reference is the one the arm would get): from the held pose, at rest, through the points;
    after the last point its pose is held. A goal may name some of the joints only: the others
    hold their start (``allow_partial_joints_goal``). What the node would refuse is refused
    here with the same reason (limits given by ``position_min`` / ``position_max``).

    Plain data, so that a :class:`~anat_control.sim.scenario.Scenario` holds it as its
    ``reference`` (``{'kind': 'waypoints', ...}``, :func:`anat_control.reference.make_reference`).

    Parameters
    ----------
    joints : sequence of str
        The arm's joints, in the order of ``start`` and of q_d.
    start : sequence of float
        The held pose (rad).
    joint_names : sequence of str
        The joints the points give values for (a waypoint file's names).
    points : sequence of mapping
        ``{'time_from_start': s, 'positions': [...], 'velocities': [...] (optional),
        'accelerations': [...] (optional)}`` per point (a waypoint file's layout).
    t_start : float
        When the goal arrives and starts (s, >= 0).
    position_min, position_max : float or sequence, optional
        Joint limits the points must respect (rad; default none). ``None`` entries are no
        limit, as ``±inf`` (JSON has no inf: a report's copy of the settings reads back).

    Raises
    ------
    ValueError
        For a goal the controller would refuse (the message says why) or a bad start.
    """

    joints: tuple
    start: tuple
    joint_names: tuple
    points: tuple
    t_start: float = 1.0
    position_min: object = -math.inf
    position_max: object = math.inf

    def __post_init__(self):
        joints = tuple(self.joints)
        start = np.asarray(self.start, dtype=float)
        if start.shape != (len(joints),) or not np.all(np.isfinite(start)):
            raise ValueError(f'start must be {len(joints)} finite positions for {list(joints)}, '
                             f'got {self.start!r}')
        t_start = float(self.t_start)
        if not (math.isfinite(t_start) and t_start >= 0):
            raise ValueError(f't_start must be >= 0 s, got {self.t_start!r}')
        try:
            goal = TrajectoryGoal(tuple(self.joint_names), tuple(
                TrajectoryPoint(p['time_from_start'], p['positions'], p.get('velocities'),
                                p.get('accelerations')) for p in self.points))
        except (TypeError, KeyError) as error:
            raise ValueError(f'points must be mappings with time_from_start and positions: '
                             f'{error!r}') from None
        follower = TrajectoryFollower(TrajectorySettings(
            joints, _limit(self.position_min, -math.inf), _limit(self.position_max, math.inf),
            allow_partial_joints_goal=True))
        start_ns = seconds_to_ns(t_start)
        follower.hold(start, 0)
        status = follower.submit(goal, start_ns)
        if status.outcome is Outcome.REFUSED:
            raise ValueError(f'the controller would refuse these waypoints: {status.reason}')
        follower.update(start_ns, start)  # the goal starts: the follower's spline
        object.__setattr__(self, '_spline', follower.reference)
        object.__setattr__(self, '_hold', Hold(start))
        object.__setattr__(self, '_t_start', t_start)

    @property
    def n_joints(self) -> int:
        return self._spline.n_joints

    @property
    def end_s(self) -> float:
        """When the last point is reached (s)."""
        return self._t_start + self._spline.duration

    def evaluate(self, t: float):
        """Return (q_d, q̇_d, q̈_d, q_d⁽³⁾) at time t (s), each of shape (n,)."""
        if t <= self._t_start:  # the goal comes just after the state of t_start
            return self._hold.evaluate(t)
        return self._spline.evaluate(t - self._t_start)


def _limit(value, none: float):
    """A limit (one number or one per joint) with ``None`` read as ``none``."""
    if value is None:
        return none
    if np.ndim(value) == 0:
        return float(value)
    return tuple(none if v is None else float(v) for v in value)


def waypoints_reference(goal: TrajectoryGoal, joints, start, t_start: float = 1.0,
                        position_min=-math.inf, position_max=math.inf) -> dict:
    """A Scenario's ``reference`` (plain data, kind ``waypoints``) for a goal: see
    :class:`FollowedWaypoints`, which it is checked by."""
    points = []
    for point in goal.points:
        entry = {'time_from_start': point.time_from_start, 'positions': list(point.positions)}
        if point.velocities is not None:
            entry['velocities'] = list(point.velocities)
        if point.accelerations is not None:
            entry['accelerations'] = list(point.accelerations)
        points.append(entry)
    n = len(tuple(joints))

    def limits(value):  # per joint, None = no limit (JSON-safe)
        values = np.broadcast_to(np.asarray(value, dtype=float), (n,))
        return [float(v) if math.isfinite(v) else None for v in values]

    settings = {'kind': 'waypoints', 'joints': list(joints),
                'start': [float(v) for v in start], 'joint_names': list(goal.joint_names),
                'points': points, 't_start': float(t_start),
                'position_min': limits(position_min), 'position_max': limits(position_max)}
    FollowedWaypoints(**{k: v for k, v in settings.items() if k != 'kind'})  # refuses now
    return settings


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


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f'{where}: {text!r} is not a number') from None
    if not math.isfinite(value):
        raise ValueError(f'{where}: {text!r} is not finite')
    return value


def parse_waypoints_csv(text: str, source: str = 'CSV') -> TrajectoryGoal:
    """Waypoints from CSV text (format in the module docstring); starts when it arrives."""
    rows = [(number, row) for number, row in enumerate(csv.reader(io.StringIO(text)), 1)
            if row and any(c.strip() for c in row) and not row[0].lstrip().startswith('#')]
    if not rows:
        raise ValueError(f'{source}: no header row')
    header_line, header = rows[0]
    columns = [c.strip() for c in header]
    if len(set(columns)) != len(columns) or not all(columns):
        raise ValueError(f'{source} line {header_line}: column names must be distinct and '
                         f'non-empty, got {columns}')
    if TIME_COLUMN not in columns:
        raise ValueError(f'{source} line {header_line}: no {TIME_COLUMN!r} column in {columns}')
    names = [c for c in columns if c != TIME_COLUMN and not c.endswith(
        (VELOCITY_SUFFIX, ACCELERATION_SUFFIX))]
    if not names:
        raise ValueError(f'{source} line {header_line}: no joint (position) columns')
    derived = {}
    for suffix in (VELOCITY_SUFFIX, ACCELERATION_SUFFIX):
        given = [c[:-len(suffix)] for c in columns if c.endswith(suffix)]
        strays = [g for g in given if g not in names]
        if strays:
            raise ValueError(f'{source} line {header_line}: {suffix[1:]} column(s) for joint(s) '
                             f'{strays} that have no position column')
        if given and len(given) != len(names):
            raise ValueError(f'{source} line {header_line}: {suffix[1:]} columns for some joints '
                             f'only ({given}); give them for every joint {names} or none')
        derived[suffix] = bool(given)
    where = {c: i for i, c in enumerate(columns)}
    points = []
    for line, row in rows[1:]:
        if len(row) != len(columns):
            raise ValueError(f'{source} line {line}: {len(row)} values for {len(columns)} '
                             'columns')

        def values(suffix, row=row, line=line):
            return tuple(_number(row[where[n + suffix]], f'{source} line {line}, column '
                                 f'{n + suffix!r}') for n in names)

        points.append(TrajectoryPoint(
            _number(row[where[TIME_COLUMN]], f'{source} line {line}, column {TIME_COLUMN!r}'),
            values(''), values(VELOCITY_SUFFIX) if derived[VELOCITY_SUFFIX] else None,
            values(ACCELERATION_SUFFIX) if derived[ACCELERATION_SUFFIX] else None))
    return _checked(TrajectoryGoal(tuple(names), points), source)


def parse_waypoints_yaml(text: str, source: str = 'YAML') -> TrajectoryGoal:
    """Waypoints from YAML text (format in the module docstring); starts when it arrives."""
    import yaml

    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f'{source}: not valid YAML: {error}') from None
    if not isinstance(data, dict) or set(data) != {'joint_names', 'points'}:
        raise ValueError(f'{source}: expected a mapping with exactly joint_names and points, got '
                         f'{sorted(data) if isinstance(data, dict) else type(data).__name__}')
    names, raw_points = data['joint_names'], data['points']
    if not isinstance(names, list) or not isinstance(raw_points, list):
        raise ValueError(f'{source}: joint_names and points must be lists')
    keys = {'time_from_start', 'positions', 'velocities', 'accelerations'}
    points = []
    for k, raw in enumerate(raw_points):
        if not isinstance(raw, dict) or not {'time_from_start', 'positions'} <= set(raw) <= keys:
            raise ValueError(f'{source}: point {k} must be a mapping with time_from_start, '
                             f'positions and optionally velocities, accelerations; got {raw!r}')
        try:
            points.append(TrajectoryPoint(raw['time_from_start'], raw['positions'],
                                          raw.get('velocities'), raw.get('accelerations')))
        except TrajectoryRefused as error:
            raise ValueError(f'{source}: point {k}: {error}') from None
    return _checked(TrajectoryGoal(tuple(str(n) for n in names), points), source)


def _checked(goal: TrajectoryGoal, source: str) -> TrajectoryGoal:
    try:
        check_goal(goal)
    except TrajectoryRefused as error:
        raise TrajectoryRefused(f'{source}: {error}') from None
    return goal


def load_waypoints(path) -> TrajectoryGoal:
    """Waypoints from a ``.csv`` or ``.yaml`` / ``.yml`` file (formats in the module docstring).

    Raises
    ------
    ValueError
        For another suffix or a malformed file; the message names the file and the line.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.csv':
        return parse_waypoints_csv(path.read_text(), str(path))
    if suffix in ('.yaml', '.yml'):
        return parse_waypoints_yaml(path.read_text(), str(path))
    raise ValueError(f'{path}: waypoint files are .csv, .yaml or .yml')
