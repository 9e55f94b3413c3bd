"""The controller node on a real arm's terms, over DDS: hold, trajectories, refusals, tolerances,
a driver that stalls, and the latched settings.

The plant (ANAT-3, real time, 100 Hz, no eq. (31) disturbance) and the controller run as
separate processes (``nodes`` fixture, each test in a ROS domain of its own); the test process
itself is the client: an rclpy node (:class:`support.controller_client.Client`) on the test's
domain that sends goals on ``~/joint_trajectory``, sets parameters, and records
``~/controller_state`` (read with the standard control_msgs/JointTrajectoryControllerState:
reference, feedback, error, output per answered state), ``~/reference``,
``~/trajectory_status`` and ``~/settings``. Waits are on conditions (a status, a number of
states, a log line), never on
a fixed sleep; the runs' lengths are the experiments'.
"""
from __future__ import annotations

import json
import math
import time

from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from support.controller_client import JOINTS, NS, PLANT, Client, wait_status
from support.processes import (
    START_TIMEOUT_S,
    Nodes,
    hold,
    refused_only_superseded,
    stall,
    wait_until,
)

from anat_control import topics
from anat_control.tools.bringup import recorded_counts

pytestmark = pytest.mark.dds

Q0 = (0.6, -0.4, 0.5)
# Real-time tolerances (this VM loaded by other jobs). The standing arm (no disturbance)
# starts from its reported holding torque, so it stands in equilibrium: in hold it moved by 0
# rad, exactly, in 3 s, and its first torque was the steady one to the bit, at load average
# 11 here. HOLD_TOLERANCE bounds a hold that something excites (a refusal, a restart, a
# roundoff residue; docs/hold.md §7.1: 1e-4 to 2.7e-3 rad by pose and gains) and fails a
# start that is not bumpless (a fall of 1e-2 rad from zero effort). FIRST_TORQUE_MARGIN
# compares two efforts of the states, no timing: loose on purpose, it fails a first torque
# far above the holding one (a start from a stale or a zero τ_init overshoots).
# TRACKING_RMS: RMS |ε| along a 3 s cubic in real time, 1-5e-4 rad per joint on a quiet
# machine (docs/ros.md); real time adds the latency and pauses of RT_RMS_FACTOR's comment
# (support/processes.py), and at load average 12-16 the controller starved of CPU answers
# late enough for the loop to ring (the brake test's measurement): this test then fails
# (seen here, on main too), the path tolerance first.
HOLD_TOLERANCE = 1e-3        # rad: no joint moves more in the first 3 s of hold
FIRST_TORQUE_MARGIN = 0.2    # the first torque ≤ 1.2 × the steady holding torque
TRACKING_RMS = 2e-3          # rad: RMS |ε| per joint along a trajectory with velocities


@pytest.fixture
def client(ros_env):
    started = Client(int(ros_env['ROS_DOMAIN_ID']))
    try:
        yield started
    finally:
        started.close()


def start_arm(nodes: Nodes, client: Client, *controller_params: str, plant_params=()):
    """Controller (anat3 file + overrides), then the standing arm; (controller, plant) once
    the controller answers states."""
    controller = nodes.node('controller', 'controller', *controller_params)
    client.wait_subscribed([controller])
    plant = nodes.node('plant', 'plant', *PLANT, *plant_params)
    wait_until(lambda: len(client.records('state')) >= 10, START_TIMEOUT_S,
               'the controller answering states', watch=[controller, plant])
    return controller, plant


def check_holds(states: dict, pose, tolerance: float, what: str):
    """q_d stays the pose, and no joint moves farther than ``tolerance`` from it."""
    np.testing.assert_array_equal(states['q_d'], np.broadcast_to(pose, states['q_d'].shape),
                                  err_msg=f'{what}: q_d moved')
    moved = np.max(np.abs(states['q'] - np.asarray(pose)), axis=0)
    assert np.all(moved <= tolerance), f'{what}: joints moved {moved} rad > {tolerance}'
    return moved


