"""The controller's decisions, without rclpy: state in, command or refusal out.

:class:`ControllerCore` is what the controller node wraps. It takes each joint state as plain
numbers (stamp in integer nanoseconds, names, positions, velocities, efforts) and answers with
a :class:`Command` (the torques and everything the node publishes about them), or a
:class:`Refused` that says why and changes nothing. A timer call (:meth:`ControllerCore.on_timer`)
notices when the states stop; trajectory goals come in through
:meth:`ControllerCore.submit_trajectory` and their outcomes go out through
:meth:`ControllerCore.drain_statuses`.

Reference modes (``reference``):

``hold`` (the default: a real arm)
    At the first state and after every restart, q_d = the measured position, q̇_d = q̈_d = 0
    (:class:`~anat_control.reference.Hold`): the error starts at zero and the arm does not move.
``trajectory``
    Hold as above until a goal arrives, then follow it with the semantics of ros2_control's
    joint_trajectory_controller (:class:`~anat_control.reference.trajectory.TrajectoryFollower`:
    goal checks, splines from the current desired state, replacement, tolerances, outcomes).
``sinusoid``, ``quintic``
    The generators of :mod:`anat_control.reference`, sampled at t (s) since the first state, as
    in the paper's scenario: fed the states of :func:`anat_control.sim.simulate.simulate`, the
    core gives its torques bit for bit.

Stamps and time. The stamps of the states are the clock: t = (stamp − origin)·1e−9 s, the one
formula of :meth:`ControllerCore.law_time`, whose origin is chosen in one place,
:meth:`ControllerCore._time_origin_at_start` (see there for the policy). A stamp older than
the last answered one is refused; the same stamp again (a re-sent state) is answered with the
same command, without looking at the message and without counting as a sign of life for the
state timeout (a driver that repeats one state forever is a stuck driver).

Start and restart (bumpless). At the first state, after a stop (a state timeout, or
:meth:`ControllerCore.stop`, e.g. a lifecycle deactivation) and after a change of law, the law
starts afresh (``TdeLaw.reset``): its first sample has no TDE term, τ_0 = τ_init + M̄ v_0
(docs/method.md §4.3, before eq. (15) can be formed). τ_init is then the measured effort when
the state carries a finite one for every controlled joint, so the TDE starts with gravity
already in Ĥ, else the ``tau_init`` setting (after a change of law: else the last torque sent,
which the arm is under). In ``hold`` and ``trajectory`` a restart holds the measured position
(a running trajectory is aborted when the stop happens, reported with the stop's reason, e.g.
"state timeout ..."). After a stop, ``sinusoid`` and ``quintic`` hold the measured pose too
(``resume_after_stop='hold'``, the default: an arm that was left alone, fell or was moved
during a cut link is not thrown back onto a running reference; issue 8 measured 18-27× the
normal torque for that). With ``resume_after_stop='reference'`` their reference time goes on
across a restart (the arm picks the generator up where its clock has got to, a step in q_d if
the arm stood still meanwhile) unless the stamps went back, as when a simulated driver
restarts: then t starts again at 0. A restart after stale states only (no stop: the states
came late, the commands had not stopped) keeps the reference of every mode going, whatever
``resume_after_stop``.

Stale states and the newest state (real time). A state is refused as ``STALE`` when it is
older than ``max_state_age_s`` (0 = no limit; default 0.1 s,
:data:`~anat_control.control.options.DEFAULT_MAX_STATE_AGE_S`) by the receiving node's clock.
The driver's stamps come from another host's clock (or are sim time), so the age is
measured against an estimate of the stamp-to-local offset kept while running
(:class:`~anat_control.control.stamp_clock.StampClock`: age = how much longer this state took
than the least-delayed ones; the first state has age 0, a clock stepped back starts the
estimate again). A stale state changes nothing (law, reference, stamps) and is not a sign of
life: the state timeout still counts from the last state answered, so a link that delivers
only stale states ends in a state timeout as one that delivers nothing. But it is evidence
that the arm went unanswered for that long (a cut link, a stalled host; the arm's driver may
have applied zero torque meanwhile, and the TDE must not assume its commands acted): the
first fresh state after stale ones restarts the law with τ_init from its measured effort.
It is not a stop, though (the commands came late, or not at all for less than the state
timeout, which matches the driver's command timeout): the reference goes on in every mode
(``hold`` keeps its pose, a trajectory goes on; a stall of the controller's host is not a
reason to abort the user's goal, its path tolerances still apply).
:meth:`ControllerCore.on_states` answers a batch of states taken from the queue at once: only
the newest it can answer, every older one refused as ``SUPERSEDED`` (or ``STALE``, which then
restarts the law at the newest).

A command sent too late to act. When the last state's age at its answer exceeded the stamp
interval to this one, the command answering it left after this state was measured (a burst
answered state by state, a stalled controller catching up): it did not act while a_k was
measured, and eq. (15), Ĥ_k = τ_{k−1} − M̄ a_k, needs the torque that did. The core then
feeds back the state's measured effort as τ_{k−1} (``TdeLaw.applied``; with no usable
effort, the command stays). Without this, states answered in a row make τ_k = τ_{k−1} + M̄
(v_k − a_k) with an a_k that does not answer τ_{k−1}, so τ integrates the gap: the growth
that threw joint 2 in issue 8 (100 answers). On time (the age below the interval: normal
running) the command is fed back as before; :attr:`ControllerCore.late_feedbacks` counts the
other samples. In real time the node should still take every state waiting and call
:meth:`ControllerCore.on_states` (one command per batch instead of one per queued state).

Lockstep. With ``lockstep`` (the plant waits for each answer, as a lockstep plant or the
offline simulator does) no state is ever stale or superseded: the age is not measured (sim
time runs at any rate against the wall clock there, and a re-sent state comes 0.5 s late by
design) and every state is answered, so a lockstep run stays bit-identical to the offline
simulator. The same holds without ``lockstep`` when ``state_timeout_s`` and
``max_state_age_s`` are both 0: the local clock is then used for nothing
(:attr:`ControllerCore.uses_local_clock`).

Refusals (:class:`RefusalReason`): a malformed message (missing or duplicate names, lengths
that differ, JointMap's errors, an ``effort`` of another length), a non-finite position or
velocity of a controlled joint, a stamp older than the last (or so close that t does not
increase in float seconds), the law's :class:`~anat_control.laws.LawError` (e.g. a torque that
would not be finite: no non-finite torque ever leaves the core), a stale or superseded
state (above). A refused state changes nothing: neither the law, the reference, the
trajectory follower nor the stamps (a stale one only marks the law for a restart).

Counters for diagnostics: :meth:`ControllerCore.counters` (cumulative: answered, refused by
reason, repeats, stops, timeouts, the last answer's local time, the state of the trajectory)
and :meth:`ControllerCore.take_window_peaks` (max |error| per joint and the oldest state age
since the last call), read by :mod:`anat_control.control.diagnostics`.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from ..laws import LawError, LawSettings, TdeLaw, make_law
from ..reference import Hold
from ..reference.trajectory import (
    GoalStatus,
    Outcome,
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectorySettings,
    near,
)
from .answers import (  # noqa: F401 - CoreCounters: re-exported
    Command,
    CoreCounters,
    RefusalReason,
    Refused,
    Start,
    StateSample,
    Stop,
)
from .core_settings import CoreSettings
from .joint_map import JointMap, JointStateError, _as_array
from .options import (  # noqa: F401 - MODES, ON_STATE_TIMEOUT, RESUME_AFTER_STOP: re-exported
    GENERATED,
    MODES,
    ON_STATE_TIMEOUT,
    OPTIONS_BY_NAME,
    REFERENCE_MODE,
    RESUME_AFTER_STOP,
    CoreOptions,
)
from .stamp_clock import StampClock

NS_PER_S = 1_000_000_000
#: goal id of a goal the core refused before the follower saw it (no id was given out)
NO_GOAL_ID = 0


class ControllerCore(CoreSettings):
    """Stamp checks, starts and restarts, timeouts, reference switching, settings.

    Parameters
    ----------
    joints : sequence of str
        The controlled joints, in the order of the effort command; states are mapped by name.
    law_settings : LawSettings or dict, optional
        The law and its gains (default: NTSOSM-TDE with the paper's gains).
    reference : str
        One of :data:`MODES` (module docstring).
    reference_settings : mapping, optional
        ``sinusoid``: amplitude, omega, offset; ``quintic``: start, goal, duration, t_start
        (:mod:`anat_control.reference`), one value per joint where per joint. Default: the
        generator's own (for three joints).
    trajectory_settings : TrajectorySettings, optional
        Limits and tolerances of ``trajectory`` mode (default: ``TrajectorySettings(joints)``).
    options : CoreOptions, optional
        The core's own options (:mod:`anat_control.control.options`: ``state_timeout_s``,
        ``on_state_timeout``, ``max_state_age_s``, ``resume_after_stop``, ``lockstep``, each
        defined once, with its default, as a Param); default ``CoreOptions()``.
    **option_values
        Any of those options by name, replacing the value of ``options``.
    inertia_model : callable, optional
        ``q -> M(q)`` (n, n) of the controlled joints in their order (e.g.
        :class:`~anat_control.arms.inertia.ModelInertia`): the arm model the law takes M̄
        from with ``m_bar_source`` ``model``; without it that setting is refused.

    Raises
    ------
    ValueError
        For a bad joint list, mode, setting, or a reference for another number of joints.
    """

    def __init__(self, joints, law_settings: LawSettings | Mapping | None = None,
                 reference: str = 'hold', *, reference_settings: Mapping | None = None,
                 trajectory_settings: TrajectorySettings | None = None,
                 options: CoreOptions | None = None, inertia_model=None,
                 **option_values):
        self._map = JointMap(joints)
        self.joints = self._map.joints
        n = len(self.joints)
        self.mode = REFERENCE_MODE.validate(reference)
        self._generator, self._reference_settings = self._make_generator(
            reference, reference_settings)
        self._trajectory_settings = self._checked_trajectory_settings(
            trajectory_settings or TrajectorySettings(self.joints))
        self._follower = (TrajectoryFollower(self._trajectory_settings)
                          if reference == 'trajectory' else None)
        self._law_settings = self._checked_law_settings(
            LawSettings() if law_settings is None else law_settings, inertia_model)
        self._law: TdeLaw = make_law(self._law_settings, n_joints=n,
                                     inertia_model=inertia_model)
        unknown = sorted(set(option_values) - set(OPTIONS_BY_NAME))
        if unknown:
            raise TypeError(f'ControllerCore got unknown options {unknown}; known: '
                            f'{list(OPTIONS_BY_NAME)}')
        self._options: CoreOptions = (options or CoreOptions()).replace(**option_values)
        self._stamp_clock = StampClock()
        self._sync_stamp_clock()

        self._active = False          # commanding: a state was answered since the last stop
        self._law_fresh = True        # the law must start at the next state
        self._stop_reason: str | None = None
        self._origin_ns: int | None = None   # t = 0 (law_time)
        self._last_ns: int | None = None     # stamp of the last state answered
        self._last_wall: float | None = None
        self._last_command: Command | None = None
        self._hold: Hold | None = None
        self._statuses: list[GoalStatus] = []
        self._last_status: GoalStatus | None = None
        # (count, oldest age s) of the states refused as stale since the last answer: the
        # next answered state restarts the law
        self._stale: tuple[int, float] | None = None
        self._error_peak: np.ndarray | None = None   # max |q_d − q| since take_window_peaks
        self._age_peak: float | None = None          # oldest state age since then (s)
        self._timed_out = False                       # the last stop was a state timeout
        self._last_age: float | None = None           # age of the last state answered (s)
        self.late_feedbacks = 0
        self._supervisor_stop: str | None = None  # why the supervisor stopped the arm
        self.supervisor_stopped: Stop | None = None  # its Stop, until the node takes it
        #: tde_torque measured, and the last state carried no usable effort (the command
        #: sent was fed back instead): the node warns
        self.effort_missing = False
        self.answered = self.refused = self.repeated = self.stops = self.timeouts = 0
        self.refusals = dict.fromkeys(RefusalReason, 0)

    # --- what it is ----------------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def active(self) -> bool:
        """Whether it is commanding (a state was answered and no stop came since)."""
        return self._active

    @property
    def law(self) -> TdeLaw:
        """The law object (read it; change it through :meth:`configure`)."""
        return self._law

    @property
    def law_settings(self) -> LawSettings:
        """The configured law settings (``tau_init`` as set, not a measured effort)."""
        return self._law_settings

    @property
    def trajectory_settings(self) -> TrajectorySettings:
        return self._trajectory_settings

    @property
    def follower(self) -> TrajectoryFollower | None:
        """The trajectory follower of ``trajectory`` mode (read it, do not drive it)."""
        return self._follower

    @property
    def last_command(self) -> Command | None:
        """The answer to the last state, None before the first and after a stop."""
        return self._last_command

    @property
    def last_stamp_ns(self) -> int | None:
        return self._last_ns

    @property
    def options(self) -> CoreOptions:
        """The options in effect (change them through :meth:`configure`)."""
        return self._options

    @property
    def state_timeout_s(self) -> float:
        return self._options.state_timeout_s

    @property
    def on_state_timeout(self) -> str:
        return self._options.on_state_timeout

    @property
    def max_state_age_s(self) -> float:
        """The age limit in effect (s; 0 = none)."""
        return self._options.max_state_age_s

    @property
    def resume_after_stop(self) -> str:
        return self._options.resume_after_stop

    @property
    def lockstep(self) -> bool:
        return self._options.lockstep

    @property
    def uses_local_clock(self) -> bool:
        """Whether ``wall_time_s`` means anything: not in lockstep, and a state timeout or an
        age limit is set. Only then are ages measured (the age limit, the late feedback);
        a lockstep bringup (``state_timeout_s`` 0) is thus unchanged even without
        ``lockstep``."""
        return not self.lockstep and (self.state_timeout_s > 0 or self.max_state_age_s > 0)

    @property
    def stamp_clock(self) -> StampClock:
        """The stamp-to-local offset estimate behind the age check (read it)."""
        return self._stamp_clock

    def counters(self) -> CoreCounters:
        """The cumulative counters and the state of the trajectory (for diagnostics)."""
        follower = self._follower
        return CoreCounters(
            answered=self.answered,
            refused={reason.name: count for reason, count in self.refusals.items()},
            repeated=self.repeated, stops=self.stops, timeouts=self.timeouts,
            active=self._active, last_answer_local_s=self._last_wall,
            stop_reason=None if self._active else self._stop_reason,
            timed_out=not self._active and self._timed_out,
            mode=self.mode,
            goal_id=None if follower is None else follower.active_goal_id,
            pending_goal_id=None if follower is None else follower.pending_goal_id,
            last_goal_status=self._last_status,
            state_age_s=self._stamp_clock.last_age_s, clock_steps=self._stamp_clock.steps,
            late_feedbacks=self.late_feedbacks)

    def take_window_peaks(self) -> tuple[np.ndarray | None, float | None]:
        """(max |q_d − q| per joint over the states answered, the oldest age (s) of the states
        seen) since the last call, and start a new window; None for what had no sample."""
        peaks = (self._error_peak, self._age_peak)
        self._error_peak, self._age_peak = None, None
        return peaks

    # --- time ------------------------------------------------------------------------------
    def law_time(self, stamp_ns: int) -> float:
        """t (s) of a stamp: what the law and the ``sinusoid``/``quintic`` generators get.

        The arithmetic of the paper's scenario, ``(stamp_ns − origin_ns) · 1e−9`` (integer
        nanoseconds first, so a plant's ``time_ns · 1e−9`` from 0 gives the same floats).
        The law's kernel counts the terminal term's e^(−βt) from its own first sample after a
        reset, so only differences of this t reach the law (docs of ``TdeLaw``).
        """
        if self._origin_ns is None:
            raise RuntimeError('no state answered yet: t has no origin')
        return (int(stamp_ns) - self._origin_ns) * 1e-9

    def _time_origin_at_start(self, stamp_ns: int) -> int:
        """The one place where the time origin is chosen, at a start of the law.

        ``hold`` and ``trajectory``: t = 0 at every start (per restart), so t stays small and
        its floats fine. ``sinusoid`` and ``quintic``: t = 0 at the first state, and again only
        when the stamps went back (a simulated driver restarted); otherwise the reference time
        goes on across a restart, as in the paper's scenario.
        """
        if self.mode in GENERATED and self._origin_ns is not None and \
                self._last_ns is not None and stamp_ns >= self._last_ns:
            return self._origin_ns
        return stamp_ns

    # --- the loop --------------------------------------------------------------------------
    def on_state(self, stamp_ns: int, names, position, velocity, effort=None, *,
                 wall_time_s: float) -> Command | Refused:
        """Answer one joint state.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` in integer nanoseconds.
        names, position, velocity : sequences
            The message's fields (any order, extra joints ignored); ``array.array('d')`` as
            rclpy gives them, lists or arrays.
        effort : sequence, optional
            The message's ``effort``: empty or None = not given, else one per name. Used only
            when the law starts (τ_init); a non-finite value of a controlled joint then falls
            back to the ``tau_init`` setting.
        wall_time_s : float
            The receiving node's monotonic clock (s) now, as the state is answered: for the
            state timeout of :meth:`on_timer` and the state's age (``max_state_age_s``).

        Returns
        -------
        Command or Refused
        """
        stamp_ns = int(stamp_ns)
        if self._supervisor_stop is not None:
            return self._refuse(stamp_ns, RefusalReason.SUPERVISOR, self._supervisor_stop)
        if self._active and stamp_ns == self._last_ns:
            self.repeated += 1
            if self.uses_local_clock:  # a held driver's clock: the age floor moves with it
                self._stamp_clock.observe(stamp_ns, wall_time_s)
            return replace(self._last_command, repeat=True, start=None)
        try:
            q, dq = self._map.extract(names, position, velocity)
        except JointStateError as error:
            return self._refuse(stamp_ns, self._classify(names, position, velocity), str(error))
        if effort is not None and len(effort) not in (0, len(names)):
            return self._refuse(stamp_ns, RefusalReason.MALFORMED,
                                f'{len(names)} names but {len(effort)} efforts (give one per '
                                'name or none)')
        age = None
        if self.uses_local_clock:
            age = self._stamp_clock.observe(stamp_ns, wall_time_s)
            if self._age_peak is None or age > self._age_peak:
                self._age_peak = age
        if self._active:
            if stamp_ns < self._last_ns:
                return self._refuse(stamp_ns, RefusalReason.OLDER_STAMP,
                                    f'stamp {stamp_ns} ns is older than the last '
                                    f'({self._last_ns} ns)')
            t = self.law_time(stamp_ns)
            if t <= self._last_command.t:
                return self._refuse(stamp_ns, RefusalReason.OLDER_STAMP,
                                    f'stamp {stamp_ns} ns gives t = {t!r} s, not after the '
                                    'last t (float precision): the time origin is too far back')
        if age is not None and 0 < self.max_state_age_s < age:
            return self._refuse_stale(stamp_ns, age)
        starting = self._law_fresh or not self._active or self._stale is not None
        saved_origin = self._origin_ns
        saved_follower = self._follower.snapshot() if self._follower is not None else None
        hold, start, start_statuses = self._hold, None, ()
        fed_back = None
        try:
            if starting:
                start, hold, start_statuses = self._start(stamp_ns, names, q, effort)
            elif self._answered_late(stamp_ns, age):
                fed_back = self._feed_back_measured(names, effort)
            t = self.law_time(stamp_ns)
            goal_id, statuses = None, ()
            if self.mode == 'trajectory':
                sample = self._follower.update(stamp_ns, q, dq)
                q_d, dq_d, ddq_d = sample.q_d, sample.dq_d, sample.ddq_d
                q = near(q, q_d, self._follower.continuous)  # wrapped error, continuous joints
                goal_id, statuses = sample.goal_id, sample.statuses
            elif hold is not None:  # hold mode, or a generated mode held after a stop
                q_d, dq_d, ddq_d, _ = hold.evaluate(t)
            else:
                q_d, dq_d, ddq_d, _ = self._generator.evaluate(t)
            acted = None
            if self._law_settings.tde_torque == 'measured':
                acted, _ = self._measured_effort(names, effort)
                self.effort_missing = acted is None
            tau = self._law.update(t, q, dq, q_d, dq_d, ddq_d, effort=acted)
        except LawError as error:
            self._origin_ns = saved_origin
            if saved_follower is not None:
                self._follower.restore(saved_follower)
            if fed_back is not None:
                self._law.applied(fed_back)   # the torque sent, as before this state
            return self._refuse(stamp_ns, RefusalReason.LAW, str(error))
        # committed from here on
        self._collect(start_statuses)
        self._collect(statuses)
        self._hold = hold
        self._active, self._law_fresh, self._stop_reason = True, False, None
        self._stale = None
        self._last_ns, self._last_wall, self._last_age = stamp_ns, float(wall_time_s), age
        self.answered += 1
        if fed_back is not None:
            self.late_feedbacks += 1
        error_q = q_d - q
        if self._error_peak is None:
            self._error_peak = np.abs(error_q)
        else:
            np.maximum(self._error_peak, np.abs(error_q), out=self._error_peak)
        # every array is the core's own (fresh from the law, the map and the reference)
        command = Command(stamp_ns, t, tau, q_d, dq_d, ddq_d, q, dq, error_q, dq_d - dq,
                          self._law.signals, goal_id, start)
        self._last_command = command
        supervisor = self._law.supervisor
        if supervisor is not None and supervisor.stop_reason is not None:
            # The supervisor found the loop outside its band at the smallest M̄ it may use:
            # this command is not sent; the configured stop follows, and states are refused
            # until the settings change (configure) or the node is reactivated.
            reason = supervisor.stop_reason
            if supervisor.stop_joint is not None:  # the joint by its name
                joint = supervisor.stop_joint
                reason = reason.replace(f'joint {joint}:', f'{self.joints[joint]}:', 1)
            self._supervisor_stop = f'supervisor: {reason}'
            self.supervisor_stopped = self.stop(self._supervisor_stop)
            return self._refuse(stamp_ns, RefusalReason.SUPERVISOR, self._supervisor_stop)
        return command

    def take_supervisor_stop(self) -> Stop | None:
        """The :class:`Stop` the supervisor caused at the last state, once (for the node to
        send its zero command and report it); None otherwise."""
        stop, self.supervisor_stopped = self.supervisor_stopped, None
        return stop

    def _start(self, stamp_ns, names, q, effort) -> tuple[Start, Hold | None, tuple]:
        """Start the law at this state: τ_init, the time origin, the reference's anchor.

        Changes the law (reset, τ_init), the time origin and the follower; :meth:`on_state`
        undoes the last two if the law then refuses the sample (the law is restarted at the
        next start anyway).
        """
        n = self.n_joints
        measured, why_not = self._measured_effort(names, effort)
        # Active and starting: stale states came, or configure() changed the law. Neither is
        # a stop (the commands came late, or not at all for less than the state timeout, and
        # the driver kept the last one), so the law restarts but the reference goes on.
        stale = self._stale if self._active else None
        law_changed = self._active and stale is None
        if measured is not None:
            tau_init, source = measured, 'measured effort'
        elif self._active and self._last_command is not None:
            tau_init, source = self._last_command.tau.copy(), 'last torque sent'
        else:
            tau_init = np.broadcast_to(np.asarray(self._law_settings.tau_init, dtype=float),
                                       (n,)).copy()
            source = 'tau_init setting' + (f' ({why_not})' if why_not else '')
        statuses = ()
        if law_changed:
            cause, origin, hold = 'law changed', self._origin_ns, self._hold
        elif stale is not None:
            cause = (f'restart after: {stale[0]} stale state{"s" if stale[0] > 1 else ""} '
                     f'(up to {stale[1]:.3g} s old, max_state_age_s = '
                     f'{self.max_state_age_s:g})')
            origin, hold = self._origin_ns, self._hold
        else:
            if self._stop_reason is None:
                cause = 'first state'
            else:
                cause = f'restart after: {self._stop_reason}'
            # a generated mode holds after a stop, and keeps holding once it does
            resume_held = self.mode in GENERATED and (
                self._hold is not None
                or (self._stop_reason is not None and self.resume_after_stop == 'hold'))
            origin = stamp_ns if resume_held else self._time_origin_at_start(stamp_ns)
            hold = Hold(q) if self.mode == 'hold' or resume_held else None
            if self._follower is not None:
                statuses = self._follower.hold(q, stamp_ns, f'restart ({cause})')
        restarted = origin != self._origin_ns or self._origin_ns is None
        self._law.reset()
        configured = np.broadcast_to(np.asarray(self._law_settings.tau_init, dtype=float), (n,))
        if np.array_equal(tau_init, configured):
            self._law.configure(self._law_settings)
        else:
            self._law.configure(self._law_settings.replace(tau_init=tau_init.tolist()))
        self._origin_ns = origin
        start = Start(cause=cause, tau_init=tau_init, tau_init_from=source,
                      time_origin_ns=origin, time_restarted=restarted)
        return start, hold, statuses

    def _answered_late(self, stamp_ns, age) -> bool:
        """Whether the last command left after this state was measured: the last state's age
        when answered exceeded the stamp interval to this one (a burst answered state by
        state, a stalled controller catching up). Never in lockstep (no ages)."""
        return (age is not None and self._last_age is not None
                and self._last_age * NS_PER_S > stamp_ns - self._last_ns)

    def _feed_back_measured(self, names, effort) -> np.ndarray | None:
        """Eq. (15)'s τ_{k−1} must be the torque that acted while a_k was measured. When the
        last command left too late to act (:meth:`_answered_late`), that is the measured effort,
        not the command: feed it back (``TdeLaw.applied``). Returns the torque it replaced, to
        restore if the law refuses the sample; None when no usable effort came (then the
        command stays fed back)."""
        measured, _ = self._measured_effort(names, effort)
        if measured is None:
            return None
        replaced = self._last_command.tau.copy()
        self._law.applied(measured)
        return replaced

    def _measured_effort(self, names, effort) -> tuple[np.ndarray | None, str]:
        """The controlled joints' efforts, or None and why not (empty = not given)."""
        if effort is None or len(effort) == 0:
            return None, ''
        values = _as_array(effort)[self._map.indices(names)].astype(float, copy=True)
        bad = [self.joints[i] for i in np.flatnonzero(~np.isfinite(values))]
        if bad:
            return None, f'measured effort not finite for {bad}'
        return values, ''

    def _classify(self, names, position, velocity) -> RefusalReason:
        """NOT_FINITE when the names and lengths are right (so the values were the matter)."""
        n = len(names)
        if len(position) != n or len(velocity) != n:
            return RefusalReason.MALFORMED
        try:
            self._map.indices(names)
        except JointStateError:
            return RefusalReason.MALFORMED
        return RefusalReason.NOT_FINITE

    def _refuse(self, stamp_ns, reason, message) -> Refused:
        self.refused += 1
        self.refusals[reason] += 1
        return Refused(stamp_ns, reason, message)

    def _refuse_stale(self, stamp_ns, age) -> Refused:
        """Refuse a stale state; while commanding, the next answered state restarts the law."""
        if self._active:
            count, oldest = self._stale or (0, 0.0)
            self._stale = (count + 1, max(oldest, age))
        return self._refuse(stamp_ns, RefusalReason.STALE,
                            f'state is {age:.3g} s old (max_state_age_s = '
                            f'{self.max_state_age_s:g}; its delay beyond that of the '
                            'least-delayed states)')

    def _collect(self, statuses) -> None:
        if statuses:
            self._statuses.extend(statuses)
            self._last_status = statuses[-1]

    # --- batches ---------------------------------------------------------------------------
    def on_states(self, states, *, wall_time_s: float) -> list[Command | Refused]:
        """Answer the states taken from the queue at once: in real time, the newest only.

        Parameters
        ----------
        states : sequence of :class:`StateSample` (or tuples in its order)
            Every state waiting when the node looked, in the order received.
        wall_time_s : float
            The node's monotonic clock now (as :meth:`on_state`).

        Returns
        -------
        list of Command or Refused
            One answer per state, in the order given. With ``lockstep`` every state is
            answered in that order (:meth:`on_state` on each). Otherwise the states are tried
            newest stamp first until one is answered (a refused one keeps its own reason);
            every state older than the answered one is refused without being looked at,
            as ``STALE`` when older than ``max_state_age_s`` (the law then restarts at the
            answered state, module docstring), else ``SUPERSEDED``. The node publishes only
            the commands (normally one).
        """
        states = [StateSample(*state) for state in states]
        if self.lockstep or len(states) <= 1:
            return [self.on_state(*state, wall_time_s=wall_time_s) for state in states]
        newest_first = sorted(range(len(states)), key=lambda i: int(states[i].stamp_ns),
                              reverse=True)
        answers: list = [None] * len(states)
        # The older states are judged first, against the estimate as it is (taken by the
        # clock, a stale state older than the newest would look like a clock stepped back):
        # a stale one marks the law for a restart at the state answered below.
        for j in newest_first[1:]:
            age = self._stale_age(states[j].stamp_ns, wall_time_s)
            if age is not None:
                answers[j] = self._refuse_stale(int(states[j].stamp_ns), age)
        answered_ns, newer_stale = None, False
        for i in newest_first:
            if answers[i] is not None:
                continue
            stamp_ns = int(states[i].stamp_ns)
            if answered_ns is not None:
                answers[i] = self._refuse(stamp_ns, RefusalReason.SUPERSEDED,
                                          f'the newer state at {answered_ns} ns was answered')
            elif newer_stale:  # older than a stale state at the same moment: staler
                answers[i] = self._refuse_stale(
                    stamp_ns, self._stamp_clock.age(stamp_ns, wall_time_s))
            else:
                answers[i] = self.on_state(*states[i], wall_time_s=wall_time_s)
                if isinstance(answers[i], Command):
                    answered_ns = stamp_ns
                elif answers[i].reason is RefusalReason.STALE:
                    newer_stale = True
        return answers

    def _stale_age(self, stamp_ns, wall_time_s) -> float | None:
        """The age (s) of a state that is stale by the current estimate, else None."""
        if self.max_state_age_s <= 0 or self._stamp_clock.offset_s is None:
            return None
        age = self._stamp_clock.age(stamp_ns, wall_time_s)
        return age if age > self.max_state_age_s else None

    def on_timer(self, wall_time_s: float) -> Stop | None:
        """Call periodically; a :class:`Stop` once when no state came for ``state_timeout_s``.

        After it the core answers nothing until the next state, which restarts the law.
        """
        if not (self._active and self.state_timeout_s > 0 and self._last_wall is not None):
            return None
        silent = float(wall_time_s) - self._last_wall
        if silent <= self.state_timeout_s:
            return None
        stop = self.stop(f'state timeout: no joint state for {silent:.3g} s '
                         f'(state_timeout_s = {self.state_timeout_s:g})', silent_s=silent)
        self.timeouts += 1
        self._timed_out = True
        return stop

    def stop(self, reason: str = 'stop requested', *, zero: bool | None = None,
             silent_s: float | None = None) -> Stop | None:
        """Stop commanding now (a state timeout, a lifecycle deactivation); None if stopped.

        A running trajectory is aborted and a waiting one dropped, with ``reason``. The next
        state restarts the law (module docstring). ``zero``: whether the :class:`Stop` carries
        a zero command (default: ``on_state_timeout == 'zero'``).
        """
        if not self._active:
            return None
        statuses = ()
        if self._follower is not None:
            statuses = self._follower.hold(self._last_command.q, self._last_ns, reason)
            self._collect(statuses)
        self._active = False
        self._law_fresh = True
        self._stale = None  # the restart's cause is the stop
        self._timed_out = False
        self._stop_reason = reason
        self._last_command = None
        self.stops += 1
        if zero is None:
            zero = self.on_state_timeout == 'zero'
        return Stop(reason=reason, last_stamp_ns=self._last_ns,
                    zero_command=np.zeros(self.n_joints) if zero else None,
                    statuses=tuple(statuses), silent_s=silent_s)

    # --- trajectories ----------------------------------------------------------------------
    def submit_trajectory(self, goal: TrajectoryGoal) -> GoalStatus:
        """Accept or refuse a goal (``trajectory`` mode), its time "now" the last state's stamp.

        Refused (with the reason, nothing changed) when not in ``trajectory`` mode, before the
        first state, while stopped, or by the follower's checks. The status is also collected
        for :meth:`drain_statuses`. A goal refused here before the follower saw it has goal id
        :data:`NO_GOAL_ID`.
        """
        now_ns = self._last_ns if self._last_ns is not None else 0
        if self._follower is None:
            status = GoalStatus(NO_GOAL_ID, Outcome.REFUSED, 'the controller is not in trajectory '
                                f'mode (reference is {self.mode!r})', now_ns)
        elif self._stop_reason is not None and not self._active:
            status = GoalStatus(NO_GOAL_ID, Outcome.REFUSED, 'the controller is stopped '
                                f'({self._stop_reason}); send the goal once states are back',
                                now_ns)
        else:  # before the first state the follower refuses it: no desired state to start from
            status = self._follower.submit(goal, now_ns)
        self._collect((status,))
        return status

    def cancel_trajectory(self, goal_id: int) -> GoalStatus | None:
        """Cancel a goal (the FollowJointTrajectory action's cancel): a running one holds the
        desired position of the last state, a waiting one is dropped. Its ``CANCELED`` status
        (also collected for :meth:`drain_statuses`), or None when it had already ended."""
        if self._follower is None:
            return None
        statuses = self._follower.cancel(goal_id)
        self._collect(statuses)
        return statuses[0] if statuses else None

    def drain_statuses(self) -> list[GoalStatus]:
        """The goal statuses decided since the last call, oldest first (for the status topic)."""
        statuses, self._statuses = self._statuses, []
        return statuses
