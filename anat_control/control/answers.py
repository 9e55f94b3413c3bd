"""What the controller core answers: a command, a refusal, a start, a stop, its counters.

Plain data (:mod:`anat_control.control.core` makes them; the node and the diagnostics read
them), and the JSON form of the settings the core reports.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
import enum
import math
from typing import NamedTuple

import numpy as np

from ..reference.trajectory import GoalStatus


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
    """One joint state as ``ControllerCore.on_state`` takes it (for ``on_states``)."""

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
