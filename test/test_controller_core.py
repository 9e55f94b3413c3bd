"""The controller core on synthetic stamps, with real laws (no rclpy, no mocks).

As JTC's tests of its trajectory class: states with chosen stamps in, commands, refusals,
stops and goal outcomes out; and the core fed by the offline plant reproduces the offline
simulator bit for bit.
"""
import json
import math
import re

import numpy as np
import pytest

from anat_control.arms import ARM_NAMES
from anat_control.control.core import (
    NO_GOAL_ID,
    Command,
    ControllerCore,
    RefusalReason,
    Refused,
    StateSample,
    Stop,
)
from anat_control.laws import LAWS, LawSettings
from anat_control.reference import make_reference
from anat_control.reference.trajectory import (
    Outcome,
    TrajectoryGoal,
    TrajectoryPoint,
    TrajectorySettings,
    goal_to_pose,
    waypoints_reference,
)
from anat_control.sim.plant import Plant, SampleClock
from anat_control.sim.scenario import get_scenario
from anat_control.sim.simulate import simulate

pytestmark = pytest.mark.unit

S = 1_000_000_000
MS = 1_000_000
T0 = 1_765_000_000 * S + 123_456_789   # a wall-clock-like stamp, far from 0
J3 = ('j1', 'j2', 'j3')
Q0 = np.array([0.6, -0.4, 0.5])
EFFORT = np.array([1.5, -7.25, 3.0])   # a holding torque a driver reports


def state(core, k, q=Q0, dq=(0.0, 0.0, 0.0), effort=EFFORT, names=J3, step_ns=10 * MS,
          start_ns=T0):
    """The k-th state of a 100 Hz driver: stamp start + k·step, wall time in step."""
    return core.on_state(start_ns + k * step_ns, list(names), list(q), list(dq),
                         None if effort is None else list(effort),
                         wall_time_s=k * step_ns / S)


def moving(k):
    """A plausible measured motion around Q0 (not what the law would make; just states)."""
    t = k * 0.01
    return Q0 + 0.01 * np.sin(3 * t + np.arange(3)), 0.03 * np.cos(3 * t + np.arange(3))


# --- hold and the bumpless start -----------------------------------------------------------
@pytest.mark.parametrize('law', LAWS)
def test_hold_starts_at_the_measured_pose_with_the_measured_effort(law):
    core = ControllerCore(J3, LawSettings(law=law))
    first = state(core, 0)
    assert isinstance(first, Command) and not first.repeat
    np.testing.assert_array_equal(first.q_d, Q0)
    np.testing.assert_array_equal(first.dq_d, 0.0)
    np.testing.assert_array_equal(first.ddq_d, 0.0)
    np.testing.assert_array_equal(first.error_q, 0.0)
    np.testing.assert_array_equal(first.tau, EFFORT)    # τ_0 = τ_measured + M̄·0
    assert first.start.cause == 'first state'
    assert first.start.tau_init_from == 'measured effort'
    # the arm stays where it is: the reference does not move
    q, dq = moving(1)
    later = state(core, 1, q, dq)
    np.testing.assert_array_equal(later.q_d, Q0)
    np.testing.assert_array_equal(later.error_q, Q0 - q)
    assert later.start is None and np.all(np.isfinite(later.tau))


def test_without_a_usable_effort_tau_init_is_the_setting():
    tau_init = [0.5, -0.5, 1.0]
    for effort, why in ((None, ''), ([], ''), ([1.0, math.nan, 2.0], "['j2']")):
        core = ControllerCore(J3, LawSettings(tau_init=tau_init))
        first = state(core, 0, effort=effort)
        np.testing.assert_array_equal(first.tau, tau_init)
        assert first.start.tau_init_from.startswith('tau_init setting')
        assert why in first.start.tau_init_from


def test_only_the_controlled_joints_efforts_count():
    core = ControllerCore(J3)
    names = ['gripper', 'j3', 'j1', 'j2']
    first = core.on_state(T0, names, [0.0, Q0[2], Q0[0], Q0[1]], [0.0] * 4,
                          [math.nan, EFFORT[2], EFFORT[0], EFFORT[1]], wall_time_s=0.0)
    np.testing.assert_array_equal(first.tau, EFFORT)


# --- refusals, repeats, stamps ---------------------------------------------------------------
BAD_STATES = [
    (dict(names=('j1', 'j2'), q=Q0[:2], dq=(0.0, 0.0), effort=EFFORT[:2]),
     RefusalReason.MALFORMED, r"\['j3'\] missing"),
    (dict(names=('j1', 'j2', 'j2')), RefusalReason.MALFORMED, 'duplicate'),
    (dict(q=(0.1, 0.2)), RefusalReason.MALFORMED, '3 names but 2 positions'),
    (dict(effort=(1.0, 2.0)), RefusalReason.MALFORMED, '3 names but 2 efforts'),
    (dict(q=(0.1, math.nan, 0.2)), RefusalReason.NOT_FINITE, "non-finite .*'j2'"),
    (dict(dq=(0.0, 0.0, math.inf)), RefusalReason.NOT_FINITE, "non-finite .*'j3'"),
    # finite, but the law cannot give a finite torque for it (Ĥ and E overflow); off the path
    # too, so that the trajectory follower, which sees it before the law, would abort the goal
    (dict(q=Q0 + 0.1, dq=(1e307, 0.0, 0.0)), RefusalReason.LAW, 'non-finite torque'),
]


def twin_run(mode, bad, bad_at, steps=60, **core_options):
    """Two cores fed the same good states; one also gets ``bad`` at step ``bad_at`` (at a stamp
    between two good ones). Returns both command lists, the refusal and both status lists."""
    cores = [ControllerCore(J3, reference=mode, **core_options) for _ in range(2)]
    outputs = [[], []]
    refusal = None
    for k in range(steps):
        if k == 5 and mode == 'trajectory':
            # starts exactly at the stamp of the bad state: a refused state must not start it
            goal = TrajectoryGoal(J3, [(0.3, Q0 + 0.02, (0.0,) * 3)],
                                  start_time_ns=T0 + bad_at * 10 * MS - 5 * MS)
            for core in cores:
                assert core.submit_trajectory(goal).outcome is Outcome.ACCEPTED
        if k == bad_at:
            options = {'q': Q0, 'dq': (0.0,) * 3, 'effort': EFFORT, 'names': J3, **bad}
            refusal = cores[1].on_state(T0 + k * 10 * MS - 5 * MS, list(options['names']),
                                        list(options['q']), list(options['dq']),
                                        list(options['effort']), wall_time_s=k * 0.01)
        q, dq = moving(k)
        for core, out in zip(cores, outputs, strict=True):
            out.append(state(core, k, q, dq))
    return outputs, refusal, [core.drain_statuses() for core in cores], cores