# --- (a) hold ------------------------------------------------------------------------------------
def test_an_arm_standing_under_hold_does_not_move_and_starts_with_its_holding_torque(
        nodes, client):
    # The plant reports the holding (gravity) torque while braked, as a real arm's joint
    # torque sensors would: the controller starts from that measured effort (bumpless).
    controller, plant = start_arm(nodes, client, 'reference:=hold')
    wait_until(lambda: (client.records('state')[-1]['stamp'] - client.records('state')[0]['stamp'])
               >= 3.2 * NS, 15.0, '3 s of hold', watch=[controller, plant])
    # A goal to a controller in hold is refused, and changes nothing.
    client.send('not-trajectory-mode', JOINTS, [(1.0, (0.7, -0.3, 0.4))])
    refused = wait_status(client, 'not-trajectory-mode', 'refused', [controller])
    assert 'not in trajectory mode' in refused['reason'], refused
    states = client.states()
    first = states['stamp'][0]
    window = states['stamp'] <= first + 3 * NS
    three_s = {k: v[window] for k, v in states.items()}
    q_start = three_s['q'][0]
    np.testing.assert_allclose(q_start, Q0, rtol=0, atol=1e-9)  # braked until then
    moved = check_holds(three_s, q_start, HOLD_TOLERANCE, 'hold, first 3 s')
    steady = states['tau'][states['stamp'] >= first + 2 * NS].mean(axis=0)
    first_tau = states['tau'][0]
    print(f'hold: largest motion {moved} rad in 3 s; first torque {first_tau}, steady {steady}')
    assert np.all(np.abs(first_tau) <= (1 + FIRST_TORQUE_MARGIN) * np.abs(steady) + 1e-6), \
        (first_tau, steady)
    assert 'τ_init from measured effort' in controller.text(), controller.tail()
    assert controller.stop() == 0 and refused_only_superseded(controller), controller.tail()


# --- (b) trajectories ----------------------------------------------------------------------------
def spline_residual(states: dict) -> np.ndarray:
    """|q_d(k+1) − (q_d + q̇_d h + q̈_d h²/2)(k)| per sample and joint: O(h³) along a smooth
    spline, larger where the acceleration steps (a cubic's knots), and a step of q_d shows."""
    h = np.diff(states['stamp'])[:, None] / NS
    predicted = states['q_d'][:-1] + states['dq_d'][:-1] * h + 0.5 * states['ddq_d'][:-1] * h**2
    return np.abs(states['q_d'][1:] - predicted)


def test_a_trajectory_is_followed_and_a_replacement_continues_q_d(nodes, client):
    controller, plant = start_arm(nodes, client, 'reference:=trajectory',
                                  'path_tolerance:=0.05', 'goal_tolerance:=0.01',
                                  'goal_time:=1.0')
    q0 = np.array(Q0)
    # A: three points with velocities (cubic segments), back to rest at the end.
    points = [(1.0, q0 + (0.2, -0.15, 0.1), (0.2, -0.1, 0.1)),
              (2.0, q0 + (0.3, 0.0, 0.2), (0.0, 0.1, 0.0)),
              (3.0, q0 + (0.1, 0.1, 0.0), (0.0, 0.0, 0.0))]
    client.send('A', JOINTS, points)
    accepted = wait_status(client, 'A', 'accepted', [controller])
    succeeded = wait_status(client, 'A', 'succeeded', [controller, plant])
    start, end = int(accepted['stamp_ns']), int(succeeded['stamp_ns'])
    along = client.states(start)
    along = {k: v[along['stamp'] <= end] for k, v in along.items()}
    rms = np.sqrt(np.mean(along['error'] ** 2, axis=0))
    print(f'trajectory A: {len(along["stamp"])} states, RMS |ε| {rms} rad')
    # on the state-stamp clock, so the load does not enter: the goal cannot succeed before
    # its last point, 3 s after its start; 0.05 s is 5 samples of slack in where it is stamped
    assert (end - start) / NS >= 3.0 - 0.05
    assert np.all(rms <= TRACKING_RMS), rms
    np.testing.assert_allclose(along['q_d'][-1], points[-1][1], rtol=0, atol=1e-12)

    # B, replaced half-way by C: q_d goes on from B's desired state, no step.
    client.send('B', JOINTS, [(2.0, q0 + (0.4, -0.3, 0.3), (0.1, 0.0, 0.1)),
                              (4.0, q0, (0.0, 0.0, 0.0))])
    b_accepted = wait_status(client, 'B', 'accepted', [controller])
    wait_until(lambda: client.records('state')[-1]['stamp'] >= int(b_accepted['stamp_ns'])
               + 1.5 * NS, 10.0, 'B half-way', watch=[controller, plant])
    client.send('C', JOINTS, [(1.0, q0 + (-0.1, 0.1, -0.1), (0.0, 0.0, 0.0)),
                              (2.0, q0, (0.0, 0.0, 0.0))])
    replaced = wait_status(client, 'B', 'replaced', [controller])
    wait_status(client, 'C', 'succeeded', [controller, plant])
    assert replaced['level'] == 1 and 'replaced by goal' in replaced['reason'], replaced
    switch = int(replaced['stamp_ns'])
    run = client.states(int(b_accepted['stamp_ns']))
    residual = spline_residual(run)
    at = np.flatnonzero(run['stamp'][1:] == switch)
    assert at.size == 1, 'the replacement is not at an answered state'
    elsewhere = np.delete(residual, at, axis=0).max(axis=0)
    print(f'replacement: q_d residual {residual[at[0]]} rad at the switch, up to {elsewhere} '
          'elsewhere along the splines')
    assert np.all(residual[at[0]] <= elsewhere + 1e-9), (residual[at[0]], elsewhere)
    # ~/reference carries the same q_d as ~/controller_state
    reference = {r['stamp']: r['q_d'] for r in client.records('reference')}
    np.testing.assert_array_equal([reference[s] for s in run['stamp'] if s in reference],
                                  run['q_d'][np.isin(run['stamp'], list(reference))])
    assert controller.stop() == 0, controller.tail()


