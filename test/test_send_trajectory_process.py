"""The trajectory client and the recorded settings over DDS, every part a process of its own.

* plant + controller (``reference: trajectory``) + three clients at once: a pose goal
  succeeds (exit 0), a pose outside the joint limits and a goal for a joint the controller
  does not control are refused (exit 1, the controller's reason printed); each client gets
  the outcome of its own goal.
* bringup (plant, controller, recorder, then analyze) while a parameter client changes a
  gain half-way: analyze reports the changed gain, with its time, from the bag.

Every wait is on a condition (a process exit, a message) with a timeout, never a fixed sleep.
"""
from __future__ import annotations

import json
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from anat_control.bag.reader import read_bag
from anat_control.tools.processes import clean_shared_memory, stop
from anat_control.topics import SIGNALS_TOPIC

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / 'config' / 'arms' / 'anat3.yaml'
JOINTS = ['joint1', 'joint2', 'joint3']
# process start (1-2 s, numba caches) + discovery (0.3-3 s) + the move, on a loaded machine
CLIENT_TIMEOUT_S = 40.0

PARAM_SCRIPT = r'''
"""Once the plant has run for 2 s of state stamps, set lambda1 on the controller."""
import json
import sys

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

name, value = sys.argv[1], json.loads(sys.argv[2])
rclpy.init()
node = rclpy.create_node('gain_changer')
stamps = []
node.create_subscription(
    JointState, '/joint_states',
    lambda m: stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), 10)
while rclpy.ok() and not (stamps and stamps[-1] - stamps[0] >= 2.0):
    rclpy.spin_once(node, timeout_sec=0.05)
client = node.create_client(SetParameters, '/anat_controller/set_parameters')
if not client.wait_for_service(timeout_sec=30.0):
    sys.exit('no parameter service')
future = client.call_async(SetParameters.Request(
    parameters=[Parameter(name, value=value).to_parameter_msg()]))
rclpy.spin_until_future_complete(node, future, timeout_sec=15.0)
result = future.result().results[0]
print(json.dumps({'successful': result.successful, 'reason': result.reason,
                  'after_s': stamps[-1] - stamps[0], 'stamp_s': stamps[-1]}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


def start(args, env, log: Path) -> subprocess.Popen:
    with open(log, 'w') as handle:
        return subprocess.Popen(args, stdout=handle, stderr=subprocess.STDOUT, env=env,
                                cwd=ROOT, start_new_session=True)


def node(module: str, env, log: Path, *params: str) -> subprocess.Popen:
    args = [sys.executable, '-m', f'anat_control.nodes.{module}', '--ros-args',
            '--params-file', str(CONFIG)]
    if module == 'controller':  # a managed node: activated at start here
        params = ('autostart:=true', *params)
    for param in params:
        args += ['-p', param]
    return start(args, env, log)


def client(env, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'anat_control.send_trajectory', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, cwd=ROOT)


def finish(process: subprocess.Popen) -> tuple[int, str]:
    try:
        output, _ = process.communicate(timeout=CLIENT_TIMEOUT_S + 10)
    except subprocess.TimeoutExpired:
        process.kill()
        output, _ = process.communicate()
        raise AssertionError(f'client did not exit: {output}') from None
    return process.returncode, output


def wait_for_text(log: Path, text: str, timeout_s: float, processes=()) -> None:
    """Until ``text`` appears in ``log`` (polled), or fail with the log's tail."""
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text(errors='replace'):
        if time.monotonic() > deadline or any(p.poll() is not None for p in processes):
            raise AssertionError(f'no {text!r} in {log}:\n' + log.read_text()[-3000:])
        time.sleep(0.05)


def wait_for_text_count(log: Path, text: str, count: int, timeout_s: float, processes=()):
    """Until ``text`` appears ``count`` times in ``log``."""
    deadline = time.monotonic() + timeout_s
    while log.read_text(errors='replace').count(text) < count:
        if time.monotonic() > deadline or any(p.poll() is not None for p in processes):
            raise AssertionError(f'fewer than {count} {text!r} in {log}:\n'
                                 + log.read_text()[-3000:])
        time.sleep(0.05)


def stop_all(processes, env) -> None:
    codes = [stop(p, signal.SIGINT) for p in reversed(processes)]
    if any(code == -signal.SIGKILL for code in codes):
        clean_shared_memory(env)


def test_goals_over_dds_succeed_or_are_refused_with_the_reason(ros_env, tmp_path):
    # Three clients start at once beside the two nodes on 2 cores: the timeouts are 2 s here
    # (not 0.5 s), so that a VM stall while they import rclpy is not taken for a lost driver
    # and does not abort the goal; the timeouts have their own tests.
    processes = [
        node('controller', ros_env, tmp_path / 'controller.log', 'reference:=trajectory',
             'position_min:=[-2.0, -2.0, -2.0]', 'position_max:=[2.0, 2.0, 2.0]',
             'goal_tolerance:=[0.02, 0.02, 0.02]', 'goal_time:=5.0', 'state_timeout_s:=2.0'),
        node('plant', ros_env, tmp_path / 'plant.log', 'command_timeout_s:=2.0')]
    try:
        # A goal before the first state is refused (no desired state to start from yet).
        wait_for_text(tmp_path / 'controller.log', 'law started', 30.0, processes)
        timeout = ['--timeout', str(CLIENT_TIMEOUT_S)]
        # joint names from the controller's latched settings
        to_pose = client(ros_env, '--pose', '0.3', '-0.2', '0.25', '--time', '1.5', *timeout)
        outside = client(ros_env, '--pose', '2.5', '0.0', '0.0', '--time', '1.0',
                         '--joints', *JOINTS, *timeout)
        unknown = client(ros_env, '--pose', '0.1', '--time', '1.0', '--joints', 'gripper',
                         *timeout)
        code, output = finish(to_pose)
        assert code == 0, output
        assert 'succeeded' in output
        waypoints = tmp_path / 'back.yaml'  # then back through two waypoints, from a file
        waypoints.write_text(
            'joint_names: [joint3, joint1, joint2]\npoints:\n'
            '  - {time_from_start: 0.8, positions: [0.1, 0.2, -0.1], '
            'velocities: [-0.1, -0.1, 0.1]}\n'
            '  - {time_from_start: 1.6, positions: [0.0, 0.1, 0.0], '
            'velocities: [0.0, 0.0, 0.0]}\n')
        played = client(ros_env, '--file', str(waypoints), *timeout)
        code, output = finish(outside)
        assert code == 1, output
        assert 'refused' in output and 'joint1' in output and '2.5' in output
        assert 'succeeded' not in output  # not the pose goal's outcome
        code, output = finish(unknown)
        assert code == 1, output
        assert 'refused' in output and 'gripper' in output
        code, output = finish(played)
        assert code == 0, output
        assert 'succeeded' in output
        # the old way, on the topic
        code, output = finish(client(ros_env, '--topic', '--pose', '0.2', '0.1', '0.0',
                                     '--time', '1.0', *timeout))
        assert code == 0 and 'succeeded' in output and 'result:' not in output, output
        # Ctrl-C during an action goal cancels it: the arm holds, exit 130
        log = tmp_path / 'controller.log'
        accepted_before = log.read_text().count(' accepted: ')
        long = client(ros_env, '--pose', '0.5', '-0.3', '0.3', '--time', '20', *timeout)
        wait_for_text_count(log, ' accepted: ', accepted_before + 1, 30.0, [long])
        long.send_signal(signal.SIGINT)
        code, output = finish(long)
        assert code == 130 and 'canceled' in output, output
        wait_for_text(log, 'canceled: holding the desired position', 10.0, processes)
    finally:
        stop_all(processes, ros_env)
    assert all(p.returncode in (0, -signal.SIGINT) for p in processes), \
        (tmp_path / 'controller.log').read_text()[-3000:]


def test_analyze_reports_a_gain_changed_at_run_time_from_the_bag(ros_env, tmp_path):
    out = tmp_path / 'run'
    bringup = start([sys.executable, '-m', 'anat_control.bringup', '--duration', '6',
                     '--no-figures', '--out', str(out)], ros_env, tmp_path / 'bringup.log')
    script = tmp_path / 'gain_changer.py'
    script.write_text(PARAM_SCRIPT)
    changer = subprocess.Popen([sys.executable, str(script), 'lambda1', '6.5'],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env=ros_env, cwd=ROOT)
    try:
        output, _ = changer.communicate(timeout=60)
        assert changer.returncode == 0, output
        result = json.loads(output.strip().splitlines()[-1])
        assert result['successful'], result
        assert bringup.wait(60) == 0, (tmp_path / 'bringup.log').read_text()[-3000:]
    finally:
        stop_all([bringup, changer], ros_env)
    log = (tmp_path / 'bringup.log').read_text()
    assert 'changed during the run at t = ' in log and 'law.lambda1 5 -> 6.5' in log, log[-3000:]
    data = json.loads((out / 'analysis' / 'metrics.json').read_text())
    assert data['settings_source'] == 'bag'
    assert data['settings_changed_during_run'] is True
    assert data['ntsosm']['settings']['gains']['lambda1'] == [6.5] * 3
    history = data['settings_history']
    first, *_, changed = history
    assert first['gains']['lambda1'] == [5.0] * 3 and first['time_s'] < 1.0
    assert changed['changes']['law.lambda1'] == [[5.0] * 3, [6.5] * 3]
    # The metrics' t counts from the first answered state, which comes after the plant's first
    # state by discovery time (0.2-1.5 s): the change is placed after the state stamp the
    # changer had seen before its request (less the answers the recorder had not yet
    # received), within the run (6 s).
    answers = read_bag(out / 'bag', topics=[SIGNALS_TOPIC])[SIGNALS_TOPIC]
    requested_at = result['stamp_s'] - int(answers.stamp_ns[0]) * 1e-9
    assert requested_at - 0.5 < changed['time_s'] < 6.0, (changed['time_s'], requested_at)
