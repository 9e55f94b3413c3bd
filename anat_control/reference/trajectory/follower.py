"""The follower: the controller's active reference, switched between hold and goals.

The follower's cycle: ``hold(q_measured, stamp)`` at the first state and after a restart;
``submit(goal, now_ns)`` when a message arrives (``ACCEPTED`` or ``REFUSED`` with the reason);
``update(stamp, q, q̇)`` per state, giving a :class:`FollowerSample` (q_d … q_d⁽³⁾ and the
outcomes decided: ``SUCCEEDED``, ``ABORTED``, ``REPLACED``, each with its reason);
``configure(settings)`` for run-time changes of limits and tolerances.

Timing. ``start_time_ns`` 0 = start now. A start in the future keeps the current reference
until then; a start in the past (ending in the future) starts now from the current desired
state towards the first point still ahead, the earlier points dropped (the ROS 1
"trajectory replacement" semantics JTC's docs describe; JTC in ROS 2 would jump into the
segment under way). One goal waits at a time: a newer one replaces a waiting one (JTC). A new
goal replaces the running one at its start time, from the desired state of that time.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
import enum

import numpy as np

from .. import Hold
from .goal import (
    CAUSE_GOAL,
    CAUSE_OLD_STAMP,
    CAUSE_PATH,
    NS_PER_S,
    TrajectoryGoal,
    TrajectoryRefused,
    check_goal,
    check_points,
    controller_index,
    seconds_to_ns,
)
from .spline import HeldPoints, SplineTrajectory
from .tolerances import (
    TrajectorySettings,
    _describe,
    _GoalLimits,
    _override,
    goal_limits,
    near,
)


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
        names = goal.joint_names
        index = controller_index(goal, self.settings)
        limits = goal_limits(goal, self.settings)
        check_points(goal, self.settings, index)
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
