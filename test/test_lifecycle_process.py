"""The managed controller and /diagnostics over DDS, every part a process of its own.

The controller started without ``autostart`` (as bringup and a ros2_control user start it),
the plant in real time, a probe on the commands, the reference and ``/diagnostics``, and
the lifecycle client (``python -m anat_control.lifecycle`` for configure, then its
:class:`~anat_control.nodes.lifecycle_client.LifecycleClient` on a node of the test's own) taking
the controller through configure, activate, deactivate, activate, cleanup and shutdown,
each step checked in what the processes publish: no command unless active, one zero
command at a deactivation, a restart holding the measured pose, and the diagnostics of both
nodes saying each state.
Waits are on conditions with timeouts; the 1 s windows of silence are the experiment's.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from support.processes import START_TIMEOUT_S, Nodes, hold, wait_until

from anat_control import topics
from anat_control.nodes.lifecycle_client import LifecycleClient, LifecycleError
from anat_control.paths import config_file

pytestmark = pytest.mark.dds

COMMANDS = topics.EFFORT_COMMANDS_TOPIC
REFERENCE = topics.REFERENCE_TOPIC
STATES = topics.JOINT_STATES_TOPIC
DIAGNOSTICS = topics.DIAGNOSTICS_TOPIC
WARN, ERROR = 1, 2


def lifecycle(nodes: Nodes, *transitions: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'anat_control.lifecycle', *transitions,
                           '--timeout', '20'], env=nodes.env, capture_output=True, text=True,
                          timeout=60)


@contextlib.contextmanager
def client_of(ros_env, target: str):
    """A LifecycleClient of ``target`` on a node of the test's own (own context)."""
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_file('fastdds.xml')))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']))
    node = rclpy.create_node('test_lifecycle', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield LifecycleClient(node, target, executor.spin_once)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def managed(ros_env):
    """A LifecycleClient of /anat_controller."""
    with client_of(ros_env, '/anat_controller') as client:
        yield client


# A managed node whose service answers get lost: its change_state callback takes the
# transition and returns no answer (rclpy then sends none: the TypeError of the missing
# response is caught around the spin), and the first DROP_GETS get_state answers are lost
# the same way. What rmw_fastrtps does when it cannot match the reply reader in time.
LOSING_NODE = r'''
import sys

import rclpy
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.executors import SingleThreadedExecutor

from anat_control.nodes.lifecycle_client import TRANSITION_GOALS

rclpy.init()
node = rclpy.create_node('losing_node')
state = {'label': 'inactive', 'gets_to_drop': int(sys.argv[1])}


def change(request, response):
    state['label'] = TRANSITION_GOALS[request.transition.label]
    print(f'took {request.transition.label}: {state["label"]}; answer dropped', flush=True)
    return None


def get(request, response):
    if state['gets_to_drop'] > 0:
        state['gets_to_drop'] -= 1
        print('get_state answer dropped', flush=True)
        return None
    response.current_state.label = state['label']
    return response


node.create_service(ChangeState, '/losing_node/change_state', change)
node.create_service(GetState, '/losing_node/get_state', get)
executor = SingleThreadedExecutor()
executor.add_node(node)
print('serving', flush=True)
try:
    while rclpy.ok():
        try:
            executor.spin_once(timeout_sec=0.1)
        except TypeError:  # the answer the callback did not give
            pass
except KeyboardInterrupt:
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''


def test_a_lost_lifecycle_answer_is_asked_again_or_read_from_the_state(nodes, ros_env):
    server = nodes.script('losing_node', LOSING_NODE, '1')
    wait_until(lambda: 'serving' in server.text(), START_TIMEOUT_S, 'the losing node',
               watch=[server])
    with client_of(ros_env, '/losing_node') as client:
        # get_state: its first answer is lost, the request sent again answers
        assert client.state(timeout_s=10.0) == 'inactive'
        assert 'get_state answer dropped' in server.text()
        # a transition whose answer is lost: the node's state says it took effect
        assert client.change('activate', timeout_s=10.0) is True
        assert 'took activate: active; answer dropped' in server.text()
        # ... but not when the node was in the goal state already: no answer, an error
        started = time.monotonic()
        with pytest.raises(LifecycleError, match='did not answer within 3 s'):
            client.change('activate', timeout_s=3.0)
        # the 3 s timeout, plus the state read after it (one more service call) and 4 s for
        # the pauses of a loaded machine: a client that waits on without a limit fails it
        assert time.monotonic() - started < 8.0
    assert server.alive()


def statuses(probe, name: str, since: float = 0.0) -> list[dict]:
    """The /diagnostics statuses called ``name`` received since ``since``, with their time."""
    return [dict(status, t=record['t']) for record in probe.messages(DIAGNOSTICS, since)
            for status in record['status'] if status['name'] == name]


def wait_for_status(probe, name, since, predicate, what, watch):
    return wait_until(lambda: [s for s in statuses(probe, name, since) if predicate(s)],
                      10.0, what, watch=watch)[0]


def test_the_controller_commands_only_while_active_and_diagnostics_say_so(nodes, managed):
    controller = nodes.node('controller', 'controller', 'autostart:=false',
                            'reference:=hold')
    plant = nodes.node('plant', 'plant')
    probe = nodes.probe('probe', f'{COMMANDS}:Float64MultiArray', f'{REFERENCE}:JointState',
                        f'{STATES}:JointState', f'{DIAGNOSTICS}:DiagnosticArray')
    watch = [controller, plant, probe.proc]
    wait_until(lambda: 'unconfigured: waiting for the lifecycle services' in controller.text(),
               START_TIMEOUT_S, 'the controller waiting', watch=watch)
    unconfigured = wait_for_status(probe, 'anat_controller', 0.0,
                                   lambda s: s['values'].get('lifecycle state') ==
                                   'unconfigured', "the controller's unconfigured status",
                                   watch)
    assert unconfigured['level'] == WARN and 'not commanding' in unconfigured['message']
    braked = wait_for_status(probe, 'anat_plant', 0.0, lambda s: True, "the plant's status",
                             watch)
    assert braked['level'] == WARN and 'no command yet' in braked['message'], braked

    # configure: topics made, still no command
    done = lifecycle(nodes, 'configure', 'get')
    assert done.returncode == 0 and 'inactive' in done.stdout, done.stdout + done.stderr
    configured = time.time()
    hold(1.0, watch=watch)
    assert not probe.messages(COMMANDS), 'a command before activate'
    inactive = wait_for_status(probe, 'anat_controller', configured,
                               lambda s: s['values'].get('lifecycle state') == 'inactive',
                               "the controller's inactive status", watch)
    assert inactive['level'] == WARN

    # activate: commands at the state rate, OK
    assert managed.change('activate') and managed.state() == 'active'
    activated = time.time()
    wait_until(lambda: len(probe.messages(COMMANDS, activated)) >= 100, 10.0,
               '100 commands after activate', watch=watch)
    active = wait_for_status(probe, 'anat_controller', activated + 1.1,
                             lambda s: s['values'].get('lifecycle state') == 'active',
                             "the controller's active status", watch)
    # OK, or WARN for states refused in the window (on a loaded machine a stalled process
    # leaves stale or superseded states): never ERROR, never "not commanding"
    assert active['level'] == 0 or active['message'].endswith(')') and \
        'states refused' in active['message'], active
    # the diagnostics' rate over its 1 s window: 100 states/s, ~97 by the plant's wall timer;
    # 30 leaves a window with 0.7 s of pauses of the VM, 120 catches a window counted twice
    # (or a plant at another rate); a command age under the 0.5 s state timeout: commanding
    assert 30 <= float(active['values']['answered per s']) <= 120, active['values']
    assert float(active['values']['last command age s']) < 0.5, active['values']
    plant_ok = wait_for_status(probe, 'anat_plant', activated + 1.1, lambda s: True,
                               "the plant's status while commanded", watch)
    assert plant_ok['level'] < ERROR and float(plant_ok['values']['commands per s']) > 30, \
        plant_ok

    # deactivate: one zero command, then none; the plant's command timeout then fires
    requested = time.time()
    assert managed.change('deactivate')
    deactivated = time.time()
    hold(1.5, watch=watch)
    after = [m['data'] for m in probe.messages(COMMANDS, requested)]
    zeros = [i for i, data in enumerate(after) if data == [0.0, 0.0, 0.0]]
    assert len(zeros) == 1 and zeros[0] == len(after) - 1, after[-5:]
    timed_out = wait_for_status(probe, 'anat_plant', deactivated, lambda s: s['level'] == ERROR,
                                "the plant's command-timeout status", watch)
    assert 'command timeout' in timed_out['message'], timed_out

    # activate again: the law restarts holding the pose measured then
    again = time.time()
    assert managed.change('activate')
    wait_until(lambda: len(probe.messages(REFERENCE, again)) >= 10, 10.0,
               'answers after the second activate', watch=watch)
    first = probe.messages(REFERENCE, again)[0]
    state = [m for m in probe.messages(STATES) if m['stamp'] == first['stamp']]
    assert state, 'the state of the first answer'
    np.testing.assert_allclose(first['position'], state[0]['position'], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(first['velocity'], 0.0)
    assert 'restart after: deactivated' in controller.text(), controller.tail()

    # cleanup (from inactive) and shutdown: unconfigured, then finalized, no more commands
    assert managed.change('deactivate') and managed.change('cleanup')
    assert managed.state() == 'unconfigured'
    assert managed.change('shutdown') and managed.state() == 'finalized'
    finished = time.time()
    hold(1.0, watch=[controller, plant])
    assert not [m for m in probe.messages(COMMANDS, finished)], 'a command after shutdown'
    assert controller.stop() == 0, controller.tail()


@pytest.mark.parallel
def test_the_lifecycle_client_says_when_there_is_no_node(nodes):
    done = subprocess.run([sys.executable, '-m', 'anat_control.lifecycle', 'get',
                           '--node', '/no_such_node', '--timeout', '1'], env=nodes.env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stdout + done.stderr
    assert 'no lifecycle services of /no_such_node' in done.stderr
    bad = subprocess.run([sys.executable, '-m', 'anat_control.lifecycle', 'jump'],
                         env=nodes.env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'invalid choice' in bad.stderr, bad.stderr
