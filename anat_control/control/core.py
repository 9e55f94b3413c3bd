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
older than ``max_state_age_s`` (0 = no limit; by default :data:`DEFAULT_MAX_STATE_AGE_S`, but
0 when ``state_timeout_s`` is 0: a controller that never times its states out uses the local
clock for nothing, as in the lockstep bringup, where wall time means nothing) by the
receiving node's clock. The driver's stamps come from another host's clock (or are sim time),
so the age is measured against an estimate of the stamp-to-local offset kept while running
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
simulator. The same holds without ``lockstep`` when ``state_timeout_s`` is 0 and no
``max_state_age_s`` is given (as the lockstep bringup sets it): the local clock is then used
for nothing (:attr:`ControllerCore.uses_local_clock`).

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
from dataclasses import dataclass, fields, replace
import enum
import math
from typing import NamedTuple

import numpy as np

from ..laws import LAW_PARAMETERS, LawError, LawSettings, TdeLaw, make_law
from ..reference import Hold, make_reference
from ..reference.trajectory import (
    GoalStatus,
    Outcome,
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectorySettings,
    near,
)
from .joint_map import JointMap, JointStateError, _as_array
from .stamp_clock import StampClock

MODES = ('hold', 'trajectory', 'sinusoid', 'quintic')
GENERATED = ('sinusoid', 'quintic')  # reference modes sampled at t, not anchored to the arm
ON_STATE_TIMEOUT = ('zero', 'silent')
RESUME_AFTER_STOP = ('hold', 'reference')
NS_PER_S = 1_000_000_000
#: max_state_age_s by default (s). Above what a healthy link and host add to a state's delay
#: (scheduling jitter of a non-real-time host, ms; a reliable sample repaired by DDS, tens of
#: ms), so fresh states are never refused; far below the cut's queue (states up to 1.07 s old
#: in issue 8) and below the 0.5 s state and command timeouts, so a cut shorter than the
#: timeouts is caught too; and 10 periods at 100 Hz (100 at 1 kHz): a command computed from
#: a state older than that acts on an arm that has moved on under another torque.
DEFAULT_MAX_STATE_AGE_S = 0.1
#: goal id of a goal the core refused before the follower saw it (no id was given out)
NO_GOAL_ID = 0


class RefusalReason(enum.Enum):
    """Why a state was not answered."""

    MALFORMED = 'malformed message'
    NOT_FINITE = 'non-finite value'
    OLDER_STAMP = 'stamp older than the last'
    LAW = 'refused by the law'
    STALE = 'older than max_state_age_s'
    SUPERSEDED = 'a newer state was answered'
    SUPERVISOR = 'stopped by the supervisor'


class StateSample(NamedTuple):
    """One joint state as :meth:`ControllerCore.on_state` takes it (for :meth:`on_states`)."""

    stamp_ns: int
    names: object
    position: object
    velocity: object
    effort: object = None


@dataclass(frozen=True)
class CoreCounters:
    """The core's cumulative counters (:meth:`ControllerCore.counters`), for diagnostics.

    ``refused`` is by :class:`RefusalReason` value (every reason, 0 when none);
    ``last_answer_local_s`` the local time (``wall_time_s``) of the last state answered (None
    before any); ``stop_reason`` the reason of the last stop while stopped (None when active
    or never stopped), ``timed_out`` whether that stop was a state timeout; ``goal_id`` /
    ``pending_goal_id`` the trajectory goals running and waiting (``trajectory`` mode),
    ``last_goal_status`` the last goal outcome decided; ``state_age_s`` the age of the last
    state seen (None in lockstep), ``clock_steps`` how often the stamps' clock stepped back,
    ``late_feedbacks`` the samples whose τ_{k−1} was the measured effort (module docstring).
    """

    answered: int
    refused: Mapping
    repeated: int
    stops: int
    timeouts: int
    active: bool
    last_answer_local_s: float | None
    stop_reason: str | None
    timed_out: bool
    mode: str
    goal_id: int | None
    pending_goal_id: int | None
    last_goal_status: GoalStatus | None
    state_age_s: float | None
    clock_steps: int
    late_feedbacks: int


@dataclass(frozen=True)
class Refused:
    """A state the core did not answer; nothing changed. ``message`` says what is wrong."""

    stamp_ns: int
    reason: RefusalReason
    message: str

    def __str__(self) -> str:
        return f'state at {self.stamp_ns} ns refused ({self.reason.value}): {self.message}'