# --- (c) refusals --------------------------------------------------------------------------------
REFUSALS = {
    # client id: (joint names, points, header stamp, what the reason says)
    'unknown-joint': (('joint1', 'joint2', 'joint9'), [(1.0, (0.6, -0.4, 0.5))], 0,
                      'not controlled'),
    'partial': (('joint1', 'joint2'), [(1.0, (0.6, -0.4))], 0, 'partial goals are not allowed'),
    'ended': (JOINTS, [(1.0, Q0)], NS, 'already ended'),
    'non-increasing': (JOINTS, [(1.0, Q0), (1.0, Q0)], 0, 'strictly increase'),
    'negative-time': (JOINTS, [(-1.0, Q0)], 0, 'negative'),
    'nan': (JOINTS, [(1.0, (0.6, math.nan, 0.5))], 0, 'not finite'),
    'inf-velocity': (JOINTS, [(1.0, Q0, (0.0, math.inf, 0.0))], 0, 'not finite'),
    'wrong-length': (JOINTS, [(1.0, (0.6, -0.4))], 0, '2 positions for 3 joint'),
    'outside-limits': (JOINTS, [(1.0, (0.6, -2.5, 0.5))], 0, 'outside its limits'),
    'final-velocity': (JOINTS, [(1.0, Q0, (0.0, 0.1, 0.0))], 0, 'not zero'),
    'effort': (JOINTS, [(1.0, Q0, (0.0,) * 3, (0.0,) * 3, (1.0,) * 3)], 0, 'efforts'),
    'empty': ((), [], 0, 'names no joints'),
    'no-points': (JOINTS, [], 0, 'no points'),
}


