"""The process-test harness: node processes over Fast DDS, probes, waits, log lines.

Shared by every test that runs the package's nodes as processes (``test_nodes_process``,
``test_controller_process``, ``test_follow_joint_trajectory_process``, ``test_lifecycle_process``,
``test_tune_process``, ``test_delay_process``, ``test_two_hosts``; the ``nodes`` fixture of
``conftest.py`` is :class:`Nodes`).

Every test runs its processes in a ROS domain of its own (fixture ``ros_env``), waits on
conditions (a log line, a message seen by a probe process, a process exit) with timeouts,
never on a fixed sleep, and stops every process it started in the ``nodes`` fixture's
``finally`` (SIGINT, then SIGKILL; ``fastdds shm clean`` when something was SIGKILLed).
Helper processes (a subscriber probe, a JointState publisher, a parameter client) are small
rclpy scripts written into ``tmp_path``. Node output (rclpy logs go to stderr) goes to
``tmp_path/<name>.log``; log lines are matched by text and by their wall-clock stamp.
"""
from __future__ import annotations

import json
from pathlib import Path
import re
import signal
import sys
import time

import numpy as np
import pytest

from anat_control.tools.processes import (  # noqa: F401  (re-exported for the tests)
    LogFile,
    Process,
    Processes,
    ProcessTimeoutError,
    clean_shared_memory,
)

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config' / 'anat.yaml'
JOINTS = ['joint1', 'joint2', 'joint3']
RATE_HZ = 100.0
PERIOD_NS = 10_000_000
CONTROLLER_TOPICS = ('/effort_controller/commands', '/anat_controller/reference',
                     '/anat_controller/signals')
ALL_TOPICS = ('/joint_states', '/clock', *CONTROLLER_TOPICS)
# Process start (1-2 s: rclpy import, numba caches) plus discovery (0.3-3 s), on a shared
# 2-core machine that other jobs load too.
START_TIMEOUT_S = 30.0
EXACT = 1e-9  # rad (or N·m): "the same trajectory", as the lockstep design promises

# --- helper scripts (run as separate processes) ------------------------------------------
PROBE_SCRIPT = r'''
"""probe OUT TOPIC:TYPE...: one JSON line per message received (and one when matched)."""
import json
import sys
import time

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

TYPES = {'JointState': JointState, 'Float64MultiArray': Float64MultiArray,
         'DiagnosticArray': DiagnosticArray}


def main():
    out = open(sys.argv[1], 'w', buffering=1)

    def write(**record):
        out.write(json.dumps(record) + '\n')

    rclpy.init()
    node = rclpy.create_node('probe')
    subscriptions = {}
    for spec in sys.argv[2:]:
        topic, type_name = spec.split(':')

        def callback(msg, topic=topic):
            record = {'topic': topic, 't': time.time()}
            if isinstance(msg, JointState):
                record.update(
                    stamp=msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                    name=list(msg.name), position=list(msg.position),
                    velocity=list(msg.velocity), effort=list(msg.effort))
            elif isinstance(msg, DiagnosticArray):
                record['status'] = [
                    {'name': s.name, 'level': s.level[0] if isinstance(s.level, bytes)
                     else int(s.level), 'message': s.message, 'hardware_id': s.hardware_id,
                     'values': {v.key: v.value for v in s.values}} for s in msg.status]
            else:
                record['data'] = list(msg.data)
            write(**record)

        subscriptions[topic] = node.create_subscription(
            TYPES[type_name], topic, callback,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    matched = set()
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            for topic, subscription in subscriptions.items():
                if topic not in matched and subscription.get_publisher_count() > 0:
                    matched.add(topic)
                    write(matched=topic, t=time.time())
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        out.close()


main()
'''

PUBLISH_SCRIPT = r'''
"""publish MESSAGES.json: JointStates on /joint_states once the controller matched."""
import json
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState


def main():
    with open(sys.argv[1]) as handle:
        messages = json.load(handle)
    rclpy.init()
    node = rclpy.create_node('state_source')
    publisher = node.create_publisher(JointState, '/joint_states', QoSProfile(depth=1000))
    try:
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print('no subscriber on /joint_states', flush=True)
                return 3
            rclpy.spin_once(node, timeout_sec=0.05)
        for m in messages:
            msg = JointState(name=m['name'], position=m['position'], velocity=m['velocity'])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(m['stamp'], 1_000_000_000)
            publisher.publish(msg)
            time.sleep(0.01)  # pacing (100 Hz, as a driver), not synchronisation
        acked = publisher.wait_for_all_acked(Duration(seconds=10))
        print(f'done {len(messages)} acked={acked}', flush=True)
        return 0 if acked else 4
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


sys.exit(main())
'''