def assert_same_commands(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for field in ('tau', 'q_d', 'dq_d', 'ddq_d', 'error_q'):
            np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
        assert (x.goal_id, x.t) == (y.goal_id, y.t)


@pytest.mark.parametrize('mode', ['hold', 'trajectory', 'sinusoid'])
@pytest.mark.parametrize('bad,reason,match', BAD_STATES)
@pytest.mark.slow
def test_a_refused_state_changes_nothing(mode, bad, reason, match):
    options = {'sinusoid': {'reference_settings': {'offset': tuple(Q0)}},
               'trajectory': {'trajectory_settings': TrajectorySettings(J3, path_tolerance=0.05)},
               'hold': {}}[mode]
    outputs, refusal, statuses, cores = twin_run(mode, bad, bad_at=20, **options)
    assert isinstance(refusal, Refused) and refusal.reason is reason
    assert refusal.stamp_ns == T0 + 195 * MS
    assert re.search(match, refusal.message), refusal.message
    assert_same_commands(*outputs)
    assert statuses[0] == statuses[1]
    assert (cores[1].refused, cores[0].refused) == (1, 0)
    if mode == 'trajectory':  # the goal did start, at the next good state
        assert [s.outcome for s in statuses[0]] == [Outcome.ACCEPTED]
        started = [k for k, c in enumerate(outputs[0]) if c.goal_id is not None]
        assert started[0] == 20


def test_a_refused_first_state_leaves_the_core_unstarted():
    core = ControllerCore(J3, reference='trajectory')
    refusal = state(core, 0, dq=(1e307, 0.0, 0.0))
    assert isinstance(refusal, Refused) and refusal.reason is RefusalReason.LAW
    assert not core.active and core.last_command is None
    assert core.submit_trajectory(goal_to_pose(J3, Q0, 1.0)).outcome is Outcome.REFUSED
    first = state(core, 1)
    assert first.start.cause == 'first state'
    np.testing.assert_array_equal(first.q_d, Q0)


def test_a_resent_stamp_gets_the_same_command():
    core = ControllerCore(J3)
    state(core, 0)
    answer = state(core, 1, *moving(1))
    samples = core.law.samples
    again = state(core, 1, q=Q0 + 0.3)  # the same stamp, whatever the message holds
    assert again.repeat and not answer.repeat
    assert again.tau is answer.tau and again.stamp_ns == answer.stamp_ns
    assert core.law.samples == samples and core.repeated == 1
    nxt = state(core, 2, *moving(2))
    assert not nxt.repeat and core.law.samples == samples + 1


def test_an_older_stamp_is_refused_and_the_next_newer_one_answered():
    core = ControllerCore(J3)
    state(core, 0)
    state(core, 5)
    older = state(core, 4)
    assert isinstance(older, Refused) and older.reason is RefusalReason.OLDER_STAMP
    assert str(T0 + 50 * MS) in older.message
    assert isinstance(state(core, 6), Command)


# --- timeouts and restarts -------------------------------------------------------------------
def test_a_state_timeout_stops_once_with_one_zero_command():
    core = ControllerCore(J3, state_timeout_s=0.5)
    assert core.on_timer(100.0) is None          # nothing to time out before a state
    for k in range(10):
        state(core, k)
    last_wall = 9 * 0.01
    assert core.on_timer(last_wall + 0.5) is None
    stop = core.on_timer(last_wall + 0.51)
    assert isinstance(stop, Stop) and stop.reason.startswith('state timeout')
    np.testing.assert_array_equal(stop.zero_command, np.zeros(3))
    assert stop.silent_s == pytest.approx(0.51) and stop.last_stamp_ns == T0 + 90 * MS
    assert not core.active and core.last_command is None
    assert core.on_timer(last_wall + 5.0) is None  # once
    assert core.stops == 1


def test_silent_and_disabled_timeouts():
    silent = ControllerCore(J3, on_state_timeout='silent')
    never = ControllerCore(J3, state_timeout_s=0.0)
    for core in (silent, never):
        state(core, 0)
    assert silent.on_timer(10.0).zero_command is None
    assert never.on_timer(1e9) is None and never.active


def test_after_a_timeout_the_law_restarts_in_hold_at_the_measured_pose():
    core = ControllerCore(J3, state_timeout_s=0.5)
    for k in range(50):
        state(core, k, *moving(k))
    assert core.on_timer(50 * 0.01 + 1.0) is not None
    # the arm fell meanwhile; the driver comes back with the same clock, 1.5 s later
    fallen = Q0 + np.array([0.02, -0.15, 0.04])
    effort = np.array([0.0, 0.0, 0.0])  # it was under the plant's zero torque
    back = state(core, 200, fallen, (0.0, -0.01, 0.0), effort)
    assert back.start.cause.startswith('restart after: state timeout')
    np.testing.assert_array_equal(back.q_d, fallen)    # no step in q_d w.r.t. the arm
    np.testing.assert_array_equal(back.error_q, 0.0)
    assert back.start.tau_init_from == 'measured effort'
    assert back.t == 0.0 and back.start.time_restarted
    assert core.law.samples == 1                      # the law started afresh
    np.testing.assert_array_equal(state(core, 201, fallen).q_d, fallen)


def test_after_a_stop_a_generated_reference_holds_the_measured_pose_by_default():
    core = ControllerCore(J3, reference='sinusoid', state_timeout_s=0.5)
    for k in range(10):
        state(core, k)
    assert core.on_timer(10.0) is not None
    fallen = Q0 + np.array([0.0, -1.5, 0.2])          # the arm fell during the stop
    later = state(core, 300, fallen, dq=(0.0, -2.0, 0.5))
    assert later.start.cause.startswith('restart after: state timeout')
    assert later.start.time_restarted and later.t == 0.0
    np.testing.assert_array_equal(later.q_d, fallen)   # not the sinusoid at t = 3 s
    np.testing.assert_array_equal(later.dq_d, 0.0)
    np.testing.assert_array_equal(later.ddq_d, 0.0)
    # it keeps holding: at the next state, after stale states, after a change of law
    nxt = state(core, 301, fallen + 0.01)
    np.testing.assert_array_equal(nxt.q_d, fallen)
    core.configure(core.law_settings.replace(law='smc'))
    changed = state(core, 302, fallen)
    assert changed.start.cause == 'law changed'
    np.testing.assert_array_equal(changed.q_d, fallen)
    assert core.settings()['resume_after_stop'] == 'hold'


def test_sinusoid_reference_time_goes_on_across_a_restart_unless_stamps_go_back():
    core = ControllerCore(J3, reference='sinusoid', state_timeout_s=0.5,
                          resume_after_stop='reference')
    for k in range(10):
        state(core, k)
    core.on_timer(10.0)
    later = state(core, 300)
    assert later.start.cause.startswith('restart') and not later.start.time_restarted
    assert later.t == pytest.approx(3.0)
    np.testing.assert_allclose(later.q_d, np.array([0.5, 0.4, 0.3]) * math.sin(3.0))
    core.on_timer(100.0)
    again = state(core, 0, start_ns=T0 - 7 * S)      # a simulated driver restarted
    assert again.start.time_restarted and again.t == 0.0
    np.testing.assert_array_equal(again.q_d, 0.0)


def test_a_requested_stop_is_a_restart_point_too():
    core = ControllerCore(J3)
    state(core, 0)
    stop = core.stop('deactivated', zero=False)
    assert stop.reason == 'deactivated' and stop.zero_command is None
    assert core.stop('again') is None
    back = state(core, 1, Q0 + 0.1)
    assert back.start.cause == 'restart after: deactivated'
    np.testing.assert_array_equal(back.q_d, Q0 + 0.1)


# --- trajectories -----------------------------------------------------------------------------
def follow(core, start_k, stop_k, lag=None):
    """A perfect arm (q = q_d of the last command, plus ``lag(k)``); the commands."""
    commands = []
    for k in range(start_k, stop_k):
        last = core.last_command
        q = last.q_d + (0.0 if lag is None else lag(k))
        commands.append(state(core, k, q, last.dq_d))
    return commands


def test_trajectory_accepted_followed_without_a_step_and_succeeded():
    core = ControllerCore(J3, reference='trajectory', trajectory_settings=TrajectorySettings(
        J3, goal_tolerance=1e-3, path_tolerance=0.05))
    state(core, 0)
    target = Q0 + np.array([0.2, -0.1, 0.1])
    accepted = core.submit_trajectory(goal_to_pose(J3, target, 1.0))
    assert accepted.outcome is Outcome.ACCEPTED and accepted.stamp_ns == T0
    commands = follow(core, 1, 150)
    q_d = np.array([c.q_d for c in commands])
    assert np.abs(q_d[0] - Q0).max() < 1e-4                 # starts from the held pose
    assert np.abs(np.diff(q_d, axis=0)).max() < 0.005       # no step (a quintic in 1 s)
    np.testing.assert_allclose(q_d[-1], target, atol=1e-12)
    assert commands[0].goal_id == accepted.goal_id and commands[-1].goal_id is None
    statuses = core.drain_statuses()
    assert [s.outcome for s in statuses] == [Outcome.ACCEPTED, Outcome.SUCCEEDED]
    assert core.drain_statuses() == []


@pytest.mark.slow
def test_offline_waypoints_are_the_reference_the_core_follows():
    """FollowedWaypoints (tune --reference FILE, offline) gives the q_d, q̇_d, q̈_d the core
    gives in trajectory mode when the arm holds its start and the goal comes at t = 1 s: a
    partial goal (j3 holds), a linear segment then a cubic one."""
    goal = TrajectoryGoal(('j2', 'j1'), [(1.0, (-0.2, 0.7)), (2.5, (0.1, 0.4), (0, 0), (0, 0))])
    offline = make_reference(**waypoints_reference(goal, J3, Q0, t_start=1.0))
    core = ControllerCore(J3, reference='trajectory', trajectory_settings=TrajectorySettings(
        J3, allow_partial_joints_goal=True))
    for k in range(400):
        command = state(core, k)
        if k == 100:  # after the state at t = 1 s: starts from that state's desired pose
            assert core.submit_trajectory(goal).outcome is Outcome.ACCEPTED
        expected = offline.evaluate(1.0 + (k - 100) * 0.01 if k > 100 else k * 0.01)
        for got, want in zip((command.q_d, command.dq_d, command.ddq_d), expected, strict=False):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=f'k={k}')
    assert offline.end_s == 3.5
    np.testing.assert_allclose(offline.evaluate(4.0)[0], [0.4, 0.1, Q0[2]])
    with pytest.raises(ValueError, match='outside its limits'):
        waypoints_reference(goal, J3, Q0, position_max=0.5)


