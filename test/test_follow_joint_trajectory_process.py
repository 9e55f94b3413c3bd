"""The FollowJointTrajectory action over DDS, as MoveIt's simple controller manager uses it.

Plant and controller are processes of their own (``nodes`` fixture); the test process is the
client (:class:`ActionClient`: the controller-process test's client with an rclpy action
client on ``/anat_controller/follow_joint_trajectory``). Like
``moveit_simple_controller_manager``, it sends goals with no tolerances of their own (the
controller's apply), starting at the current state, and judges a goal by its action status.

* ANAT-3 in real time and the UR5e in lockstep: a 3-point goal succeeds (RMS |ε| ≤ 2e-3 rad)
  with feedback; a goal whose own path tolerance is violated aborts with
  PATH_TOLERANCE_VIOLATED and the arm holds; a cancel holds the desired position; a
  preempted goal ends with INVALID_GOAL; a rejected goal (unknown joints) changes nothing.

Waits are on conditions (a result, a number of states) with timeouts, never a fixed sleep.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

from action_msgs.msg import GoalStatus
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointTolerance
from control_msgs.srv import QueryTrajectoryState
import numpy as np
import pytest
from rclpy.action import ActionClient as RclpyActionClient
from support.controller_client import JOINTS, NS, PLANT, Client, wait_status
from support.processes import (
    START_TIMEOUT_S,
    by_name,
    recorder_listens_to_controller,
    wait_until,
)
from trajectory_msgs.msg import JointTrajectoryPoint

from anat_control import topics
from anat_control.analysis.analyze import trace_from_bag
from anat_control.bag.reader import read_bag
from anat_control.paths import config_file
from anat_control.reference.trajectory import (
    TrajectoryFollower,
    TrajectoryGoal,
    TrajectorySettings,
)
from anat_control.topics import RECORDED_TOPICS

pytestmark = pytest.mark.dds

# Real time on a loaded machine: the 3-point goal's RMS |ε| was 1-5e-4 rad per joint on
# ANAT-3 (docs/ros.md), the bound is 4 times the worst, for the latency and the pauses of
# RT_RMS_FACTOR's comment (support/processes.py); the UR5e's run is lockstep (exact timing).
# A hold after a cancel or an abort starts from a moving arm, stopped by the law: its drift
# once settled (1-2 s after) is the hold's, 1e-4 rad and less on a standing arm
# (test_controller_process's comment), so 1e-3 fails a hold that keeps moving.
TRACKING_RMS = 2e-3     # rad, the bound on RMS |ε| of a 3-point goal
HOLD_TOLERANCE = 1e-3   # rad, how far the arm may move once it holds after an abort
RESULT_TIMEOUT_S = 30.0
# the 3-point move's length: lockstep runs cost little wall time, and the UR5e's wrist_1
# (moved by the others) needs a gentler move than ANAT-3 for the same RMS
MOVE_S = {'anat3': 3.0, 'ur5e': 5.0}
# goals that are preempted or canceled while they run: lockstep runs ~30x real time, so the
# UR5e's are long enough in its time for a client's round trip
LONG_S = {'anat3': 3.0, 'ur5e': 60.0}
# how far the via point is from the start (rad): ANAT-3's as in the topic goals' test
OFFSETS = {'anat3': (0.3, 0.0, 0.2), 'ur5e': (0.1, -0.1, 0.1, -0.1, 0.1, -0.1)}
UR5E = config_file('arms/ur5e.yaml')
UR5E_JOINTS = ('shoulder_pan_joint', 'shoulder_lift_joint', 'elbow_joint', 'wrist_1_joint',
               'wrist_2_joint', 'wrist_3_joint')


class ActionClient(Client):
    """The controller-process client with a FollowJointTrajectory action client."""

    def __init__(self, domain_id: int):
        super().__init__(domain_id)
        self.action = RclpyActionClient(self.node, FollowJointTrajectory,
                                        topics.FOLLOW_JOINT_TRAJECTORY_ACTION)
        self.feedback: list = []
        self._query = self.node.create_client(QueryTrajectoryState,
                                              topics.QUERY_STATE_SERVICE)

    def query(self, stamp_ns: int):
        """~/query_state at a stamp; the response."""
        assert self._query.wait_for_service(timeout_sec=START_TIMEOUT_S)
        request = QueryTrajectoryState.Request()
        request.time.sec, request.time.nanosec = divmod(int(stamp_ns), NS)
        future = self._query.call_async(request)
        wait_until(future.done, 15.0, 'the query_state answer')
        return future.result()

    def goal(self, joint_names, points, *, path_tolerance=(), client_id=''):
        """A goal as MoveIt sends it: no tolerances (unless given), header stamp 0."""
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.header.frame_id = client_id
        goal.trajectory.joint_names = list(joint_names)
        for t, positions, velocities in points:
            point = JointTrajectoryPoint(positions=[float(v) for v in positions],
                                         velocities=[float(v) for v in velocities])
            point.time_from_start.sec = int(math.floor(t))
            point.time_from_start.nanosec = int(round((t - math.floor(t)) * NS))
            goal.trajectory.points.append(point)
        goal.path_tolerance = [JointTolerance(name=name, position=value)
                               for name, value in path_tolerance]
        return goal

    def send_goal(self, goal, watch):
        """Send; the goal handle once the server answered (accepted or not)."""
        wait_until(lambda: self.action.server_is_ready(), START_TIMEOUT_S,
                   'the action server', watch=watch)
        future = self.action.send_goal_async(goal, feedback_callback=self.feedback.append)
        return wait_until(lambda: future.done() and future.result(), 15.0,
                          'the goal response', watch=watch)

    def result(self, handle, watch):
        """(action status, error_code, error_string) once the goal has ended."""
        future = handle.get_result_async()
        wrapped = wait_until(lambda: future.done() and future.result(), RESULT_TIMEOUT_S,
                             'the goal result', watch=watch)
        return wrapped.status, wrapped.result.error_code, wrapped.result.error_string


@pytest.fixture
def client(ros_env):
    started = ActionClient(int(ros_env['ROS_DOMAIN_ID']))
    try:
        yield started
    finally:
        started.close()


def start(nodes, client, arm: str):
    """(controller, plant, joints) once the controller answers states."""
    if arm == 'anat3':
        controller = nodes.node('controller', 'controller', 'reference:=trajectory',
                                'goal_time:=2.0')
        client.wait_subscribed([controller])
        plant = nodes.node('plant', 'plant', *PLANT)
        joints = JOINTS
    else:
        controller = nodes.node('controller', 'controller', 'reference:=trajectory',
                                'goal_time:=2.0', 'lockstep:=true', config=UR5E)
        client.wait_subscribed([controller])
        plant = nodes.node('plant', 'plant', 'clock:=lockstep', config=UR5E)
        joints = UR5E_JOINTS
    # a second of hold first: the law's start (from the measured effort) has settled, as on
    # an arm whose controller runs before MoveIt sends anything
    wait_until(lambda: len(client.records('state')) >= 100, START_TIMEOUT_S,
               'the controller answering states', watch=[controller, plant])
    return controller, plant, joints


def current(client) -> np.ndarray:
    return np.array(client.records('state')[-1]['q_d'])


def three_points(q0, offsets, duration_s):
    """Three points as MoveIt plans them: the current state at time 0, a via point in
    motion, and the end at rest."""
    q0, offsets = np.asarray(q0), np.asarray(offsets)
    return [(0.0, q0, 0.0 * offsets),
            (duration_s / 2, q0 + offsets, 0.5 * offsets / duration_s),
            (duration_s, q0 + 0.6 * offsets, 0.0 * offsets)]


def after(client, stamp_ns):
    wait_until(lambda: client.records('state')[-1]['stamp'] >= stamp_ns, 20.0,
               f'states up to {stamp_ns} ns')


# not parallel, not even the UR5e's case (lockstep): beside the unit tests its action
# client's goal response took over 15 s (clean-clone run of 2026-12-22)
@pytest.mark.parametrize('arm', ['anat3', 'ur5e'])
def test_follow_joint_trajectory_as_moveit_uses_it(nodes, client, arm):
    controller, plant, joints = start(nodes, client, arm)
    watch = [controller, plant]
    n = len(joints)
    offsets = np.array(OFFSETS[arm])

    # 1. a 3-point goal from the current state succeeds, tracked closely, with feedback
    q0 = current(client)
    started = client.records('state')[-1]['stamp']
    handle = client.send_goal(client.goal(joints, three_points(q0, offsets, MOVE_S[arm]),
                                          client_id='three'), watch)
    assert handle.accepted
    status, code, text = client.result(handle, watch)
    assert (status, code) == (GoalStatus.STATUS_SUCCEEDED,
                              FollowJointTrajectory.Result.SUCCESSFUL), text
    moved = client.states(started)
    rms = np.sqrt(np.mean(moved['error'] ** 2, axis=0))
    worst = np.abs(moved['error']).max(axis=1)
    gaps = np.diff(moved['stamp']) / NS
    print(f'{arm}: RMS |ε| per joint {rms}, largest {worst.max():.3g} rad at '
          f'{(moved["stamp"][np.argmax(worst)] - started) / NS:.2f} s; {len(gaps)} states, '
          f'longest gap {gaps.max():.3f} s')
    assert np.all(rms <= TRACKING_RMS), rms
    if arm == 'anat3':  # real time: 3 s at 20 Hz, 60 feedbacks; 20 leaves the timer of the
        # action (action_monitor_rate) two thirds of its ticks to skip under load
        assert len(client.feedback) >= 20, len(client.feedback)
        last = client.feedback[-1].feedback
        assert list(last.joint_names) == list(joints)
        assert len(last.desired.positions) == len(last.actual.positions) == n

    # 2. a rejected goal (joints it does not control) changes nothing
    # (lockstep: the states received may still lag behind the success)
    before = int(wait_status(client, 'three', 'succeeded', watch)['stamp_ns'])
    handle = client.send_goal(client.goal(('gripper',), [(1.0, (0.1,), (0.0,))],
                                          client_id='bad-joints'), watch)
    assert not handle.accepted
    refused = wait_status(client, 'bad-joints', 'refused', watch)
    assert 'gripper' in refused['reason'], refused
    assert 'goal 0 (bad-joints) refused' in controller.text() or 'bad-joints' in \
        controller.text()
    after(client, before + NS // 2)
    held = client.states(before)
    np.testing.assert_array_equal(held['q_d'], np.broadcast_to(held['q_d'][0],
                                                               held['q_d'].shape))

    # 3. preemption: a second goal ends the first with INVALID_GOAL "preempted"
    q0 = current(client)
    long_s = LONG_S[arm]
    first = client.send_goal(client.goal(joints, [(long_s, q0 + offsets, 0 * offsets)],
                                         client_id='first'), watch)
    start_ns = int(wait_status(client, 'first', 'accepted', watch)['stamp_ns'])
    after(client, start_ns + NS // 2)
    # ~/query_state: the running goal's q_d half-way
    queried = client.query(start_ns + int(long_s / 2 * NS))
    assert queried.success and list(queried.name) == list(joints), queried
    assert np.all(np.abs(np.array(queried.position) - q0) <= np.abs(offsets) + 1e-9)
    assert np.any(np.abs(np.array(queried.position) - q0) > 1e-3)
    second = client.send_goal(client.goal(joints, [(1.0, q0, 0 * offsets)],
                                          client_id='second'), watch)
    status, code, text = client.result(first, watch)
    assert (status, code) == (GoalStatus.STATUS_ABORTED,
                              FollowJointTrajectory.Result.INVALID_GOAL), text
    assert 'preempted' in text
    status, code, text = client.result(second, watch)
    assert status == GoalStatus.STATUS_SUCCEEDED, text
    assert not client.query(client.records('state')[-1]['stamp']).success  # none runs
    # ... and a goal on the topic preempts an action goal the same way
    third = client.send_goal(client.goal(joints, [(long_s, q0 + offsets, 0 * offsets)],
                                         client_id='third'), watch)
    wait_status(client, 'third', 'accepted', watch)
    client.send('topic', joints, [(1.0, q0, 0 * offsets)])
    status, code, text = client.result(third, watch)
    assert (status, code) == (GoalStatus.STATUS_ABORTED,
                              FollowJointTrajectory.Result.INVALID_GOAL), text
    after(client, int(wait_status(client, 'topic', 'succeeded', watch)['stamp_ns']))

    # 4. a cancel mid-goal: CANCELED, and the desired position stays where it was
    q0 = current(client)
    handle = client.send_goal(client.goal(joints, [(long_s, q0 + offsets, 0 * offsets)],
                                          client_id='cancel'), watch)
    after(client, int(wait_status(client, 'cancel', 'accepted', watch)['stamp_ns']) + NS)
    cancel = handle.cancel_goal_async()
    wait_until(cancel.done, 15.0, 'the cancel response', watch=watch)
    status, code, text = client.result(handle, watch)
    assert status == GoalStatus.STATUS_CANCELED, text
    at = int(wait_status(client, 'cancel', 'canceled', watch)['stamp_ns'])
    after(client, at + 2 * NS)
    held = client.states(at + 1)
    np.testing.assert_array_equal(held['q_d'], np.broadcast_to(held['q_d'][0],
                                                               held['q_d'].shape))
    assert not np.allclose(held['q_d'][0], q0 + offsets, atol=1e-3)  # stopped half-way
    settled = held['stamp'] >= at + NS
    drift = np.abs(held['q'][settled] - held['q'][settled][0]).max()
    print(f'{arm}: drift 1-2 s after the cancel {drift:.3g} rad')
    assert drift <= HOLD_TOLERANCE

    # 5. the goal's own path tolerance, violated: PATH_TOLERANCE_VIOLATED, then the arm holds
    q0 = held['q_d'][-1]
    handle = client.send_goal(client.goal(
        joints, [(2.0, q0 + offsets, 0 * offsets)], client_id='tight',
        path_tolerance=[(name, 1e-5) for name in joints]), watch)
    assert handle.accepted
    status, code, text = client.result(handle, watch)
    assert (status, code) == (GoalStatus.STATUS_ABORTED,
                              FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED), text
    at = int(wait_status(client, 'tight', 'aborted', watch)['stamp_ns'])
    after(client, at + 2 * NS)
    held = client.states(at + 1)
    np.testing.assert_array_equal(held['q_d'], np.broadcast_to(held['q_d'][0],
                                                               held['q_d'].shape))
    moved = np.abs(held['q'] - held['q_d'][0]).max()
    print(f'{arm}: largest |q − q_hold| in 2 s after the abort {moved:.3g} rad')
    assert moved <= HOLD_TOLERANCE
    assert not np.isnan(client.states(started)['tau']).any()

    # 6. inactive (deactivated): a goal is rejected
    deactivate = subprocess.run([sys.executable, '-m', 'anat_control.lifecycle', 'deactivate'],
                                env=nodes.env, capture_output=True, text=True, timeout=60)
    assert deactivate.returncode == 0, deactivate.stdout + deactivate.stderr
    handle = client.send_goal(client.goal(joints, [(1.0, q0, 0 * offsets)],
                                          client_id='inactive'), watch)
    assert not handle.accepted
    assert 'not active' in wait_status(client, 'inactive', 'refused', watch)['reason']
    assert controller.stop() == 0, controller.tail()


@pytest.mark.parallel
def test_the_recorder_records_controller_state_and_the_bag_reads_it(nodes):
    """A lockstep run recorded with ~/controller_state: the bag holds the control_msgs type
    (schema and hash of the installed definitions), read_bag decodes it column-wise, and its
    reference, feedback, error and output agree with ~/reference, the states and ~/signals
    of the same bag, which the analysis reads as before."""
    recorded = [*RECORDED_TOPICS, topics.CONTROLLER_STATE_TOPIC]
    bag = nodes.directory / 'bag'
    recorder = nodes.node('recorder', 'recorder', f'output:={bag}',
                          f'topics:=[{",".join(recorded)}]')
    controller = nodes.node('controller', 'controller', 'state_qos:=reliable',
                            'state_timeout_s:=0.0', 'lockstep:=true')
    wait_until(lambda: recorder_listens_to_controller(recorder)
               and f'subscribed {topics.CONTROLLER_STATE_TOPIC} (' in recorder.text(),
               START_TIMEOUT_S, "the recorder's subscriptions", watch=[recorder, controller])
    plant = nodes.node('plant', 'plant', 'clock:=lockstep', 'duration_s:=2.0',
                       'start_subscribers:=2', 'start_clock_subscribers:=1')
    wait_until(lambda: not plant.alive(), START_TIMEOUT_S + 30, 'the plant to finish',
               watch=[recorder, controller])
    assert controller.stop() == 0 and recorder.stop() == 0, controller.tail()
    contents = read_bag(bag)
    assert not contents.warnings, contents.warnings
    state = contents[topics.CONTROLLER_STATE_TOPIC]
    assert state.type_name == 'control_msgs/msg/JointTrajectoryControllerState'
    assert state.bulk_decoded and state.count == contents[topics.SIGNALS_TOPIC].count == 200
    assert np.all(state['speed_scaling_factor'] == 1.0)
    reference = contents[topics.REFERENCE_TOPIC]
    np.testing.assert_array_equal(state['header.stamp_ns'], reference.stamp_ns)
    np.testing.assert_array_equal(state['reference.positions'], reference['position'])
    np.testing.assert_array_equal(state['reference.velocities'], reference['velocity'])
    states = contents[topics.JOINT_STATES_TOPIC]
    rows = np.searchsorted(states.stamp_ns, state['header.stamp_ns'])
    np.testing.assert_array_equal(state['feedback.positions'], by_name(states, 'position')[rows])
    np.testing.assert_allclose(state['error.positions'],
                               state['reference.positions'] - state['feedback.positions'],
                               rtol=0, atol=1e-15)
    trace = trace_from_bag(contents)
    np.testing.assert_array_equal(state['output.effort'], trace.tau)


# --- MoveIt's patterns: a stream of short goals, and a flood of bad ones ----------------------
STREAM_RATE_HZ = 10.0
# 5 s here (50 goals); ANAT_STREAM_S=30 makes it the 30 s run, and
# bench/bench_action_stream.py measures what the action costs per state (docs/ros.md)
STREAM_S = float(os.environ.get('ANAT_STREAM_S', '5'))
HOLD_S = 3.0             # the same run without the action, before the stream
STEP_LIMIT = 0.01        # rad per 10 ms sample (1 rad/s): far above the stream's, a jump is not
EFFORT_LIMITS = np.array([10.0, 25.0, 10.0])  # config/arms/anat3.yaml


def stream_goal(client, t_s, q_now, q0):
    """A short goal from the current desired state towards a slowly moving target (as a
    planner replanning at 10 Hz would send), ending at rest."""
    def target(t):
        return q0 + 0.1 * np.sin(2 * math.pi * t / 5.0 + np.arange(3))
    velocity = (target(t_s + 0.6) - target(t_s)) / 0.6
    return client.goal(JOINTS, [(0.0, q_now, 0 * q_now), (0.3, target(t_s + 0.3), velocity),
                                (0.6, target(t_s + 0.6), 0 * q_now)])


def run_stream(nodes, client, tmp_path, stream_s: float):
    """Hold for HOLD_S, then goals at STREAM_RATE_HZ for ``stream_s``, each preempting the
    last; returns (handles, profile of the processing times (µs), states, stamp of the
    first goal)."""
    profile = tmp_path / 'profile.json'
    controller = nodes.node('controller', 'controller', 'reference:=trajectory',
                            f'profile_output:={profile}')
    client.wait_subscribed([controller])
    plant = nodes.node('plant', 'plant', *PLANT)
    watch = [controller, plant]
    wait_until(lambda: len(client.records('state')) >= HOLD_S * 100, START_TIMEOUT_S + HOLD_S,
               'the hold before the stream', watch=watch)
    held_states = len(client.records('state'))
    q0 = current(client)
    first_stamp = client.records('state')[-1]['stamp']
    handles = []
    start = time.monotonic()
    for k in range(int(stream_s * STREAM_RATE_HZ)):
        wait_until(lambda k=k: time.monotonic() >= start + k / STREAM_RATE_HZ, 5.0,
                   'the next goal time', watch=watch)
        goal = stream_goal(client, k / STREAM_RATE_HZ, current(client), q0)
        handles.append(client.send_goal(goal, watch))
    results = [client.result(handle, watch) for handle in handles]
    assert controller.stop() == 0, controller.tail()
    data = json.loads(profile.read_text())
    processing, cpu = np.array(data['processing_us']), np.array(data['processing_cpu_us'])
    # the callback thread's CPU time beside each wall time (bench_action_stream compares
    # them; a VM's thread clock may run ahead of its monotonic clock by a few µs, so no
    # per-sample order is asserted)
    assert cpu.shape == processing.shape and np.all(np.isfinite(cpu) & (cpu >= 0))
    assert np.median(cpu) <= np.median(processing)
    return handles, results, processing, held_states, first_stamp


def test_a_stream_of_preempting_goals_is_followed_without_a_jump(nodes, client, tmp_path):
    handles, results, processing, held_states, first_stamp = run_stream(
        nodes, client, tmp_path, STREAM_S)
    assert all(handle.accepted for handle in handles)
    statuses = [(status, code) for status, code, _ in results]
    preempted = (GoalStatus.STATUS_ABORTED, FollowJointTrajectory.Result.INVALID_GOAL)
    assert statuses[:-1] == [preempted] * (len(handles) - 1), statuses
    assert all('preempted' in text for _, _, text in results[:-1])
    assert statuses[-1] == (GoalStatus.STATUS_SUCCEEDED, FollowJointTrajectory.Result.SUCCESSFUL)
    run = client.states(first_stamp)
    steps = np.abs(np.diff(run['q_d'], axis=0)).max()
    print(f'stream: {len(handles)} goals, largest |Δq_d| {steps:.3g} rad per sample, largest '
          f'|ε| {np.abs(run["error"]).max():.3g} rad, largest |τ|/limit '
          f'{(np.abs(run["tau"]) / EFFORT_LIMITS).max():.2f}')
    assert steps <= STEP_LIMIT
    assert np.isfinite(run['tau']).all()
    assert np.all(np.abs(run['tau']) < EFFORT_LIMITS)
    hold_p99 = np.percentile(processing[held_states // 2:held_states], 99)
    stream_p99 = np.percentile(processing[held_states:], 99)
    print(f'processing per state: p50 {np.median(processing[:held_states]):.0f} µs holding, '
          f'{np.median(processing[held_states:]):.0f} µs with a goal; p99 {hold_p99:.0f} / '
          f'{stream_p99:.0f} µs ({stream_p99 / hold_p99:.2f}x)')
    # The action's cost per state is a speed figure, printed above; bench_action_stream
    # measures it against the same stream on the topic (docs/ros.md): a bound in a test on
    # a shared machine would measure the machine, not the action.
    assert np.all(np.isfinite(processing)) and processing.size > held_states


MALFORMED = [
    ('unknown joint', lambda q: ((*JOINTS[:2], 'joint9'), [(1.0, q, 0 * q)])),
    ('not finite', lambda q: (JOINTS, [(1.0, (q[0], math.nan, q[2]), 0 * q)])),
    ('not increasing', lambda q: (JOINTS, [(1.0, q, 0 * q), (1.0, q, 0 * q)])),
    ('moving at the end', lambda q: (JOINTS, [(1.0, q, (0.0, 0.5, 0.0))])),
    ('no points', lambda q: (JOINTS, [])),
]


def test_a_flood_of_malformed_goals_does_not_disturb_a_running_goal(nodes, client):
    controller, plant, joints = start(nodes, client, 'anat3')
    watch = [controller, plant]
    q0 = current(client)
    offsets = np.array(OFFSETS['anat3'])
    good = client.send_goal(client.goal(joints, three_points(q0, offsets, 3.0),
                                        client_id='good'), watch)
    assert good.accepted
    start_ns = int(wait_status(client, 'good', 'accepted', watch)['stamp_ns'])
    refused = 0
    for k in range(50):
        what, make = MALFORMED[k % len(MALFORMED)]
        names, points = make(q0)
        handle = client.send_goal(client.goal(names, points, client_id=f'bad-{k}'), watch)
        assert not handle.accepted, what
        refused += 1
    status, code, text = client.result(good, watch)
    assert (status, code) == (GoalStatus.STATUS_SUCCEEDED,
                              FollowJointTrajectory.Result.SUCCESSFUL), text
    wait_until(lambda: len(client.records('status')) and all(
        client.status_of(f'bad-{k}', 'refused') for k in range(50)), 15.0,
        'every refusal on ~/trajectory_status', watch=watch)
    # q_d is the good goal's alone: the follower fed only that goal gives the same samples
    alone = TrajectoryFollower(TrajectorySettings(JOINTS))
    alone.hold(q0, start_ns)
    alone.submit(TrajectoryGoal(JOINTS, three_points(q0, offsets, 3.0)), start_ns)
    run = client.states(start_ns)
    expected = np.array([alone.update(stamp, q).q_d for stamp, q in zip(run['stamp'], run['q'],
                                                                        strict=True)])
    np.testing.assert_allclose(run['q_d'], expected, rtol=0, atol=1e-12)
    print(f'flood: {refused} malformed goals rejected while the good one ran; its q_d is the '
          f'good goal\'s alone ({len(expected)} states)')
    assert controller.stop() == 0, controller.tail()
