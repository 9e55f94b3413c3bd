"""The /diagnostics reports of the controller and the plant, as plain data (no rclpy).

The controller's reports are computed from a real ControllerCore fed synthetic states; the
plant's from counters as the plant node keeps them.
"""
import math

import numpy as np
import pytest

from anat_control.control.core import Command, ControllerCore
from anat_control.control.diagnostics import (
    ERROR,
    OK,
    WARN,
    ControllerDiagnostics,
    DiagnosticReport,
    PlantCounters,
    PlantDiagnostics,
    number,
)
from anat_control.reference.trajectory import TrajectorySettings, goal_to_pose

pytestmark = pytest.mark.unit

S = 1_000_000_000
MS = 1_000_000
T0 = 1_765_000_000 * S
J3 = ('j1', 'j2', 'j3')
Q0 = np.array([0.6, -0.4, 0.5])


def feed(core, ks, late_s=0.0, q=None, wall0=0.0):
    """States k of a 100 Hz driver, acted on at wall0 + k·10 ms + 1 ms + late_s."""
    answers = []
    for k in ks:
        position = Q0 + 0.01 * np.sin(0.1 * k + np.arange(3)) if q is None else q
        answers.append(core.on_state(T0 + k * 10 * MS, list(J3), list(position), [0.0] * 3,
                                     wall_time_s=wall0 + k * 0.01 + 0.001 + late_s))
    return answers


def values(report: DiagnosticReport) -> dict:
    keys = [k for k, _ in report.values]
    assert len(keys) == len(set(keys)), 'duplicate keys'
    assert all(isinstance(v, str) for _, v in report.values)
    return dict(report.values)


def test_a_healthy_window_is_ok_with_its_rates_and_tracking_error():
    core = ControllerCore(J3)
    diagnostics = ControllerDiagnostics(core, now_s=0.0, hardware_id='cell 1')
    answers = feed(core, range(100))
    report = diagnostics.report(now_s=1.0)
    assert (report.level, report.name, report.hardware_id) == (OK, 'anat_controller', 'cell 1')
    assert report.message == 'commanding: 100 states answered per s'
    v = values(report)
    assert float(v['answered per s']) == 100.0 and float(v['states per s']) == 100.0
    assert v['states answered'] == '100' and v['states refused'] == '0'
    assert float(v['last command age s']) == pytest.approx(1.0 - 0.991)
    peak = np.max([np.abs(a.error_q) for a in answers], axis=0)
    for i, joint in enumerate(J3):
        assert float(v[f'tracking error max {joint}']) == pytest.approx(peak[i], rel=1e-5)
    assert v['trajectory'] == 'not in trajectory mode (hold)'
    assert v['active'] == 'true' and v['stop reason'] == '' and v['state timeouts'] == '0'
    # the next window has its own peaks: no states, no error to report
    quiet = values(diagnostics.report(now_s=1.2))
    assert quiet['tracking error max j1'] == 'none' and quiet['answered per s'] == '0'


def test_refused_states_warn_with_their_reasons():
    core = ControllerCore(J3)
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    feed(core, range(50))
    feed(core, range(50, 80), late_s=0.4)                      # a queue released late
    core.on_state(T0 + 81 * 10 * MS, list(J3), [0.0, math.nan, 0.0], [0.0] * 3,
                  wall_time_s=0.811)
    report = diagnostics.report(now_s=1.0)
    assert report.level == WARN
    v = values(report)
    stale = int(v['refused stale'])
    assert stale == 30 and v['refused not_finite'] == '1'
    assert report.message == f'{stale + 1} states refused (not_finite 1, stale {stale})'
    assert v['states refused in window'] == str(stale + 1)
    assert float(v['state age max s']) == pytest.approx(0.4, abs=2e-3)
    # a window without refusals is OK again; the totals stay
    feed(core, range(100, 200))
    again = diagnostics.report(now_s=2.0)
    assert again.level == OK and values(again)['refused stale'] == str(stale)