@dataclass(frozen=True)
class Start:
    """How the law (re)started at a state.

    Attributes
    ----------
    cause : ``'first state'``, ``'restart after: <reason of the stop>'`` or ``'law changed'``.
    tau_init : τ_init of the law's first sample (N·m, controller joint order).
    tau_init_from : ``'measured effort'``, ``'tau_init setting'`` (with why, when an effort was
        given but not usable) or ``'last torque sent'``.
    time_origin_ns : the stamp at which t = 0.
    time_restarted : whether t starts again at 0 at this state (else the reference time goes
        on, ``sinusoid``/``quintic`` only).
    """

    cause: str
    tau_init: np.ndarray
    tau_init_from: str
    time_origin_ns: int
    time_restarted: bool

    def describe(self) -> str:
        """One log line."""
        clock = 't restarts at 0' if self.time_restarted else 'reference time goes on'
        return f'law started ({self.cause}): τ_init from {self.tau_init_from}, {clock}'


@dataclass(frozen=True)
class Command:
    """The answer to one state. Arrays are per controlled joint, in the controller's order.
    The core keeps the last answer (a repeat shares its arrays, a stop holds its q): do not
    modify them.

    ``q_d, dq_d, ddq_d`` are the reference, ``q, dq`` the feedback, ``error_q, error_dq`` the
    error as JTC's controller state gives it (reference − feedback; the law's ε of eq. (4) is
    q − q_d = −error_q) and ``tau`` the output. ``signals`` are the law's τ, ε, σ (eq. 4),
    S (eq. 9) and Ĥ (eq. 15) of the sample (:data:`anat_control.laws.SIGNALS`). ``t`` is the
    law's time (s). ``goal_id`` is the trajectory goal being followed (None otherwise),
    ``start`` is set when the law (re)started at this state, and ``repeat`` is True when this
    is the answer to a re-sent stamp (the node then only re-sends the command).
    """

    stamp_ns: int
    t: float
    tau: np.ndarray
    q_d: np.ndarray
    dq_d: np.ndarray
    ddq_d: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    error_q: np.ndarray
    error_dq: np.ndarray
    signals: Mapping
    goal_id: int | None = None
    start: Start | None = None
    repeat: bool = False


@dataclass(frozen=True)
class Stop:
    """The core stopped commanding (a state timeout or :meth:`ControllerCore.stop`).

    ``zero_command`` is the one zero-effort command to send, or None (``silent``);
    ``statuses`` the goals aborted by the stop (also in :meth:`ControllerCore.drain_statuses`);
    ``silent_s`` how long no state came (None for a requested stop).
    """

    reason: str
    last_stamp_ns: int | None
    zero_command: np.ndarray | None
    statuses: tuple
    silent_s: float | None = None


