"""Offline: a waypoint goal as the controller would follow it (reference kind
``waypoints``)."""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .. import Hold
from .follower import Outcome, TrajectoryFollower
from .goal import TrajectoryGoal, TrajectoryPoint, seconds_to_ns
from .tolerances import TrajectorySettings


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