PARAM_SCRIPT = r'''
"""params '[[name, value], ...]' '[names]': SetParameters one by one, then GetParameters."""
import json
import sys

import rclpy
from rclpy.parameter import Parameter, parameter_value_to_python
from rcl_interfaces.srv import GetParameters, SetParameters


def call(node, client, request):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=15.0)
    if future.result() is None:
        raise SystemExit(f'no answer from {client.srv_name}')
    return future.result()


def main():
    changes, names = json.loads(sys.argv[1]), json.loads(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('param_client')
    try:
        setter = node.create_client(SetParameters, '/anat_controller/set_parameters')
        getter = node.create_client(GetParameters, '/anat_controller/get_parameters')
        for client in (setter, getter):
            if not client.wait_for_service(timeout_sec=30.0):
                raise SystemExit(f'no service {client.srv_name}')
        for name, value in changes:
            request = SetParameters.Request(
                parameters=[Parameter(name, value=value).to_parameter_msg()])
            result = call(node, setter, request).results[0]
            print(json.dumps({'set': name, 'value': value, 'successful': result.successful,
                              'reason': result.reason}), flush=True)
        values = call(node, getter, GetParameters.Request(names=names)).values
        print(json.dumps({'get': {n: parameter_value_to_python(v)
                                  for n, v in zip(names, values)}}), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


main()
'''


# --- processes -------------------------------------------------------------------------
Proc = Process  # one process of a test (anat_control.tools.processes), in a session of its own


class Probe:
    """A probe process: subscribes TOPIC:TYPE pairs and writes every message as JSON."""

    def __init__(self, proc: Proc, out: Path):
        self.proc = proc
        self.out = out
        self._records: list[dict] = []
        self._offset = 0

    def records(self) -> list[dict]:
        if self.out.exists():
            with open(self.out, 'rb') as handle:
                handle.seek(self._offset)
                data = handle.read()
            complete = data[:data.rfind(b'\n') + 1]
            self._offset += len(complete)
            self._records += [json.loads(line) for line in complete.splitlines()]
        return self._records

    def messages(self, topic: str, since: float = 0.0) -> list[dict]:
        return [r for r in self.records() if r.get('topic') == topic and r['t'] >= since]

    def matched(self, topic: str) -> bool:
        return any(r.get('matched') == topic for r in self.records())


def node_args(module: str, *params: str, config: Path = CONFIG) -> list[str]:
    """``python -m anat_control.nodes.<module>`` with config/anat.yaml (or ``config``) and
    ``-p`` params. The controller is started with ``autostart:=true`` (a managed node
    otherwise waits for its lifecycle services), unless ``params`` set it."""
    args = [sys.executable, '-m', f'anat_control.nodes.{module}', '--ros-args',
            '--params-file', str(config)]
    if module == 'controller':
        params = ('autostart:=true', *params)
    for param in params:
        args += ['-p', param]
    return args


class Nodes(Processes):
    """Starts the test's processes (logs in ``directory``, run from the repository's root);
    :meth:`close` stops all of them (the ``nodes`` fixture's finally)."""

    def __init__(self, env: dict, directory: Path):
        super().__init__(env, directory, cwd=ROOT)

    def node(self, name: str, module: str, *params: str, config: Path = CONFIG) -> Proc:
        """A node of the package (:func:`node_args`)."""
        return self.start(name, node_args(module, *params, config=config))

    def script(self, name: str, text: str, *args: str) -> Proc:
        path = self.directory / f'{name}.py'
        path.write_text(text)
        return self.start(name, [sys.executable, str(path), *args])

    def probe(self, name: str, *topics: str) -> Probe:
        out = self.directory / f'{name}.jsonl'
        return Probe(self.script(name, PROBE_SCRIPT, str(out), *topics), out)