def test_every_malformed_goal_is_refused_with_its_reason_and_the_arm_holds(nodes, client):
    controller, plant = start_arm(nodes, client, 'reference:=trajectory',
                                  'position_min:=[-2.0,-2.0,-2.0]',
                                  'position_max:=[2.0,2.0,2.0]')
    first = client.records('state')[0]
    for client_id, (names, points, stamp_ns, _) in REFUSALS.items():
        client.send(client_id, names, points, stamp_ns)
        # one at a time, as a client waiting for its goal's outcome (JTC's queue is 10 deep)
        wait_until(lambda c=client_id: client.status_of(c), 10.0, f'the status of {client_id}',
                   watch=[controller])
    for client_id, (*_, words) in REFUSALS.items():
        (status,) = client.status_of(client_id)
        assert status['outcome'] == 'refused' and status['level'] == 2, status
        assert words in status['reason'], (client_id, status['reason'])
        assert status['message'] == f'refused: {status["reason"]}'
        assert status['name'] == 'anat_controller/trajectory'
        assert status['goal_stamp_ns'] == str(REFUSALS[client_id][2])
        assert f'({client_id}) refused' in controller.text()
    # A flood: every malformed goal 100 times, as fast as one publisher goes (the fault
    # table of docs/network.md). The controller refuses what reaches it (its reliable queue
    # keeps 10, as JTC's), never stops answering the arm's states, and holds.
    flood_started, flood_stamp = time.time(), client.records('state')[-1]['stamp']
    sent = 0
    for round_ in range(100):
        for client_id, (names, points, stamp_ns, _) in REFUSALS.items():
            client.send(f'flood-{round_}-{client_id}', names, points, stamp_ns)
            sent += 1
    flood_s = time.time() - flood_started
    hold(1.0, watch=[controller, plant])
    flooded = [s for s in client.records('status') if s['hardware_id'].startswith('flood-')]
    assert flooded and all(s['outcome'] == 'refused' for s in flooded), flooded[:3]
    stamps = client.states(flood_stamp)['stamp']
    longest_gap_s = float(np.max(np.diff(stamps))) / NS
    print(f'flood: {sent} malformed goals in {flood_s:.2f} s, {len(flooded)} refusals '
          f'received, longest gap between answered states {longest_gap_s * 1e3:.1f} ms')
    # state stamps are the plant's wall clock: a gap is the controller (or the plant)
    # paused. Measured 139 ms during the flood at load average 11; 0.5 s is where the state
    # timeout would have stopped the controller (checked next): a flood must not get there.
    assert longest_gap_s < 0.5, f'the controller stopped answering for {longest_gap_s:.2f} s'
    assert 'state timeout' not in controller.text(), controller.tail()
    # nothing changed: the arm held its pose all along, and a good goal is still followed
    check_holds(client.states(), first['q'], HOLD_TOLERANCE, 'hold through the refusals')
    client.send('good', JOINTS, [(0.5, np.array(Q0) + 0.05, (0.0,) * 3)])
    wait_status(client, 'good', 'succeeded', [controller, plant])
    assert controller.stop() == 0, controller.tail()


# --- (d) a path tolerance violated ----------------------------------------------------------------
def test_a_path_tolerance_violation_aborts_holds_and_reports_it(nodes, client):
    # joint2 carries ~8 N·m of gravity here; 8.5 N·m cannot also give it the ~10 rad/s² the
    # move needs, so it lags until |ε| passes the 0.02 rad path tolerance.
    controller, plant = start_arm(nodes, client, 'reference:=trajectory',
                                  'path_tolerance:=0.02', 'effort_limits:=[0.0,8.5,0.0]')
    client.send('too-fast', JOINTS, [(0.6, (0.6, -1.0, 0.5), (0.0,) * 3)])
    aborted = wait_status(client, 'too-fast', 'aborted', [controller, plant])
    assert 'path tolerance violated' in aborted['reason'] and 'joint2' in aborted['reason'], \
        aborted
    assert aborted['level'] == 2
    assert 'aborted: path tolerance violated' in controller.text()
    at = int(aborted['stamp_ns'])
    wait_until(lambda: client.records('state')[-1]['stamp'] >= at + 3 * NS, 10.0,
               '3 s after the abort', watch=[controller, plant])
    after = client.states(at)
    # held at the measured position of the abort, with the limit the arm can hold there
    hold_pose = after['q'][0]
    np.testing.assert_array_equal(after['q_d'], np.broadcast_to(hold_pose, after['q_d'].shape))
    t = (after['stamp'] - at) / NS
    e = np.abs(after['error']).max(axis=1)
    for s in (0, 0.5, 1.0, 1.5, 2.0, 2.5, 2.9):
        print(f'{s} s after the abort: |ε| {e[np.searchsorted(t, s)]:.3g}')
    # The arm is moving when the goal is aborted and the law works against a saturated
    # joint2 (0.5 N·m of margin over gravity): it overshoots the hold pose by some 0.08 rad
    # before it settles, within 2.5 s (of the stamps' time). With 0.5 N·m of margin the settling
    # is slow and load-sensitive: at load average 12 it was 9.0e-3 rad at 2.5 s and 8.1e-3 at
    # 2.9 s (failed); 5e-3 holds on a quieter machine only.
    settled = after['stamp'] >= at + 2.5 * NS
    assert np.all(np.abs(after['error'][settled]) <= 5e-3), e[settled]
    assert controller.stop() == 0, controller.tail()