def test_trajectory_refusals():
    hold = ControllerCore(J3)
    state(hold, 0)
    status = hold.submit_trajectory(goal_to_pose(J3, Q0, 1.0))
    assert (status.outcome, status.goal_id) == (Outcome.REFUSED, NO_GOAL_ID)
    assert 'not in trajectory mode' in status.reason

    core = ControllerCore(J3, reference='trajectory')
    early = core.submit_trajectory(goal_to_pose(J3, Q0, 1.0))
    assert early.outcome is Outcome.REFUSED and 'no joint state' in early.reason
    state(core, 0)
    stranger = core.submit_trajectory(goal_to_pose(('j1', 'j2', 'elbow'), Q0, 1.0))
    assert stranger.outcome is Outcome.REFUSED and "['elbow']" in stranger.reason
    assert [s.outcome for s in core.drain_statuses()] == [Outcome.REFUSED] * 2
    # nothing changed: still holding
    np.testing.assert_array_equal(state(core, 1).q_d, Q0)


def test_a_state_timeout_aborts_the_trajectory_and_the_restart_holds():
    core = ControllerCore(J3, reference='trajectory', state_timeout_s=0.5)
    state(core, 0)
    goal = core.submit_trajectory(goal_to_pose(J3, Q0 + 0.3, 2.0))
    follow(core, 1, 50)
    stop = core.on_timer(49 * 0.01 + 0.6)
    assert [(s.goal_id, s.outcome) for s in stop.statuses] == [(goal.goal_id, Outcome.ABORTED)]
    assert stop.statuses[0].reason.startswith('state timeout')
    refused = core.submit_trajectory(goal_to_pose(J3, Q0, 1.0))
    assert refused.outcome is Outcome.REFUSED and 'stopped' in refused.reason
    outcomes = [s.outcome for s in core.drain_statuses()]
    assert outcomes == [Outcome.ACCEPTED, Outcome.ABORTED, Outcome.REFUSED]
    pose = Q0 + 0.05
    back = state(core, 300, pose)
    np.testing.assert_array_equal(back.q_d, pose)
    assert back.goal_id is None and back.start.cause.startswith('restart after: state timeout')
    np.testing.assert_array_equal(state(core, 301, pose).q_d, pose)  # the goal is gone
    again = core.submit_trajectory(goal_to_pose(J3, Q0, 1.0))
    assert again.outcome is Outcome.ACCEPTED