def test_a_state_timeout_is_an_error_until_states_are_answered_again():
    core = ControllerCore(J3, state_timeout_s=0.5)
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    feed(core, range(50))
    stop = core.on_timer(1.1)
    report = diagnostics.report(now_s=1.2)
    assert report.level == ERROR and report.message == f'stopped: {stop.reason}'
    v = values(report)
    assert v['active'] == 'false' and v['stop reason'] == stop.reason
    assert v['state timeouts'] == '1'
    assert float(v['last command age s']) == pytest.approx(1.2 - 0.491)
    feed(core, range(150, 160))                                 # states are back
    assert diagnostics.report(now_s=2.0).level == OK            # the timeout was reported
    # a timeout that comes and goes within one window is a warning
    feed(core, range(160, 200))
    core.on_timer(2.6)
    feed(core, range(260, 280))
    report = diagnostics.report(now_s=3.0)
    assert report.level == WARN
    assert report.message == '1 state timeout in the last window (commanding again)'
    assert values(report)['state timeouts'] == '2'
    assert diagnostics.report(now_s=4.0).level == OK


def test_stopped_on_request_and_before_the_first_state_are_warnings():
    core = ControllerCore(J3)
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    first = diagnostics.report(now_s=1.0)
    assert (first.level, first.message) == (WARN, 'no joint state answered yet')
    assert values(first)['last command age s'] == 'none'
    feed(core, range(10))
    core.stop('deactivated')
    stopped = diagnostics.report(now_s=2.0)
    assert (stopped.level, stopped.message) == (WARN, 'stopped: deactivated')


def test_the_trajectory_status_is_reported_and_an_abort_warns():
    core = ControllerCore(J3, reference='trajectory',
                          trajectory_settings=TrajectorySettings(J3, path_tolerance=0.01))
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    feed(core, range(5), q=Q0)
    goal = core.submit_trajectory(goal_to_pose(J3, Q0 + 0.2, 1.0))
    feed(core, range(5, 10), q=Q0)
    running = diagnostics.report(now_s=0.1)
    assert values(running)['trajectory'] == f'goal {goal.goal_id} running'
    assert values(running)['last goal status'].startswith(f'goal {goal.goal_id} accepted')
    assert running.level == OK
    answers = feed(core, range(10, 40), q=Q0)                   # the arm does not move
    assert all(isinstance(a, Command) for a in answers)
    aborted = diagnostics.report(now_s=0.4)
    assert aborted.level == WARN
    assert f'trajectory goal {goal.goal_id} aborted' in aborted.message
    assert values(aborted)['trajectory'] == 'holding'
    assert diagnostics.report(now_s=0.5).level == OK            # said once


def plant_counters(**changes):
    base = dict(joints=J3, states_published=0, commands_received=0, commands_refused=0,
                command_timeouts=0, timed_out=False, applied=[0.0, 0.0, 0.0],
                last_command_local_s=None, clock='realtime', plant_time_s=0.0)
    return PlantCounters(**{**base, **changes})