# --- (e) a driver that stops and starts again -----------------------------------------------------
def test_a_driver_that_stalls_restarts_the_controller_in_hold_at_the_measured_pose(nodes, client):
    controller, plant = start_arm(nodes, client, 'reference:=trajectory')
    client.send('long', JOINTS, [(4.0, np.array(Q0) + (0.3, -0.2, 0.2), (0.0,) * 3)])
    accepted = wait_status(client, 'long', 'accepted', [controller])
    wait_until(lambda: client.records('state')[-1]['stamp'] >= int(accepted['stamp_ns']) + NS,
               10.0, '1 s into the trajectory', watch=[controller, plant])
    stalled = time.time()
    # > state_timeout_s 0.5. The plant holds the last torque while it is stopped, as a drive
    # with no watchdog would: the arm drifts away from the trajectory meanwhile.
    stall(plant, 0.7, watch=[controller])
    aborted = wait_status(client, 'long', 'aborted', [controller])
    assert 'state timeout' in aborted['reason'], aborted
    wait_until(lambda: controller.events('states are back', since=stalled), 10.0,
               'the controller restarting', watch=[controller, plant])
    states = client.states()
    # exactly one gap over the state timeout, the 0.7 s stall; a loaded VM pauses for 20-300
    # ms (RT_RMS_FACTOR's comment), below the 0.5 s this counts
    gaps = np.flatnonzero(np.diff(states['stamp']) > 0.5 * NS)
    assert gaps.size == 1, f'{gaps.size} gaps of > 0.5 s between answered states'
    restart = gaps[0] + 1
    wait_until(lambda: client.records('state')[-1]['stamp'] >= states['stamp'][restart] + NS,
               10.0, '1 s after the restart', watch=[controller, plant])
    after = client.states(int(states['stamp'][restart]))
    # q_d = the measured position at the restart, then held: no step between q and q_d
    np.testing.assert_array_equal(after['q_d'][0], after['q'][0])
    np.testing.assert_array_equal(after['q_d'], np.broadcast_to(after['q'][0],
                                                                after['q_d'].shape))
    assert np.all(after['dq_d'] == 0.0)
    before = states['q_d'][restart - 1]
    print(f'restart: q_d {after["q_d"][0]} (before the stall {before}); |ε| after 1 s '
          f'{np.abs(after["error"][-1])}')
    # 1 s after restarting in hold from an arm that drifted under its held torque: 5.4e-4
    # rad at most in most runs (load average 11), but 0.17 rad once (clean-clone run of
    # 2026-12-22): the arm drifts 0.6-4.5 rad during the stall and is still moving fast when
    # the hold starts, so how soon it stops varies. What tells a hold at the measured pose
    # from a restart onto the old trajectory is the distance: held, the error is a small
    # share of how far the arm drifted from the old desired position; restarted onto it, the
    # error would be that distance.
    drift = np.abs(after['q'][0] - before)
    error = np.abs(after['error'][-1])
    assert np.all(error <= np.maximum(5e-3, 0.2 * drift)), (error, drift)
    assert controller.stop() == 0, controller.tail()


# --- (f) settings ------------------------------------------------------------------------------
def read_settings_from_bag(bag) -> list[dict]:
    from std_msgs.msg import String

    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as handle:
        return [json.loads(deserialize_message(message.data, String).data)
                for _, channel, message in make_reader(handle).iter_messages(
                    topics=[topics.SETTINGS_TOPIC])]