def test_a_path_tolerance_violation_aborts_and_holds_the_measured_pose():
    core = ControllerCore(J3, reference='trajectory',
                          trajectory_settings=TrajectorySettings(J3, path_tolerance=0.01))
    state(core, 0)
    core.submit_trajectory(goal_to_pose(J3, Q0 + 0.3, 1.0))
    commands = follow(core, 1, 30, lag=lambda k: 0.02 if k >= 20 else 0.0)
    aborted = [c for c in commands if c.goal_id is None]
    assert aborted, 'the goal should have been aborted'
    np.testing.assert_array_equal(aborted[0].q_d, aborted[0].q)   # holds where the arm is
    outcomes = [(s.outcome, s.reason) for s in core.drain_statuses()]
    assert outcomes[-1][0] is Outcome.ABORTED and 'path tolerance' in outcomes[-1][1]


# --- the paper's scenario: bit for bit the offline simulator ---------------------------------
@pytest.mark.parametrize('name,law', [('paper', 'ntsosm'), ('robust', 'ntsosm'),
                                      ('quintic', 'smc'), ('paper', 'tdc')])
@pytest.mark.slow
def test_the_core_on_the_plant_is_the_offline_simulator(name, law):
    scenario = get_scenario(name, duration=3.0)
    settings = LawSettings(law=law)
    trace = simulate(scenario, settings)
    reference = dict(scenario.reference)
    plant, clock = Plant(scenario), SampleClock(scenario)
    core = ControllerCore(plant.joint_names, settings, reference.pop('kind'),
                          reference_settings=reference)
    rows = {'tau': [], 'q_d': [], 'q': [], 'sigma': [], 't': []}
    for _ in range(scenario.steps + 1):
        q, dq = plant.measure()
        # the plant node publishes the torque it applies as the effort (0 at the start)
        command = core.on_state(plant.time_ns, plant.joint_names, q, dq, plant.applied,
                                wall_time_s=plant.time)
        assert isinstance(command, Command)
        for key, value in (('tau', command.tau), ('q_d', command.q_d), ('q', command.q),
                           ('sigma', command.signals['sigma']), ('t', command.t)):
            rows[key].append(value)
        plant.advance(command.tau, clock.next_period_ns())
    for key in ('tau', 'q_d', 'q', 'sigma', 't'):
        np.testing.assert_array_equal(np.array(rows[key]), getattr(trace, key), err_msg=key)


# --- joints -----------------------------------------------------------------------------------
@pytest.mark.parametrize('n', [1, 2, 7])
def test_any_number_of_joints(n):
    joints = tuple(f'joint_{i}' for i in range(n))
    q0 = np.linspace(-0.5, 0.5, n)
    effort = np.linspace(1.0, 2.0, n)
    core = ControllerCore(joints, LawSettings(effort_limits=[50.0] * n))
    first = core.on_state(T0, list(joints), q0, np.zeros(n), effort, wall_time_s=0.0)
    np.testing.assert_array_equal(first.tau, effort)
    second = core.on_state(T0 + 10 * MS, list(joints), q0 + 0.001, np.full(n, 0.1), effort,
                           wall_time_s=0.01)
    assert second.tau.shape == (n,) and np.all(np.abs(second.tau) <= 50.0)
    sinusoid = ControllerCore(joints, reference='sinusoid',
                              reference_settings={'amplitude': [0.1] * n})
    assert sinusoid.on_state(T0, list(joints), q0, np.zeros(n), wall_time_s=0.0).q_d.shape \
        == (n,)
    with pytest.raises(ValueError, match='the sinusoid reference has 3 joints'):
        ControllerCore(joints + ('extra',) if n == 3 else joints, reference='sinusoid')


def test_joint_order_is_by_name():
    ordered, shuffled = ControllerCore(J3, reference='trajectory'), \
        ControllerCore(J3, reference='trajectory')
    names = ['j3', 'wheel', 'j1', 'j2']

    def permuted(values, extra):
        return [values[2], extra, values[0], values[1]]

    for core in (ordered, shuffled):
        state(core, 0)
        core.submit_trajectory(goal_to_pose(('j2', 'j3', 'j1'), [0.1, 0.2, 0.3], 0.5))
    for k in range(1, 80):
        q, dq = moving(k)
        a = state(ordered, k, q, dq)
        b = shuffled.on_state(T0 + k * 10 * MS, names, permuted(q, 9.0), permuted(dq, -9.0),
                              permuted(EFFORT, 99.0), wall_time_s=k * 0.01)
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.q_d, b.q_d)
    np.testing.assert_allclose(a.q_d, [0.3, 0.1, 0.2])


# --- settings ---------------------------------------------------------------------------------
def test_settings_are_json_and_read_back():
    limits = [40.0, math.inf, 12.0]
    core = ControllerCore(
        J3, LawSettings(law='smc', effort_limits=limits, m_bar=[0.2, 0.15, 0.1]),
        'sinusoid', reference_settings={'amplitude': [0.5, 0.4, 0.3], 'omega': 2.0},
        trajectory_settings=TrajectorySettings(J3, path_tolerance=0.05,
                                               position_max=[2.0, math.inf, 1.0]),
        state_timeout_s=0.25)
    text = json.dumps(core.settings(), allow_nan=False)
    back = json.loads(text)
    assert back['joints'] == list(J3) and back['law']['law'] == 'smc'
    assert back['law']['effort_limits'] == [40.0, None, 12.0]
    assert back['law']['lambda1'] == [5.0, 5.0, 5.0]        # every gain, per joint
    assert back['reference'] == {'mode': 'sinusoid', 'amplitude': [0.5, 0.4, 0.3],
                                 'omega': 2.0, 'offset': [0.0, 0.0, 0.0]}
    assert back['trajectory']['path_tolerance'] == [0.05] * 3
    assert back['trajectory']['position_max'] == [2.0, None, 1.0]
    assert back['state_timeout_s'] == 0.25 and back['on_state_timeout'] == 'zero'
    for ours, theirs in zip(LawSettings.from_dict(back['law']).arrays(3),
                            core.law_settings.arrays(3), strict=True):
        np.testing.assert_array_equal(ours, theirs)


def test_configure_checks_everything_before_changing_anything():
    core = ControllerCore(J3, reference='trajectory')
    twin = ControllerCore(J3, reference='trajectory')
    for c in (core, twin):
        state(c, 0)
    before = core.settings()
    for bad in ({'law_settings': LawSettings(lambda1=-1.0)},
                {'law_settings': {'no_such_gain': 1.0}},
                {'law_settings': LawSettings(lambda1=9.0),   # good, but with a bad one
                 'trajectory_settings': TrajectorySettings(('a', 'b', 'c'))},
                {'law_settings': LawSettings(lambda1=9.0), 'state_timeout_s': -1.0}):
        with pytest.raises(ValueError):
            core.configure(**bad)
        assert core.settings() == before
    for k in range(1, 20):
        assert_same_commands([state(core, k, *moving(k))], [state(twin, k, *moving(k))])
    after = core.configure(LawSettings(lambda1=9.0), state_timeout_s=0.2)
    assert after['law']['lambda1'] == [9.0] * 3 and after['state_timeout_s'] == 0.2
    a, b = state(core, 20, *moving(20)), state(twin, 20, *moving(20))
    assert not np.array_equal(a.tau, b.tau)                  # the new gain acts at once