def wait_until(condition, timeout_s: float, what: str, watch=()):
    """Poll ``condition`` until it returns something true; fail (with logs) on timeout or
    when a process in ``watch`` exits."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        dead = [p for p in watch if not p.alive()]
        if dead:
            pytest.fail(f'waiting for {what}: {", ".join(p.name for p in dead)} exited '
                        f'(code {[p.popen.returncode for p in dead]})\n'
                        + '\n'.join(p.tail() for p in watch))
        if time.monotonic() > deadline:
            pytest.fail(f'waiting for {what}: not within {timeout_s:g} s\n'
                        + '\n'.join(p.tail() for p in watch))
        time.sleep(0.02)


def hold(duration_s: float, watch) -> None:
    """Let a run go on for ``duration_s`` (the experiment's length, not a synchronisation),
    failing at once if one of ``watch`` dies."""
    end = time.monotonic() + duration_s
    while time.monotonic() < end:
        dead = [p for p in watch if not p.alive()]
        if dead:
            pytest.fail(f'{dead[0].name} exited during the run\n{dead[0].tail()}')
        time.sleep(0.05)


def stall(proc: Proc, duration_s: float, watch) -> None:
    """Freeze ``proc`` (SIGSTOP) for ``duration_s``, as a disk stall or a VM pause would."""
    proc.send(signal.SIGSTOP)
    try:
        hold(duration_s, watch=watch)
    finally:
        proc.send(signal.SIGCONT)


def count_in_log(proc: Proc, pattern: str) -> int:
    found = re.findall(pattern, proc.text())
    assert len(found) == 1, f'{pattern!r} in {proc.log_path}: {found}\n{proc.tail()}'
    return int(found[0])


def refused_only_superseded(controller: Proc) -> bool:
    """Whether the controller's closing line says it refused no state but superseded or stale
    ones: in real time two states waiting at once are the normal case after a hiccup of either
    process (only the newer is answered), and a stall of this VM beyond max_state_age_s
    (0.1 s) makes the states queued meanwhile stale. A malformed or non-finite refusal fails."""
    found = re.findall(r'answered \d+ states, refused (\d+)(?: \(([^)]*)\))?', controller.text())
    assert len(found) == 1, controller.tail()
    count, reasons = found[0]
    return int(count) == 0 or all(part.startswith(('superseded ', 'stale '))
                                  for part in reasons.split(', '))


def recorder_listens_to_controller(recorder: Proc) -> bool:
    return all(f'subscribed {topic} (' in recorder.text() for topic in CONTROLLER_TOPICS)


def by_name(topic_data, field: str, names=JOINTS) -> np.ndarray:
    recorded = topic_data.joint_names
    assert recorded is not None, f'{topic_data.topic}: joint names change between messages'
    return topic_data[field][:, [recorded.index(n) for n in names]]


def sample_index(stamps_ns: np.ndarray) -> np.ndarray:
    assert np.all(stamps_ns % PERIOD_NS == 0), 'lockstep stamps are multiples of the period'
    return (stamps_ns // PERIOD_NS).astype(int)


def probed_lockstep_states(probe, joints, count: int):
    """The probe's joint states of a lockstep run, once at least ``count`` came: every one
    named ``joints`` in order, one per sample from 0 on. Returns (k, position, effort)."""
    wait_until(lambda: len(probe.messages('/joint_states')) >= count, 10.0, 'every state',
               watch=[probe.proc])
    states = probe.messages('/joint_states')
    assert all(m['name'] == joints for m in states)
    k = sample_index(np.array([m['stamp'] for m in states]))
    np.testing.assert_array_equal(k, np.arange(k.size))
    return (k, np.array([m['position'] for m in states]),
            np.array([m['effort'] for m in states]))


def bringup_log(out: Path, node: str) -> LogFile:
    return LogFile(node, out / 'logs' / f'{node}.log')


def bringup(nodes: Nodes, out: Path, *options: str, timeout_s: float = 150.0) -> Proc:
    proc = nodes.start('bringup', [sys.executable, '-m', 'anat_control.bringup',
                                   '--out', str(out), *options])
    code = proc.wait_exit(timeout_s)
    assert code == 0, proc.tail(60)
    return proc


# disturbance), timer jitter and skipped periods (the rclpy wall timer reaches ~97 Hz, so
# some samples are 20 ms apart, and the law takes h from the stamps), and VM pauses of
# 20-300 ms during which the plant integrates one held torque (by estimate, one 0.3 s
# pause can add ~1e-3 rad to a 5 s RMS). Eight 10 s runs on this machine gave 0.3-4.3 ×
# the offline RMS, worst 1.4e-3 rad (joint3, offline 5.8e-4): 40 % of its bound. The bound
# stays ≤ 3.3e-3 rad (0.19°), ~100 × below the 0.3-0.5 rad reference amplitudes, so a
# broken loop (wrong joint mapping, sign or timing: errors of 0.1 rad and more) fails it.
RT_RMS_FACTOR, RT_RMS_SLACK = 4.0, 1e-3