def _json_ready(value):
    """Plain JSON values: lists for arrays and tuples, None for inf and NaN."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class ControllerCore:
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
    state_timeout_s : float
        Stop commanding when no state came for this long (s of ``wall_time_s``); 0 = never.
    on_state_timeout : ``'zero'`` (send one zero command on a stop) or ``'silent'``.
    max_state_age_s : float, optional
        Refuse (``STALE``) a state older than this (s, by the offset-corrected local clock;
        module docstring); 0 = no limit. Default (None): :data:`DEFAULT_MAX_STATE_AGE_S`,
        or 0 while ``state_timeout_s`` is 0.
    lockstep : bool
        The plant waits for each answer (a lockstep plant, the offline simulator): no age
        check, and :meth:`on_states` answers every state. Default False (real time).
    resume_after_stop : ``'hold'`` or ``'reference'``
        What ``sinusoid`` and ``quintic`` do at the restart after a stop: hold the measured
        pose (default) or go on with the reference time (module docstring).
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
                 state_timeout_s: float = 0.5, on_state_timeout: str = 'zero',
                 max_state_age_s: float | None = None, lockstep: bool = False,
                 resume_after_stop: str = 'hold', inertia_model=None):
        self._map = JointMap(joints)
        self.joints = self._map.joints
        n = len(self.joints)
        if reference not in MODES:
            raise ValueError(f'reference must be one of {list(MODES)}, got {reference!r}')
        self.mode = reference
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
        self.state_timeout_s, self.on_state_timeout = self._checked_timeout(
            state_timeout_s, on_state_timeout)
        self._max_age_given = (None if max_state_age_s is None else
                               self._checked_age(max_state_age_s))
        if not isinstance(lockstep, (bool, np.bool_)):
            raise ValueError(f'lockstep must be True or False, got {lockstep!r}')
        self.lockstep = bool(lockstep)
        self.resume_after_stop = self._checked_resume(resume_after_stop)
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
    def max_state_age_s(self) -> float:
        """The age limit in effect (s; 0 = none): as given, else the default (see Parameters)."""
        if self._max_age_given is not None:
            return self._max_age_given
        return DEFAULT_MAX_STATE_AGE_S if self.state_timeout_s > 0 else 0.0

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
            self._supervisor_stop = f'supervisor: {supervisor.stop_reason}'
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

    # --- settings --------------------------------------------------------------------------
    def configure(self, law_settings: LawSettings | Mapping | None = None,
                  trajectory_settings: TrajectorySettings | None = None, *,
                  state_timeout_s: float | None = None,
                  on_state_timeout: str | None = None,
                  max_state_age_s: float | None = None,
                  resume_after_stop: str | None = None) -> dict:
        """Change settings at run time; everything is validated before anything changes.

        A change of law (``law``) restarts it at the next state (bumpless: τ_init from the
        measured effort, else the last torque sent); gains take effect at the next state.

        Returns
        -------
        dict
            :meth:`settings`, as now in effect.

        Raises
        ------
        ValueError
            Naming what is wrong; nothing changed then.
        """
        law = self._law_settings if law_settings is None else \
            self._checked_law_settings(law_settings)
        trajectory = self._trajectory_settings if trajectory_settings is None else \
            self._checked_trajectory_settings(trajectory_settings)
        timeout, on_timeout = self._checked_timeout(
            self.state_timeout_s if state_timeout_s is None else state_timeout_s,
            self.on_state_timeout if on_state_timeout is None else on_state_timeout)
        max_age = self._max_age_given if max_state_age_s is None else \
            self._checked_age(max_state_age_s)
        resume = self.resume_after_stop if resume_after_stop is None else \
            self._checked_resume(resume_after_stop)
        if law.law != self._law_settings.law:
            self._law_fresh = True
        if self._supervisor_stop is not None:  # new settings: the user has seen the stop
            self._supervisor_stop = None
            self._law_fresh = True
        self._law.configure(law)
        self._law_settings = law
        if self._follower is not None:
            self._follower.configure(trajectory)
        self._trajectory_settings = trajectory
        self.state_timeout_s, self.on_state_timeout = timeout, on_timeout
        self._max_age_given = max_age
        self.resume_after_stop = resume
        self._sync_stamp_clock()
        return self.settings()

    def settings(self) -> dict:
        """The effective settings as JSON-ready values (inf as null), for the settings topic.

        ``law`` is every law setting with per-joint ones as one value per joint
        (``LawSettings.from_dict`` reads it back); ``reference`` the mode and its parameters;
        ``trajectory`` the limits and tolerances (used in ``trajectory`` mode); the timeouts and
        the joints.
        """
        n = self.n_joints
        law = {}
        for param in LAW_PARAMETERS:
            value = getattr(self._law_settings, param.name)
            if param.type == 'per_joint':
                value = np.broadcast_to(np.asarray(value, dtype=float), (n,))
            law[param.name] = value
        trajectory = {f.name: getattr(self._trajectory_settings, f.name)
                      for f in fields(self._trajectory_settings) if f.name != 'joints'}
        return _json_ready({
            'joints': list(self.joints),
            'law': law,
            'reference': {'mode': self.mode, **self._reference_settings},
            'time_origin': (('first state; after a stop the measured pose is held'
                             if self.resume_after_stop == 'hold' else
                             'first state; goes on across restarts unless the stamps go back')
                            if self.mode in GENERATED else 'every start of the law'),
            'resume_after_stop': self.resume_after_stop,
            'trajectory': trajectory,
            'state_timeout_s': self.state_timeout_s,
            'on_state_timeout': self.on_state_timeout,
            'max_state_age_s': self.max_state_age_s,
            'lockstep': self.lockstep,
            'supervisor': self.supervisor_report(),
            # where M̄(q) of m_bar_source model comes from (None: no model given)
            'inertia_model': getattr(self._law.inertia_model, 'source',
                                     None if self._law.inertia_model is None else 'given'),
        })

    def supervisor_report(self) -> dict | None:
        """The supervisor's M̄ in effect, its measured TDE gains, its changes and a stop
        (None without a supervisor)."""
        supervisor = self._law.supervisor
        if supervisor is None:
            return None
        return _json_ready({
            'm_bar': supervisor.m_bar, 'scale': supervisor.scale,
            'measured_tde_gain': supervisor.measured_gain,
            'events': [event.to_dict(self.joints) for event in supervisor.events],
            'stop': self._supervisor_stop})

    # --- checks ----------------------------------------------------------------------------
    def _checked_law_settings(self, settings, inertia_model=None) -> LawSettings:
        if isinstance(settings, Mapping):
            settings = LawSettings.from_dict(dict(settings))
        if not isinstance(settings, LawSettings):
            raise ValueError(f'law settings must be a LawSettings or a mapping, got {settings!r}')
        settings.arrays(self.n_joints)  # every field, for this many joints (names the field)
        law = getattr(self, '_law', None)
        if settings.m_bar_source == 'model' and inertia_model is None and \
                (law is None or law.inertia_model is None):
            raise ValueError("m_bar_source model needs the arm's model: the controller has "
                             "none (parameters 'model_file', 'robot_description')")
        return settings

    def _checked_trajectory_settings(self, settings) -> TrajectorySettings:
        if not isinstance(settings, TrajectorySettings):
            raise ValueError(f'trajectory settings must be a TrajectorySettings, got {settings!r}')
        if tuple(settings.joints) != self.joints:
            raise ValueError(f'trajectory settings are for joints {list(settings.joints)}, the '
                             f'controller controls {list(self.joints)}')
        return settings

    @staticmethod
    def _checked_timeout(timeout, on_timeout) -> tuple[float, str]:
        try:
            timeout = float(timeout)
        except (TypeError, ValueError):
            raise ValueError(f'state_timeout_s must be a number of seconds, got {timeout!r}') \
                from None
        if not (math.isfinite(timeout) and timeout >= 0):
            raise ValueError(f'state_timeout_s must be >= 0 s (0 = off), got {timeout!r}')
        if on_timeout not in ON_STATE_TIMEOUT:
            raise ValueError(f'on_state_timeout must be one of {list(ON_STATE_TIMEOUT)}, got '
                             f'{on_timeout!r}')
        return timeout, on_timeout

    @staticmethod
    def _checked_resume(resume) -> str:
        if resume not in RESUME_AFTER_STOP:
            raise ValueError(f'resume_after_stop must be one of {list(RESUME_AFTER_STOP)}, got '
                             f'{resume!r}')
        return resume

    @staticmethod
    def _checked_age(max_age) -> float:
        try:
            max_age = float(max_age)
        except (TypeError, ValueError):
            raise ValueError(f'max_state_age_s must be a number of seconds, got {max_age!r}') \
                from None
        if not (math.isfinite(max_age) and max_age >= 0):
            raise ValueError(f'max_state_age_s must be >= 0 s (0 = no limit), got {max_age!r}')
        return max_age

    def _sync_stamp_clock(self) -> None:
        """A stamp going back and older than the age limit is a clock step (a reordered state
        that old would be refused anyway); without a limit, the estimator's default."""
        self._stamp_clock.step_s = self.max_state_age_s or DEFAULT_MAX_STATE_AGE_S

    def _make_generator(self, mode, settings) -> tuple[object | None, dict]:
        """The sinusoid or quintic generator and its effective parameters (for settings())."""
        if mode not in GENERATED:
            if settings:
                raise ValueError(f'reference_settings are for sinusoid or quintic, not {mode!r}')
            return None, {}
        generator = make_reference(mode, **dict(settings or {}))
        if generator.n_joints != self.n_joints:
            raise ValueError(f'the {mode} reference has {generator.n_joints} joints, the '
                             f'controller {self.n_joints} ({list(self.joints)})')
        effective = {}
        for f in fields(generator):
            value = getattr(generator, f.name)
            if value is None:  # the sinusoid's offset: zeros
                value = np.zeros(self.n_joints)
            effective[f.name] = (np.broadcast_to(np.asarray(value, dtype=float),
                                                 (self.n_joints,))
                                 if np.ndim(value) else float(value))
        return generator, effective