def test_a_change_of_law_restarts_it_bumplessly():
    core = ControllerCore(J3, state_timeout_s=0.0)
    for k in range(10):
        last = state(core, k, *moving(k), effort=None)
    held = last.q_d
    core.configure(LawSettings(law='tdc'))
    changed = state(core, 10, *moving(10), effort=None)
    assert changed.start.cause == 'law changed'
    assert changed.start.tau_init_from == 'last torque sent'
    np.testing.assert_array_equal(changed.start.tau_init, last.tau)
    np.testing.assert_array_equal(changed.q_d, held)         # the reference goes on
    assert core.law.name == 'tdc' and core.law.samples == 1
    measured = state(core, 11, *moving(11))
    assert measured.start is None
    core.configure({'law': 'smc'})
    again = state(core, 12, *moving(12))
    assert again.start.tau_init_from == 'measured effort'


def test_bad_construction_is_refused_by_name():
    with pytest.raises(ValueError, match="'reference' must be one of"):
        ControllerCore(J3, reference='circle')
    with pytest.raises(ValueError, match='joints'):
        ControllerCore(('a', 'a'))
    with pytest.raises(ValueError, match='on_state_timeout'):
        ControllerCore(J3, on_state_timeout='loud')
    with pytest.raises(ValueError, match='resume_after_stop'):
        ControllerCore(J3, resume_after_stop='jump')
    with pytest.raises(ValueError, match='reference_settings'):
        ControllerCore(J3, reference_settings={'omega': 2.0})
    with pytest.raises(ValueError, match='lambda2'):
        ControllerCore(J3, LawSettings(lambda2=[1.0, 2.0]))


# --- stale states, the newest state, lockstep (issue 8) ----------------------------------------
LATENCY = 0.001   # s, a healthy link


def deliver(core, k, wall, q=Q0, dq=(0.0, 0.0, 0.0), effort=EFFORT):
    """The k-th state of a 100 Hz driver (stamp T0 + k·10 ms) acted on at local time wall."""
    return core.on_state(T0 + k * 10 * MS, list(J3), list(q), list(dq),
                         None if effort is None else list(effort), wall_time_s=wall)


def run_until(core, stop_k):
    """States 0 .. stop_k − 1 on time; the last answer."""
    for k in range(stop_k):
        last = deliver(core, k, k * 0.01 + LATENCY, *moving(k))
        assert isinstance(last, Command)
    return last


def cut_burst(first_k, back_wall, n):
    """States first_k .. first_k + n − 1, taken while the link was down, acted on 0.1 ms
    apart from back_wall; (k, wall, age) each."""
    return [(k, back_wall + 1e-4 * i, back_wall + 1e-4 * i - (k * 0.01 + LATENCY))
            for i, k in enumerate(range(first_k, first_k + n))]


FALLEN = Q0 + np.array([0.01, -0.2, 0.03])
UNDER_ZERO = np.zeros(3)   # the effort the plant reports under its timeout's zero torque


def test_a_short_cut_s_stale_states_are_refused_and_the_first_fresh_one_restarts_the_law():
    core = ControllerCore(J3, state_timeout_s=0.5)
    last = run_until(core, 50)
    samples = core.law.samples
    burst = cut_burst(50, back_wall=0.85 + LATENCY, n=36)     # a 0.35 s cut
    answers = [deliver(core, k, wall, FALLEN, effort=UNDER_ZERO) for k, wall, _ in burst]
    ages = np.array([age for _, _, age in burst])
    stale = ages > core.max_state_age_s
    assert 20 < stale.sum() < len(burst) and np.all(stale[:stale.sum()])  # the oldest first
    for answer, age in zip(answers[:stale.sum()], ages, strict=False):
        assert isinstance(answer, Refused) and answer.reason is RefusalReason.STALE
        told = float(re.search(r'state is ([0-9.e-]+) s old', answer.message).group(1))
        assert told == pytest.approx(age, abs=2e-3)   # less the floor's rise (ρ·0.4 s)
    first = answers[stale.sum()]
    assert isinstance(first, Command)
    assert first.start.cause.startswith(f'restart after: {stale.sum()} stale states')
    # no stop came (0.35 s < the state timeout): the hold keeps its pose, the arm is pulled
    # back to it
    np.testing.assert_array_equal(first.q_d, last.q_d)
    np.testing.assert_array_equal(first.error_q, last.q_d - FALLEN)
    # the TDE restarts from the measured effort (the plant's zero), not the last command
    assert first.start.tau_init_from == 'measured effort'
    np.testing.assert_array_equal(first.start.tau_init, UNDER_ZERO)
    assert not np.array_equal(first.start.tau_init, last.tau)
    assert samples == 50 and core.law.samples == len(burst) - stale.sum()  # afresh
    assert all(isinstance(a, Command) and a.start is None for a in answers[stale.sum() + 1:])
    assert core.refusals[RefusalReason.STALE] == stale.sum() == core.refused
    assert core.stops == 0                                      # no timeout in a 0.35 s cut


def test_a_stale_state_changes_nothing_but_marks_a_restart():
    core = ControllerCore(J3, reference='trajectory')
    run_until(core, 20)
    goal = core.submit_trajectory(goal_to_pose(J3, Q0 + 0.1, 1.0))
    follow(core, 20, 30)
    before = (core.last_command, core.last_stamp_ns, core.law.samples,
              core.follower.active_goal_id, core.drain_statuses())
    assert before[3] == goal.goal_id
    refusal = deliver(core, 30, 30 * 0.01 + 0.4)                # delivered 0.4 s late
    assert refusal.reason is RefusalReason.STALE
    after = (core.last_command, core.last_stamp_ns, core.law.samples,
             core.follower.active_goal_id)
    assert after[0] is before[0] and after[1:] == before[1:4] and core.active
    # the next fresh state restarts the law, and the goal goes on (no stop came: a late
    # state is no reason to abort it; its path tolerances, unset here, would still apply)
    fresh = deliver(core, 71, 71 * 0.01 + LATENCY, FALLEN)
    assert fresh.start.cause == ('restart after: 1 stale state (up to 0.4 s old, '
                                 'max_state_age_s = 0.1)')
    assert fresh.goal_id == goal.goal_id and core.follower.active_goal_id == goal.goal_id
    assert not fresh.start.time_restarted
    assert core.drain_statuses() == []