def test_the_latched_settings_hold_what_is_in_effect_and_follow_parameter_changes(
        nodes, client, tmp_path):
    controller = nodes.node('controller', 'controller', 'reference:=trajectory',
                            'position_min:=[-2.0,-2.0,-2.0]', 'position_max:=[2.0,2.0,2.0]')
    wait_until(lambda: client.records('settings'), START_TIMEOUT_S, 'the latched settings',
               watch=[controller])
    # a recorder that starts later still gets the latched settings
    bag = tmp_path / 'bag'
    recorder = nodes.node('recorder', 'recorder', f'output:={bag}')
    wait_until(lambda: f'subscribed {topics.SETTINGS_TOPIC} (' in recorder.text()
               and 'transient_local' in recorder.text(), START_TIMEOUT_S,
               'the recorder subscribing the settings', watch=[recorder, controller])
    # ... once it has it: the writer keeps only the newest (depth 1), so a change published
    # before the historical sample reached the late recorder would replace it there.
    wait_until(lambda: recorded_counts(bag).get(topics.SETTINGS_TOPIC, 0) >= 1,
               START_TIMEOUT_S, 'the recorder recording the latched settings',
               watch=[recorder, controller])
    (initial,) = client.records('settings')
    assert initial['reference']['mode'] == 'trajectory'
    assert initial['joints'] == list(JOINTS)
    assert initial['law']['law'] == 'ntsosm' and initial['law']['lambda1'] == [5.0] * 3
    assert initial['trajectory']['position_min'] == [-2.0] * 3
    assert initial['trajectory']['path_tolerance'] == [0.0] * 3

    results = [client.set_parameter('lambda1', [4.0, 4.5, 5.0]),
               client.set_parameter('path_tolerance', 0.05),
               client.set_parameter('path_tolerance', -1.0),
               client.set_parameter('position_max', [1.0, 1.0, 1.0])]
    assert [r.successful for r in results] == [True, True, False, False], results
    assert 'path_tolerance' in results[2].reason, results[2].reason
    assert 'read-only' in results[3].reason, results[3].reason
    wait_until(lambda: len(client.records('settings')) >= 3, 10.0, 'the settings republished',
               watch=[controller])
    hold(0.3, watch=[controller])  # a refused change must not publish anything: give it time
    settings = client.records('settings')
    assert len(settings) == 3, settings
    assert settings[1]['law']['lambda1'] == [4.0, 4.5, 5.0]
    assert settings[1]['trajectory']['path_tolerance'] == [0.0] * 3
    assert settings[2]['law']['lambda1'] == [4.0, 4.5, 5.0]
    assert settings[2]['trajectory']['path_tolerance'] == [0.05] * 3
    assert settings[2]['trajectory']['position_max'] == [2.0] * 3  # the refused change
    # a core option defined changeable (read_only=False) is applied too, not just accepted
    assert initial['state_timeout_s'] == 0.5 and initial['max_state_age_s'] == 0.1
    results = [client.set_parameter('state_timeout_s', 0.25),
               client.set_parameter('max_state_age_s', -1.0)]
    assert [r.successful for r in results] == [True, False], results
    assert 'max_state_age_s' in results[1].reason, results[1].reason
    wait_until(lambda: len(client.records('settings')) >= 4, 10.0, 'the settings republished',
               watch=[controller])
    settings = client.records('settings')
    assert settings[3]['state_timeout_s'] == 0.25 and settings[3]['max_state_age_s'] == 0.1
    assert controller.stop() == 0 and recorder.stop() == 0
    assert read_settings_from_bag(bag) == settings


# --- the message conversion (no processes) -------------------------------------------------------
@pytest.mark.parallel
def test_a_joint_trajectory_message_becomes_the_cores_goal():
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from anat_control.nodes.controller import goal_from_message

    msg = JointTrajectory(joint_names=['joint2', 'joint1'])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    first = JointTrajectoryPoint(positions=[0.1, 0.2], velocities=[0.0, 0.5])
    first.time_from_start.sec, first.time_from_start.nanosec = 1, 250_000_000
    last = JointTrajectoryPoint(positions=[0.3, 0.4], velocities=[0.0, 0.0],
                                accelerations=[0.0, 0.0])
    last.time_from_start.sec = 3
    msg.points = [first, last]
    goal = goal_from_message(msg)
    assert goal.joint_names == ('joint2', 'joint1')
    assert goal.start_time_ns == 12 * NS + 345
    assert [p.time_from_start for p in goal.points] == [1.25, 3.0]
    assert goal.points[0].positions == (0.1, 0.2) and goal.points[0].velocities == (0.0, 0.5)
    assert goal.points[0].accelerations is None and goal.points[0].effort is None  # not given
    assert goal.points[1].accelerations == (0.0, 0.0)
    assert goal_from_message(JointTrajectory()).points == ()  # the core refuses it, with why
