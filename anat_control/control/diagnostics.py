"""What the controller and the plant publish on ``/diagnostics``, as plain python data.

Each node publishes one ``diagnostic_msgs/DiagnosticStatus`` per second (in a
``DiagnosticArray``). This module decides everything in it; the node only converts a
:class:`DiagnosticReport` (name, level, message, hardware id, [(key, value string)]) into the
message (``level`` is the message's byte: :data:`OK` = 0, :data:`WARN` = 1, :data:`ERROR` = 2,
as ``DiagnosticStatus.OK/WARN/ERROR``).

Windows. A report covers the time since the previous one (the first: since the object was
made): rates are counts in the window over its length, "in window" counts are differences of
the cumulative counters, peaks are over the window. Totals since the start are given too, so
a reader that missed a report loses nothing.

Levels (the rules, in order; the message says every reason, most severe first):

controller (:class:`ControllerDiagnostics`)
    ERROR while stopped by a state timeout (no command is being sent; it ends with the next
    state answered). WARN while the managed node is not active (unconfigured, inactive:
    :func:`unconfigured_report`, or ``lifecycle_state``); WARN when, in the window, states
    were refused (any reason: malformed, non-finite, older stamp, law, stale, superseded),
    states were answered too late for the previous command to act (the controller fell
    behind: the TDE was fed the measured effort), a state timeout came and went, a trajectory
    goal was aborted or refused; or while no state was answered yet, or while stopped on
    request (e.g. deactivated). OK otherwise.
plant (:class:`PlantDiagnostics`)
    ERROR while the command timeout holds (zero torque applied, or in lockstep: time does
    not advance). WARN when, in the window, commands were refused or a command timeout came
    and went; or while no command came yet (real time: the brakes hold). OK otherwise.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math

import numpy as np

from ..reference.trajectory import Outcome

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}
CONTROLLER_NAME = 'anat_controller'
PLANT_NAME = 'anat_plant'
BAD_OUTCOMES = (Outcome.ABORTED, Outcome.REFUSED)


@dataclass(frozen=True)
class DiagnosticReport:
    """One DiagnosticStatus as plain data: ``values`` are (key, value) string pairs."""

    name: str
    level: int
    message: str
    values: tuple
    hardware_id: str = ''

    def value(self, key: str) -> str:
        """The value of ``key``.

        Raises
        ------
        KeyError
            Naming the key and the keys there are.
        """
        for k, v in self.values:
            if k == key:
                return v
        raise KeyError(f'no diagnostic value {key!r}; there are {[k for k, _ in self.values]}')


def number(value, digits: int = 6) -> str:
    """A float as a diagnostic value: ``%g`` with ``digits`` significant digits; 'none' for
    None, 'nan'/'inf' as Python writes them."""
    if value is None:
        return 'none'
    value = float(value)
    return f'{value:.{digits}g}' if math.isfinite(value) else str(value)


def _level_and_message(errors: list, warnings: list, ok: str) -> tuple[int, str]:
    if errors:
        return ERROR, '; '.join(errors + warnings)
    if warnings:
        return WARN, '; '.join(warnings)
    return OK, ok


def _counts_text(counts: Mapping) -> str:
    return ', '.join(f'{name.lower()} {count}' for name, count in counts.items() if count)


class ControllerDiagnostics:
    """Reports of a :class:`~anat_control.control.core.ControllerCore`, one per window.

    Parameters
    ----------
    core : ControllerCore
        Read through ``counters()`` and ``take_window_peaks()`` (which starts a new window:
        no one else should call it).
    now_s : float
        The node's monotonic clock now: the first window starts here.
    name, hardware_id : str
        Of the DiagnosticStatus.
    """

    def __init__(self, core, now_s: float, *, name: str = CONTROLLER_NAME,
                 hardware_id: str = ''):
        self.core = core
        self.name = name
        self.hardware_id = hardware_id
        self._previous = core.counters()
        self._previous_s = float(now_s)
        self._supervisor_events = self._events_now()
        core.take_window_peaks()  # the first window starts now

    def _events_now(self) -> int:
        report = self.core.supervisor_report()
        return 0 if report is None else len(report['events'])

    def _supervisor_part(self, warnings: list) -> list:
        """The supervisor's values (M̄ scale and measured TDE gain per joint, its changes)
        and a WARN for the M̄ it lowered in this window (none without a supervisor)."""
        report = self.core.supervisor_report()
        if report is None:
            return []
        events = report['events']
        new = events[self._supervisor_events:]
        self._supervisor_events = len(events)
        if new:
            lowered = sorted({event['joint'] for event in new})
            warnings.append(f'supervisor lowered M̄ of {", ".join(lowered)} '
                            f'({len(new)} change{"s" if len(new) > 1 else ""} in the last '
                            f'window): {new[-1]["what"]}')
        return [('supervisor changes', str(len(events))),
                ('supervisor last change', '' if not events else
                 f'{events[-1]["joint"]} at {events[-1]["t"]:.3f} s: {events[-1]["what"]}'),
                *((f'supervisor m_bar scale {joint}', number(report['scale'][i]))
                  for i, joint in enumerate(self.core.joints)),
                *((f'supervisor measured tde gain {joint}',
                   number(report['measured_tde_gain'][i]))
                  for i, joint in enumerate(self.core.joints))]

    def report(self, now_s: float, lifecycle_state: str = 'active') -> DiagnosticReport:
        """The report of the window since the previous one (or since construction).

        ``lifecycle_state``: the managed node's state label; anything but ``active`` is a
        WARN (configured, not commanding: no state is answered).
        """
        now_s = float(now_s)
        counters, before = self.core.counters(), self._previous
        error_peak, age_peak = self.core.take_window_peaks()
        window = now_s - self._previous_s
        self._previous, self._previous_s = counters, now_s

        received_before = before.answered + before.repeated + sum(before.refused.values())
        received = counters.answered + counters.repeated + sum(counters.refused.values())
        refused_now = {reason: counters.refused[reason] - before.refused.get(reason, 0)
                       for reason in counters.refused}
        timeouts_now = counters.timeouts - before.timeouts
        status = counters.last_goal_status
        new_status = status is not None and status is not before.last_goal_status

        errors, warnings = [], []
        if lifecycle_state != 'active':
            warnings.append(f'{lifecycle_state}: not commanding (activate to answer states)')
        elif not counters.active and counters.stop_reason is not None:
            if counters.timed_out:
                errors.append(f'stopped: {counters.stop_reason}')
            else:
                warnings.append(f'stopped: {counters.stop_reason}')
        elif counters.last_answer_local_s is None:
            warnings.append('no joint state answered yet')
        if timeouts_now and counters.active:
            warnings.append(f'{timeouts_now} state timeout{"s" if timeouts_now > 1 else ""} '
                            'in the last window (commanding again)')
        late_now = counters.late_feedbacks - before.late_feedbacks
        if late_now:
            warnings.append(f'{late_now} state{"s" if late_now > 1 else ""} answered after the '
                            'next was measured (the controller fell behind)')
        if any(refused_now.values()):
            warnings.append(f'{sum(refused_now.values())} states refused '
                            f'({_counts_text(refused_now)})')
        if new_status and status.outcome in BAD_OUTCOMES:
            warnings.append(f'trajectory goal {status.goal_id} {status.outcome.value}: '
                            f'{status.reason}')
        supervisor = self._supervisor_part(warnings)
        rate = (counters.answered - before.answered) / window if window > 0 else None
        level, message = _level_and_message(
            errors, warnings, f'commanding: {number(rate, 4)} states answered per s')

        last_age = (None if counters.last_answer_local_s is None
                    else now_s - counters.last_answer_local_s)
        values = [
            ('lifecycle state', lifecycle_state),
            ('window s', number(window)),
            ('states per s', number((received - received_before) / window if window > 0
                                    else None)),
            ('answered per s', number(rate)),
            ('states answered', str(counters.answered)),
            ('states repeated', str(counters.repeated)),
            ('states refused', str(sum(counters.refused.values()))),
            ('states refused in window', str(sum(refused_now.values()))),
            *((f'refused {reason.lower()}', str(count))
              for reason, count in counters.refused.items()),
            ('state timeouts', str(counters.timeouts)),
            ('stops', str(counters.stops)),
            ('active', str(counters.active).lower()),
            ('stop reason', counters.stop_reason or ''),
            ('last command age s', number(last_age)),
            ('state age max s', number(age_peak)),
            ('state age last s', number(counters.state_age_s)),
            ('clock steps', str(counters.clock_steps)),
            ('late commands fed back as measured effort', str(counters.late_feedbacks)),
            *((f'tracking error max {joint}',
               number(None if error_peak is None else error_peak[i]))
              for i, joint in enumerate(self.core.joints)),
            ('reference', counters.mode),
            ('trajectory', _trajectory_text(counters)),
            ('last goal status', '' if status is None else
             f'goal {status.goal_id} {status.outcome.value}: {status.reason}'),
            *supervisor,
        ]
        return DiagnosticReport(self.name, level, message, tuple(values), self.hardware_id)


def unconfigured_report(lifecycle_state: str, joints, *, name: str = CONTROLLER_NAME,
                        hardware_id: str = '') -> DiagnosticReport:
    """The controller's report while it has no core (unconfigured, finalized): a WARN."""
    return DiagnosticReport(
        name, WARN, f'{lifecycle_state}: not commanding (configure, then activate)',
        (('lifecycle state', lifecycle_state), ('joints', ', '.join(joints))), hardware_id)