def test_a_long_cut_times_out_and_stale_states_do_not_revive_the_core():
    core = ControllerCore(J3, state_timeout_s=0.5)
    last = run_until(core, 50)
    stop = core.on_timer(49 * 0.01 + LATENCY + 0.51)
    assert stop is not None and core.timeouts == 1
    burst = cut_burst(50, back_wall=1.7, n=120)                 # a 1.2 s cut
    answers = [deliver(core, k, wall, FALLEN, effort=UNDER_ZERO) for k, wall, _ in burst]
    n_stale = sum(isinstance(a, Refused) for a in answers)
    assert n_stale > 100
    assert all(a.reason is RefusalReason.STALE for a in answers[:n_stale])
    first = answers[n_stale]
    assert first.start.cause.startswith('restart after: state timeout')
    np.testing.assert_array_equal(first.q_d, FALLEN)
    np.testing.assert_array_equal(first.start.tau_init, UNDER_ZERO)
    assert not np.array_equal(first.start.tau_init, last.tau)
    assert core.stops == 1


def test_stale_states_are_no_sign_of_life():
    core = ControllerCore(J3, state_timeout_s=0.5)
    run_until(core, 50)
    # the link now delivers every state 0.3 s late: none is answered, the timeout fires
    for k in range(50, 120):
        assert deliver(core, k, k * 0.01 + 0.3).reason is RefusalReason.STALE
        stop = core.on_timer(k * 0.01 + 0.3)
        if stop is not None:
            break
    assert stop is not None and stop.reason.startswith('state timeout')
    assert 0.5 < stop.silent_s <= 0.51 + 1e-9
    np.testing.assert_array_equal(stop.zero_command, np.zeros(3))


def test_on_states_answers_the_newest_only_in_real_time():
    core = ControllerCore(J3, state_timeout_s=0.5)
    core_anchor = run_until(core, 50).q_d
    burst = cut_burst(50, back_wall=0.85 + LATENCY, n=36)
    order = np.random.default_rng(5).permutation(len(burst))   # received in any order
    wall = burst[-1][1]
    batch = [StateSample(T0 + burst[i][0] * 10 * MS, J3, FALLEN, (0.0,) * 3, UNDER_ZERO)
             for i in order]
    answers = core.on_states(batch, wall_time_s=wall)
    commands = [i for i, a in enumerate(answers) if isinstance(a, Command)]
    assert len(commands) == 1 and batch[commands[0]].stamp_ns == T0 + 85 * 10 * MS
    newest = answers[commands[0]]
    ages = {T0 + k * 10 * MS: wall - (k * 0.01 + LATENCY) for k, _, _ in burst}
    for state, answer in zip(batch, answers, strict=True):
        if answer is newest:
            continue
        expected = (RefusalReason.STALE if ages[state.stamp_ns] > core.max_state_age_s
                    else RefusalReason.SUPERSEDED)
        assert answer.reason is expected, (ages[state.stamp_ns], answer)
    assert 'stale states' in newest.start.cause                # restarted: a cut came
    np.testing.assert_array_equal(newest.q_d, core_anchor)     # the hold goes on
    np.testing.assert_array_equal(newest.start.tau_init, UNDER_ZERO)
    assert core.law.samples == 1 and core.stamp_clock.steps == 0
    assert core.refusals[RefusalReason.SUPERSEDED] > 0

    # a short stall (40 ms): no stale state, the newest answered without a restart
    stall = [StateSample(T0 + k * 10 * MS, J3, FALLEN, (0.0,) * 3, UNDER_ZERO)
             for k in range(86, 91)]
    answers = core.on_states(stall, wall_time_s=0.90 + 0.04 + LATENCY)
    assert [type(a) for a in answers] == [Refused] * 4 + [Command]
    assert answers[-1].start is None
    assert {a.reason for a in answers[:4]} == {RefusalReason.SUPERSEDED}

    # the newest is malformed: the next newest is answered
    bad = [StateSample(T0 + 91 * 10 * MS, J3, FALLEN, (0.0,) * 3),
           StateSample(T0 + 92 * 10 * MS, J3, (0.1, math.nan, 0.2), (0.0,) * 3)]
    answers = core.on_states(bad, wall_time_s=0.92 + LATENCY)
    assert answers[1].reason is RefusalReason.NOT_FINITE and isinstance(answers[0], Command)


def test_on_states_when_even_the_newest_is_stale_answers_none():
    core = ControllerCore(J3, state_timeout_s=0.5)
    run_until(core, 50)
    late = [StateSample(T0 + k * 10 * MS, J3, Q0, (0.0,) * 3) for k in range(50, 60)]
    answers = core.on_states(late, wall_time_s=2.0)           # all > 1.4 s old
    assert {a.reason for a in answers} == {RefusalReason.STALE}
    assert core.stamp_clock.steps == 0                           # not taken for a clock step
    back = deliver(core, 200, 2.0 + LATENCY)
    assert isinstance(back, Command) and 'stale states' in back.start.cause


def test_lockstep_answers_every_state_and_never_measures_age():
    core = ControllerCore(J3, lockstep=True, max_state_age_s=0.05)
    run_until(core, 5)
    # sim time and wall time unrelated: the states come 10 s "late", in a batch
    batch = [StateSample(T0 + k * 10 * MS, J3, *moving(k)) for k in range(5, 10)]
    answers = core.on_states(batch, wall_time_s=10.0)
    assert all(isinstance(a, Command) for a in answers)
    assert [a.stamp_ns for a in answers] == [s.stamp_ns for s in batch]
    assert core.stamp_clock.samples == 0 and core.refused == 0


@pytest.mark.parametrize('name', ['paper', 'robust'])
def test_lockstep_with_an_age_limit_is_the_offline_simulator(name):
    """A lockstep plant that is slower than real time, stalls and re-sends: the controller
    with the age check on (lockstep) answers as offline, bit for bit; in real-time mode the
    same states would be refused as stale."""
    scenario = get_scenario(name, duration=2.0)
    settings = LawSettings()
    trace = simulate(scenario, settings)
    reference = dict(scenario.reference)
    plant, clock = Plant(scenario), SampleClock(scenario)
    kind = reference.pop('kind')
    core = ControllerCore(plant.joint_names, settings, kind, reference_settings=reference,
                          max_state_age_s=0.05, lockstep=True, state_timeout_s=0.0)
    realtime = ControllerCore(plant.joint_names, settings, kind, reference_settings=reference,
                              max_state_age_s=0.05, state_timeout_s=0.0)
    taus, wall, stale = [], 100.0, 0
    for k in range(scenario.steps + 1):
        q, dq = plant.measure()
        wall += 0.003 if k % 97 else 0.6           # 3 ms a step (slower than sim), stalls
        command = core.on_state(plant.time_ns, plant.joint_names, q, dq, plant.applied,
                                wall_time_s=wall)
        assert isinstance(command, Command) and not command.repeat
        if k % 97 == 0 and k:                      # the plant re-sends the state it sent
            again = core.on_state(plant.time_ns, plant.joint_names, q, dq, plant.applied,
                                  wall_time_s=wall + 0.5)
            assert again.repeat and again.tau is command.tau
        answer = realtime.on_state(plant.time_ns, plant.joint_names, q, dq, plant.applied,
                                   wall_time_s=wall)
        stale += isinstance(answer, Refused) and answer.reason is RefusalReason.STALE
        taus.append(command.tau)
        plant.advance(command.tau, clock.next_period_ns())
    np.testing.assert_array_equal(np.array(taus), trace.tau)
    assert stale > 0 and core.refused == 0


