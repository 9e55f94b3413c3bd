"""What the FollowJointTrajectory action costs the control loop: MoveIt's 10 Hz goal stream.

Run by hand: ``python bench/bench_action_stream.py [--quick] [--rounds N] [--stream-s S]
[--out bench/results/action_stream.json]``.

Issue 13 asks that the action not slow the control loop: the per-state processing p99 of a
stream of goals that preempt each other at 10 Hz (as ``moveit_simple_controller_manager``
sends them when a planner replans) within 1.2x of *the same run without the action*. That
run is the same stream of goals sent on ``~/joint_trajectory`` (the topic interface the
controller had before the action): the same trajectories, preemptions and spline
evaluations per state, only the way in differs. Each run is ANAT-3 in real time at 100 Hz
(plant and controller as processes over DDS, the standing arm of the process tests): a hold
of ``HOLD_S``, then the stream; the controller's ``profile_output`` gives its time per state,
state in → command published. The two ways in alternate in the same rounds (action, topic,
action, topic, ...), so a change of the machine's load falls on both.

Figures (µs): p50/p99 of the processing per state during the stream, by way in, and during
the hold before it, each in wall time (what the loop sees: the time the callback's thread
waited for one of the two cores counts) and in the thread's CPU time (the callback's own
work); ``ratio.action_over_topic.wall.p99`` is the issue's figure (target ≤ 1.2), the CPU
ratio says whether the callback itself does more; and the ratio the stream test prints
(stream with the action over the hold), which also counts what following a trajectory
costs compared with holding.

The machine may be a shared, noisy 2-core VM: the ratios compare samples taken side by side
in one run; the result records the load average.
"""
from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import sys
import tempfile
import threading
import time

from bench_ros import REPO, STOP_TIMEOUT_S, figure, node_command, read_profile, ros_environment
from common import format_table, machine_info, run_result, write_json
import numpy as np

from anat_control import topics
from anat_control.tools.processes import Processes

ROOT = Path(__file__).resolve().parent
DEFAULT_OUT = ROOT / 'results' / 'action_stream.json'
JOINTS = ('joint1', 'joint2', 'joint3')
# The standing arm of the process tests (test/support/controller_client.py): no eq. (31)
# disturbance, the pose of issue 13's runs.
PLANT = ('clock:=realtime', 'initial_positions:=[0.6,-0.4,0.5]', 'disturbance_scale:=0.0')
RATE_HZ = 100.0
STREAM_RATE_HZ = 10.0
HOLD_S = 3.0
WAYS = ('action', 'topic')
PARTS = ('stream', 'hold')
# the profile's two times per state: wall (what the loop sees, preemption included) and the
# callback thread's CPU time (its own work only)
CLOCKS = {'wall': 'processing_us', 'cpu': 'processing_cpu_us'}
RATIO_TARGET = 1.2  # issue 13: p99 with the action within 1.2x of the same run without it
FULL = {'rounds': 3, 'stream_s': 20.0}
QUICK = {'rounds': 1, 'stream_s': 3.0}
NS = 1_000_000_000
TABLE = {'columns': (('median', 10), ('p99', 10), ('n', 7)), 'name_width': 42,
         'unit_width': 6, 'target_width': 14}