def _trajectory_text(counters) -> str:
    if counters.mode != 'trajectory':
        return f'not in trajectory mode ({counters.mode})'
    parts = []
    if counters.goal_id is not None:
        parts.append(f'goal {counters.goal_id} running')
    if counters.pending_goal_id is not None:
        parts.append(f'goal {counters.pending_goal_id} waiting')
    return ', '.join(parts) or 'holding'


@dataclass(frozen=True)
class PlantCounters:
    """What the plant node counts, cumulative since its start (the node keeps these).

    ``applied`` is the torque applied now (N·m, per joint in ``joints`` order);
    ``last_command_local_s`` the monotonic time of the last command accepted (None before
    any); ``timed_out`` whether the command timeout holds now; ``clock`` the plant's clock
    mode (realtime or lockstep).
    """

    joints: Sequence
    states_published: int
    commands_received: int
    commands_refused: int
    command_timeouts: int
    timed_out: bool
    applied: Sequence
    last_command_local_s: float | None
    clock: str = 'realtime'
    plant_time_s: float | None = None
    extra: Mapping = field(default_factory=dict)

    def __post_init__(self):
        if len(self.applied) != len(self.joints):
            raise ValueError(f'applied has {len(self.applied)} values for '
                             f'{len(self.joints)} joints {list(self.joints)}')