def test_sim_time_stamps_in_real_time_mode_are_absorbed_by_the_offset():
    core = ControllerCore(J3)
    for k in range(100):   # stamps from 0 (a simulated driver), local clock at 1e5 s
        answer = core.on_state(k * 10 * MS, list(J3), list(Q0), [0.0] * 3,
                               wall_time_s=1e5 + k * 0.01 + LATENCY)
        assert isinstance(answer, Command)
    assert core.stamp_clock.offset_s == pytest.approx(1e5 + LATENCY, abs=1e-6)


def test_a_driver_restart_while_active_is_a_clock_step():
    core = ControllerCore(J3, state_timeout_s=0.5)
    run_until(core, 50)
    restarted = [core.on_state(k * 10 * MS, list(J3), list(Q0), [0.0] * 3,
                               wall_time_s=3.0 + k * 0.01) for k in range(5)]
    assert {a.reason for a in restarted} == {RefusalReason.OLDER_STAMP}
    assert core.stamp_clock.steps == 1
    core.on_timer(3.5)
    back = core.on_state(60 * MS, list(J3), list(Q0), [0.0] * 3, wall_time_s=3.06)
    assert isinstance(back, Command) and back.start.cause.startswith('restart after')


def test_the_age_limit_is_an_option():
    never = ControllerCore(J3, max_state_age_s=0.0)
    run_until(never, 10)
    assert isinstance(deliver(never, 10, 5.0), Command)        # 4.9 s old, answered
    # no age limit and no state timeout: wall time means nothing, the local clock is unused
    untimed = ControllerCore(J3, state_timeout_s=0.0, max_state_age_s=0.0)
    assert untimed.max_state_age_s == 0.0 and not untimed.uses_local_clock
    run_until(untimed, 10)
    assert isinstance(deliver(untimed, 10, 5.0), Command)
    assert isinstance(deliver(untimed, 11, 5.0001), Command)   # a stall: no late feedback
    assert untimed.stamp_clock.samples == 0 and untimed.late_feedbacks == 0
    assert never.uses_local_clock                               # the state timeout uses it
    # one default, 0.1 s, whatever the state timeout (the node's parameter has the same)
    assert ControllerCore(J3, state_timeout_s=0.0).max_state_age_s == 0.1
    assert ControllerCore(J3, state_timeout_s=0.0, max_state_age_s=0.2).max_state_age_s == 0.2
    for bad in (-0.1, math.nan, 'soon'):
        with pytest.raises(ValueError, match='max_state_age_s'):
            ControllerCore(J3, max_state_age_s=bad)
    with pytest.raises(ValueError, match='lockstep'):
        ControllerCore(J3, lockstep='yes')
    core = ControllerCore(J3)
    run_until(core, 10)
    assert core.settings()['max_state_age_s'] == 0.1 and core.settings()['lockstep'] is False
    with pytest.raises(ValueError, match='max_state_age_s'):
        core.configure(max_state_age_s=-1.0)
    assert core.configure(max_state_age_s=0.5)['max_state_age_s'] == 0.5
    assert core.stamp_clock.step_s == 0.5
    assert isinstance(deliver(core, 10, 0.1 + 0.4), Command)   # 0.4 s old: now allowed


def test_counters_and_window_peaks():
    core = ControllerCore(J3, reference='trajectory', state_timeout_s=0.5)
    assert core.take_window_peaks() == (None, None)
    commands = [deliver(core, k, k * 0.01 + LATENCY, *moving(k)) for k in range(30)]
    deliver(core, 30, 0.3 + 0.25)                               # stale
    deliver(core, 31, 0.31, q=(0.0, math.nan, 0.0))             # not finite
    error, age = core.take_window_peaks()
    np.testing.assert_array_equal(error, np.max([np.abs(c.error_q) for c in commands], axis=0))
    assert age == pytest.approx(0.25 - LATENCY, abs=1e-3)
    assert core.take_window_peaks() == (None, None)
    goal = core.submit_trajectory(goal_to_pose(J3, Q0 + 0.1, 1.0))
    counters = core.counters()
    assert (counters.answered, counters.refused['STALE'], counters.refused['NOT_FINITE'],
            counters.refused['SUPERSEDED']) == (30, 1, 1, 0)
    assert counters.active and counters.stop_reason is None and not counters.timed_out
    assert counters.last_answer_local_s == pytest.approx(0.29 + LATENCY)
    assert counters.pending_goal_id == goal.goal_id and counters.last_goal_status is goal
    core.on_timer(2.0)
    counters = core.counters()
    assert counters.timed_out and counters.timeouts == 1 and not counters.active
    assert counters.last_goal_status.outcome is Outcome.ABORTED


def test_a_command_sent_too_late_to_act_is_not_fed_back_to_the_tde():
    """A stalled controller catching up answers states whose previous command left after
    they were measured: eq. (15) then gets the measured effort (what acted) as τ_{k−1}, the
    same torques as a law told so through TdeLaw.applied."""
    late = ControllerCore(J3, state_timeout_s=0.5)
    told = ControllerCore(J3, state_timeout_s=0.5, lockstep=True)   # measures no ages
    efforts = [EFFORT + 0.1 * k for k in range(60)]
    for k in range(50):
        a = deliver(late, k, k * 0.01 + LATENCY, *moving(k), effort=efforts[k])
        b = deliver(told, k, k * 0.01 + LATENCY, *moving(k), effort=efforts[k])
        np.testing.assert_array_equal(a.tau, b.tau)
    assert late.late_feedbacks == 0                  # on time: the command is fed back
    # a 60 ms stall: states 50-55 answered in a row from 0.551 s
    for i, k in enumerate(range(50, 56)):
        if i > 0:   # the previous command (sent 0.05 .. 0 s late) left after this state
            told.law.applied(efforts[k])
        a = deliver(late, k, 0.551 + 1e-4 * i, *moving(k), effort=efforts[k])
        b = deliver(told, k, 0.551 + 1e-4 * i, *moving(k), effort=efforts[k])
        assert a.start is None
        np.testing.assert_array_equal(a.tau, b.tau)
    assert late.late_feedbacks == 5
    # and not where the previous command could act: back on time
    a = deliver(late, 56, 0.56 + LATENCY, *moving(56), effort=efforts[56])
    b = deliver(told, 56, 0.56 + LATENCY, *moving(56), effort=efforts[56])
    np.testing.assert_array_equal(a.tau, b.tau)
    assert late.late_feedbacks == 5