class StreamClient:
    """The planner's side in this process: an rclpy node that sends the stream's goals on
    the action or on the topic, and follows the controller's desired state (``~/reference``)
    to start each goal there, as MoveIt starts a plan at the current state."""

    def __init__(self, domain_id: int):
        from control_msgs.action import FollowJointTrajectory
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('bench_stream_client', context=self.context)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self._lock = threading.Lock()
        self.desired: list[float] | None = None
        self.references = 0
        self.node.create_subscription(JointState, topics.REFERENCE_TOPIC, self._on_reference,
                                      reliable)
        self.topic = self.node.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY_TOPIC,
                                                reliable)
        self.action = ActionClient(self.node, FollowJointTrajectory,
                                   f'/{topics.CONTROLLER_NODE}/follow_joint_trajectory')
        self._goal_type = FollowJointTrajectory.Goal
        self._message_type = JointTrajectory
        self.accepted = 0
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._running and self.context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def _on_reference(self, msg):
        with self._lock:
            self.desired = list(msg.position)
            self.references += 1

    def reset(self) -> None:
        """Before a run: forget the last controller's desired state and count afresh."""
        with self._lock:
            self.desired, self.references = None, 0

    def current(self) -> np.ndarray | None:
        with self._lock:
            return None if self.desired is None else np.array(self.desired)

    def ready(self) -> bool:
        return (self.topic.get_subscription_count() > 0 and self.action.server_is_ready()
                and self.current() is not None)

    def trajectory(self, points):
        from trajectory_msgs.msg import JointTrajectoryPoint
        msg = self._message_type()
        msg.joint_names = list(JOINTS)
        for t, positions, velocities in points:
            point = JointTrajectoryPoint(positions=[float(v) for v in positions],
                                         velocities=[float(v) for v in velocities])
            point.time_from_start.sec = int(math.floor(t))
            point.time_from_start.nanosec = int(round((t - math.floor(t)) * NS))
            msg.points.append(point)
        return msg

    def send(self, way: str, points) -> None:
        trajectory = self.trajectory(points)
        if way == 'topic':
            self.topic.publish(trajectory)
            return
        future = self.action.send_goal_async(self._goal_type(trajectory=trajectory))
        future.add_done_callback(self._on_goal_response)

    def _on_goal_response(self, future):
        if future.result() is not None and future.result().accepted:
            with self._lock:
                self.accepted += 1

    def close(self):
        self._running = False
        self._thread.join(5.0)
        self._executor.shutdown()
        self.action.destroy()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def stream_points(t_s: float, q_now: np.ndarray, q0: np.ndarray):
    """One goal of the stream (as the stream test's): from the current desired state towards
    a slowly moving target, ending at rest 0.6 s later."""
    def target(t):
        return q0 + 0.1 * np.sin(2 * math.pi * t / 5.0 + np.arange(3))
    velocity = (target(t_s + 0.6) - target(t_s)) / 0.6
    return [(0.0, q_now, 0 * q_now), (0.3, target(t_s + 0.3), velocity),
            (0.6, target(t_s + 0.6), 0 * q_now)]


def wait_for(condition, timeout_s: float, what: str, procs=()) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        dead = [p.name for p in procs if not p.alive()]
        if dead or time.monotonic() > deadline:
            raise RuntimeError(f'waiting for {what}: ' + (f'{dead} exited' if dead else
                                                          f'not within {timeout_s:g} s'))
        time.sleep(0.02)