class PlantDiagnostics:
    """Reports of the plant node from its :class:`PlantCounters`, one per window.

    Parameters
    ----------
    now_s : float
        The node's monotonic clock now: the first window starts here.
    name, hardware_id : str
        Of the DiagnosticStatus (hardware_id: e.g. the arm's name).
    """

    def __init__(self, now_s: float, *, name: str = PLANT_NAME, hardware_id: str = ''):
        self.name = name
        self.hardware_id = hardware_id
        self._previous: PlantCounters | None = None
        self._previous_s = float(now_s)

    def report(self, counters: PlantCounters, now_s: float) -> DiagnosticReport:
        """The report of the window since the previous one (or since construction)."""
        now_s = float(now_s)
        before = self._previous
        window = now_s - self._previous_s
        self._previous, self._previous_s = counters, now_s

        def delta(name):
            return getattr(counters, name) - (0 if before is None else getattr(before, name))

        published, received = delta('states_published'), delta('commands_received')
        refused, timeouts = delta('commands_refused'), delta('command_timeouts')
        errors, warnings = [], []
        if counters.timed_out:
            errors.append('command timeout: ' + ('lockstep waits for a command'
                                                 if counters.clock == 'lockstep'
                                                 else 'applying zero torque'))
        elif counters.last_command_local_s is None:
            warnings.append('no command yet' + (' (brakes hold the arm)'
                                                if counters.clock == 'realtime' else ''))
        if timeouts and not counters.timed_out:
            warnings.append(f'{timeouts} command timeout{"s" if timeouts > 1 else ""} in the '
                            'last window (commands are back)')
        if refused:
            warnings.append(f'{refused} commands refused')
        per_s = (published / window) if window > 0 else None
        level, message = _level_and_message(
            errors, warnings, f'applying commands: {number(per_s, 4)} states published per s')
        applied = np.asarray(counters.applied, dtype=float)
        last_age = (None if counters.last_command_local_s is None
                    else now_s - counters.last_command_local_s)
        values = [
            ('window s', number(window)),
            ('clock', counters.clock),
            ('states published per s', number(per_s)),
            ('commands per s', number(received / window if window > 0 else None)),
            ('states published', str(counters.states_published)),
            ('commands received', str(counters.commands_received)),
            ('commands refused', str(counters.commands_refused)),
            ('commands refused in window', str(refused)),
            ('command timeouts', str(counters.command_timeouts)),
            ('timed out', str(counters.timed_out).lower()),
            ('last command age s', number(last_age)),
            ('plant time s', number(counters.plant_time_s)),
            *((f'applied torque {joint}', number(applied[i]))
              for i, joint in enumerate(counters.joints)),
            *((str(k), str(v)) for k, v in counters.extra.items()),
        ]
        return DiagnosticReport(self.name, level, message, tuple(values), self.hardware_id)