@pytest.mark.parametrize('how', ['stop', 'timeout', 'stale burst', 'batch'])
def test_every_restart_starts_the_tde_from_the_fresh_state_s_measured_effort(how):
    core = ControllerCore(J3, state_timeout_s=0.5)
    last = run_until(core, 50)
    fresh_effort = np.array([0.25, -3.5, 1.0])     # neither the last command nor EFFORT
    if how == 'stop':
        core.stop('deactivated')
    elif how == 'timeout':
        core.on_timer(1.2)
    if how == 'batch':
        batch = [StateSample(T0 + k * 10 * MS, J3, FALLEN, (0.0,) * 3, UNDER_ZERO)
                 for k in range(50, 80)] + \
            [StateSample(T0 + 80 * 10 * MS, J3, FALLEN, (0.0,) * 3, fresh_effort)]
        first = core.on_states(batch, wall_time_s=0.80 + LATENCY)[-1]
    else:
        if how == 'stale burst':
            for k, wall, _ in cut_burst(50, back_wall=0.8 + LATENCY, n=20):
                assert deliver(core, k, wall, FALLEN, effort=UNDER_ZERO).reason is \
                    RefusalReason.STALE
        first = deliver(core, 80, 0.8 + 0.003, FALLEN, effort=fresh_effort)
    assert isinstance(first, Command) and first.start.cause.startswith('restart after')
    assert first.start.tau_init_from == 'measured effort'
    np.testing.assert_array_equal(first.start.tau_init, fresh_effort)
    if how in ('stop', 'timeout'):  # τ_0 = τ_init + M̄ v_0, v_0 = 0 at the held pose
        np.testing.assert_array_equal(first.tau, fresh_effort)
    assert not np.array_equal(first.tau, last.tau)
    # after a stop the measured pose is held; after stale states only, the hold goes on
    np.testing.assert_array_equal(first.q_d, FALLEN if how in ('stop', 'timeout') else last.q_d)


@pytest.mark.parametrize('arm', ARM_NAMES)
@pytest.mark.slow
def test_the_shipped_arms_hold_then_follow_a_trajectory_offline(arm):
    """Issue 7 on every shipped arm, offline (the core drives the simulated plant as the node
    does over DDS): in trajectory mode the arm holds its pose within 1e-3 rad for 2 s under
    sensor noise (no eq. 31 disturbance), then follows a 3-point goal with velocities with
    RMS |q − q_d| ≤ 2e-3 rad, and the goal succeeds. The arm files' law settings
    (terminal_gain_limit for the real arms; ANAT-3's file keeps the paper's, so it is given
    here: docs/hold.md)."""
    from anat_control.configuration import (
        arm_file,
        controller_trajectory_settings,
        load_parameter_file,
        offline_run,
    )

    scenario, law = offline_run(arm_file(arm))
    if arm == 'anat3':
        law = law.replace(terminal_gain_limit=40.0)
    values = load_parameter_file(arm_file(arm))['anat_controller']
    joints = values['joints']
    # ANAT-3 stands where issue 7 puts it; the real arms at their reference's centre.
    pose = np.array([0.6, -0.4, 0.5]) if arm == 'anat3' else \
        np.asarray(values['reference_offset'], dtype=float)
    # No eq. (31) disturbance (ANAT-3's file has the paper's): the arm stands, as in issue 7.
    plant = Plant(scenario.replace(q0=tuple(pose), disturbance_scale=0.0, noise_q_std=1e-6,
                                   noise_dq_std=1e-5, seed=3))
    core = ControllerCore(joints, law, 'trajectory', state_timeout_s=0.0,
                          trajectory_settings=controller_trajectory_settings(values, joints))
    step = np.resize([0.3, -0.2, 0.25], len(joints))
    goal = TrajectoryGoal(joints, [TrajectoryPoint(1.5, pose + 0.5 * step, 0.5 * step),
                                   TrajectoryPoint(3.0, pose + step, 0.1 * step),
                                   TrajectoryPoint(4.5, pose + 0.2 * step, np.zeros_like(step))])
    holding, errors, outcomes = [], [], []
    for k in range(1200):
        q, dq = plant.measure()
        # The first state carries the holding torque, as a braked driver reports it.
        effort = plant.arm.gravity(pose) if k == 0 else plant.applied
        if k == 200:
            outcomes.append(core.submit_trajectory(goal).outcome)
        command = core.on_state(10**9 + k * plant.scenario.period_ns, joints, q, dq, effort,
                                wall_time_s=0.01 * k)
        assert isinstance(command, Command), command
        (holding if k < 200 else errors).append(plant.q - command.q_d)
        plant.advance(command.tau, plant.scenario.period_ns)
        outcomes += [status.outcome for status in core.drain_statuses()]
    assert np.max(np.abs(holding)) <= 1e-3
    assert np.sqrt(np.mean(np.square(errors[:460]), axis=0)).max() <= 2e-3
    assert outcomes[-1] == Outcome.SUCCEEDED, outcomes


def test_a_supervisor_stop_names_the_joint():
    """Effort limits far below what the error asks for, the floor at the configured M̄: the
    supervisor stops at once, and the core's reason names the joint, not its index."""
    joints = ('shoulder', 'elbow', 'wrist')
    core = ControllerCore(joints, {'supervisor': 'adapt', 'effort_limits': 0.05,
                                   'supervisor_pinned_s': 0.02, 'supervisor_min_scale': 1.0})
    q0 = np.array([0.6, -0.4, 0.5])
    answers = [core.on_state(k * 10_000_000, list(joints), list(q0 if k == 0 else q0 + 0.3),
                             [0.0] * 3, wall_time_s=k * 0.01) for k in range(20)]
    refused = [a for a in answers if isinstance(a, Refused)]
    assert refused, 'the supervisor did not stop'
    assert refused[0].reason == RefusalReason.SUPERVISOR
    assert any(f'supervisor: {name}: torque at its limit' in refused[0].message
               for name in joints), refused[0].message