def run_once(way: str, tag: str, stream_s: float, client: StreamClient, procs: Processes,
             work: Path) -> dict:
    """A hold, then the stream on ``way``; the controller's processing times, split."""
    profile = work / f'{tag}.json'
    client.reset()
    controller = procs.start(f'{tag}_controller', node_command(
        'controller', 'reference:=trajectory', f'profile_output:={profile}'))
    plant = procs.start(f'{tag}_plant', node_command('plant', *PLANT))
    nodes = (controller, plant)
    try:
        wait_for(client.ready, 60.0, 'the controller (topic, action, ~/reference)', nodes)
        wait_for(lambda: client.references >= HOLD_S * RATE_HZ, HOLD_S + 30, 'the hold',
                 nodes)
        accepted_before = client.accepted
        # the states answered before the first goal: every answer's ~/reference came here
        # (reliable), one per profile sample, in order
        held = client.references
        q0 = client.current()
        start = time.monotonic()
        goals = int(stream_s * STREAM_RATE_HZ)
        for k in range(goals):
            while time.monotonic() < start + k / STREAM_RATE_HZ:
                time.sleep(0.002)
            client.send(way, stream_points(k / STREAM_RATE_HZ, client.current(), q0))
        time.sleep(0.7)  # the last goal's 0.6 s, so the stream ends as it would
        if way == 'action':
            wait_for(lambda: client.accepted - accepted_before >= goals, 10.0,
                     'every goal accepted', nodes)
    finally:
        plant.stop(timeout_s=STOP_TIMEOUT_S)
        controller.stop(timeout_s=STOP_TIMEOUT_S)
    data = read_profile(profile)
    # the profile's samples are the answered states in order: the hold's, then the
    # stream's (and the last goal's end); the hold's second half (warmed up)
    run = {'way': way, 'answered': data['answered'], 'refused': data['refused'],
           'goals': goals}
    for clock, key in CLOCKS.items():
        processing = np.array(data[key])
        run[('hold', clock)], run[('stream', clock)] = processing[held // 2:held], \
            processing[held:]
    return run


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='one short round (a smoke run)')
    parser.add_argument('--rounds', type=int, help='rounds of (action, topic) runs')
    parser.add_argument('--stream-s', type=float, help='length of each stream (s)')
    parser.add_argument('--out', type=Path, default=DEFAULT_OUT,
                        help=f'JSON output (default {DEFAULT_OUT.relative_to(REPO)})')
    parser.add_argument('--keep', action='store_true', help='keep the logs')
    args = parser.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.rounds:
        cfg['rounds'] = args.rounds
    if args.stream_s:
        cfg['stream_s'] = args.stream_s
    started = time.perf_counter()
    load_before = os.getloadavg()
    work = Path(tempfile.mkdtemp(prefix='anat_bench_action_'))
    (work / 'logs').mkdir()
    env = ros_environment(work)
    procs = Processes(env, work / 'logs', cwd=REPO)
    client = StreamClient(int(env['ROS_DOMAIN_ID']))
    samples = {(way, part, clock): [] for way in WAYS for part in PARTS for clock in CLOCKS}
    runs = []
    try:
        print(f'work directory {work}, ROS_DOMAIN_ID {env["ROS_DOMAIN_ID"]}', flush=True)
        for round_index in range(cfg['rounds']):
            for way in WAYS:
                run = run_once(way, f'{way}_{round_index}', cfg['stream_s'], client, procs,
                               work)
                for key in samples:
                    if key[0] == way:
                        samples[key].extend(run[key[1:]].tolist())
                p99 = {f'{part}_{clock}_p99_us': float(np.percentile(run[(part, clock)], 99))
                       for part in PARTS for clock in CLOCKS}
                runs.append({'way': way, 'round': round_index, 'goals': run['goals'],
                             'answered': run['answered'], 'refused': run['refused'], **p99})
                print(f'  round {round_index} {way:>6}: {run["goals"]} goals, p99 wall '
                      f'{p99["stream_wall_p99_us"]:.0f} µs streaming, '
                      f'{p99["hold_wall_p99_us"]:.0f} µs holding; p99 CPU '
                      f'{p99["stream_cpu_p99_us"]:.0f} / {p99["hold_cpu_p99_us"]:.0f} µs',
                      flush=True)
    finally:
        client.close()
        procs.close(timeout_s=5.0)
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)

    figures = {}
    for (way, part, clock), values in samples.items():
        figures[f'processing_us.{clock}.{way}.{part}'] = figure(
            values, 'us', role='comparison', way=way, part=part, clock=clock)

    def stat(way, part, clock, name='p99'):
        return figures[f'processing_us.{clock}.{way}.{part}'][name]

    figures['ratio.action_over_topic.wall.p99'] = figure(
        [stat('action', 'stream', 'wall') / stat('topic', 'stream', 'wall')], 'x',
        RATIO_TARGET, 'median',
        how='wall p99 per state, stream on the action / the same stream on the topic')
    figures['ratio.action_over_topic.cpu.p99'] = figure(
        [stat('action', 'stream', 'cpu') / stat('topic', 'stream', 'cpu')], 'x',
        role='comparison', how='the same with the callback thread\'s CPU time')
    for clock in CLOCKS:
        figures[f'ratio.action_over_topic.{clock}.p50'] = figure(
            [stat('action', 'stream', clock, 'median')
             / stat('topic', 'stream', clock, 'median')], 'x', role='comparison')
    figures['ratio.action_stream_over_hold.wall.p99'] = figure(
        [stat('action', 'stream', 'wall') / stat('action', 'hold', 'wall')], 'x',
        role='comparison',
        how='as test_follow_joint_trajectory_process prints: the stream (action) / the hold')
    result = run_result('action_stream', quick=args.quick, config=cfg,
                        machine=machine_info(), load_before=load_before, started=started,
                        checks={'runs': runs}, figures=figures)
    write_json(args.out, result)
    print(f'\nload {load_before[0]:.2f} -> {os.getloadavg()[0]:.2f}')
    print(format_table(figures, **TABLE))
    print(f'\n{"all targets met" if result["all_pass"] else "SOME TARGETS MISSED"}; '
          f'{result["wall_s"]:.1f} s; wrote {args.out}' + (f'; kept {work}' if args.keep
                                                           else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