def test_plant_reports():
    diagnostics = PlantDiagnostics(now_s=0.0, hardware_id='anat3')
    waiting = diagnostics.report(plant_counters(states_published=100), now_s=1.0)
    assert (waiting.level, waiting.message) == (WARN, 'no command yet (brakes hold the arm)')
    assert waiting.hardware_id == 'anat3' and waiting.name == 'anat_plant'
    running = diagnostics.report(plant_counters(
        states_published=300, commands_received=195, applied=[1.5, -7.25, 3.0],
        last_command_local_s=2.99, plant_time_s=2.0), now_s=3.0)
    v = values(running)
    assert running.level == OK
    assert running.message == 'applying commands: 100 states published per s'
    assert float(v['commands per s']) == pytest.approx(97.5)
    assert [v[f'applied torque {j}'] for j in J3] == ['1.5', '-7.25', '3']
    assert float(v['last command age s']) == pytest.approx(0.01)
    refused = diagnostics.report(plant_counters(
        states_published=400, commands_received=290, commands_refused=3,
        last_command_local_s=3.99), now_s=4.0)
    assert (refused.level, refused.message) == (WARN, '3 commands refused')
    timed_out = diagnostics.report(plant_counters(
        states_published=500, commands_received=300, commands_refused=3, command_timeouts=1,
        timed_out=True, last_command_local_s=4.2), now_s=5.0)
    assert (timed_out.level, timed_out.message) == (ERROR,
                                                    'command timeout: applying zero torque')
    assert values(timed_out)['timed out'] == 'true'
    back = diagnostics.report(plant_counters(
        states_published=600, commands_received=390, commands_refused=3, command_timeouts=1,
        last_command_local_s=5.99), now_s=6.0)
    assert back.level == OK                                      # the timeout was reported
    again = diagnostics.report(plant_counters(                   # one that came and went
        states_published=700, commands_received=450, commands_refused=3, command_timeouts=2,
        last_command_local_s=6.99), now_s=7.0)
    assert (again.level, again.message) == (WARN, '1 command timeout in the last window '
                                                  '(commands are back)')
    lockstep = PlantDiagnostics(now_s=0.0).report(plant_counters(
        clock='lockstep', timed_out=True, command_timeouts=1, last_command_local_s=0.2),
        now_s=1.0)
    assert lockstep.message == 'command timeout: lockstep waits for a command'


def test_bad_input_and_lookups_are_named():
    with pytest.raises(ValueError, match='applied has 2 values for 3 joints'):
        plant_counters(applied=[0.0, 0.0])
    report = PlantDiagnostics(now_s=0.0).report(plant_counters(), now_s=1.0)
    with pytest.raises(KeyError, match="no diagnostic value 'rate'"):
        report.value('rate')
    assert report.value('clock') == 'realtime'
    assert (number(None), number(math.inf), number(0.1 + 0.2)) == ('none', 'inf', '0.3')


def test_a_controller_that_falls_behind_warns():
    core = ControllerCore(J3)
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    feed(core, range(50))
    # a 50 ms stall: states 50-54 answered in a row at 0.55 s
    for i, k in enumerate(range(50, 55)):
        core.on_state(T0 + k * 10 * MS, list(J3), list(Q0), [0.0] * 3, [1.0, 2.0, 3.0],
                      wall_time_s=0.551 + 1e-4 * i)
    report = diagnostics.report(now_s=1.0)
    assert report.level == WARN
    assert report.message == '4 states answered after the next was measured (the controller ' \
        'fell behind)'
    assert values(report)['late commands fed back as measured effort'] == '4'


def test_the_supervisors_changes_warn_once_and_its_scales_are_reported():
    # effort limits far below what the error asks for: the torque is pinned, and after
    # supervisor_pinned_s the supervisor halves that joint's M̄ (an event)
    core = ControllerCore(J3, {'supervisor': 'adapt', 'effort_limits': 0.05,
                               'supervisor_pinned_s': 0.05})
    diagnostics = ControllerDiagnostics(core, now_s=0.0)
    quiet = values(diagnostics.report(now_s=0.5))
    assert quiet['supervisor changes'] == '0'
    assert {quiet[f'supervisor m_bar scale {j}'] for j in J3} == {'1'}
    feed(core, range(1), q=Q0)  # the hold's pose
    feed(core, range(1, 30), q=Q0 + 0.3)  # pushed away: the hold pulls at its limits
    report = diagnostics.report(now_s=1.0)
    v = values(report)
    changes = int(v['supervisor changes'])
    assert changes >= 1 and report.level == WARN
    assert 'supervisor lowered M̄ of' in report.message and 'torque at its limit' in report.message
    assert any(float(v[f'supervisor m_bar scale {j}']) < 1.0 for j in J3)
    assert v['supervisor last change'].split(' at ')[0] in J3
    # the next window without a change: no warning about it
    again = diagnostics.report(now_s=2.0)
    assert 'supervisor lowered' not in again.message


def test_no_supervisor_no_supervisor_values():
    core = ControllerCore(J3)
    report = ControllerDiagnostics(core, now_s=0.0).report(now_s=1.0)
    assert not any(key.startswith('supervisor') for key, _ in report.values)
