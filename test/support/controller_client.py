"""The controller's client for process tests: an rclpy node in the test process.

:class:`Client` subscribes to the controller's outputs (``~/controller_state``,
``~/reference``, ``~/trajectory_status``, ``~/settings``), sends it goals on
``~/joint_trajectory`` and sets its parameters; used by ``test_controller_process`` and
``test_follow_joint_trajectory_process``.
"""
from __future__ import annotations

from collections import defaultdict
import json
import math
import os
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from anat_control import topics
from anat_control.paths import config_file
from support.processes import START_TIMEOUT_S, wait_until

JOINTS = ('joint1', 'joint2', 'joint3')
NS = 1_000_000_000
# A standing arm, as a real one: the pose of the issue, no eq. (31) disturbance (that is a
# test signal of the paper's scenario, not something a real arm has).
PLANT = ('initial_positions:=[0.6,-0.4,0.5]', 'disturbance_scale:=0.0')

# --- the client: an rclpy node in this process -----------------------------------------------
class Client:
    """Subscribes to the controller's outputs and sends it goals and parameter changes.

    Runs its own rclpy context on ``domain_id`` (the test's domain), spun by a thread.
    """

    def __init__(self, domain_id: int):
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_file('fastdds.xml')))
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('test_client', context=self.context)
        self._lock = threading.Lock()
        self._records: dict[str, list] = defaultdict(list)
        from control_msgs.msg import JointTrajectoryControllerState
        from diagnostic_msgs.msg import DiagnosticStatus
        from rcl_interfaces.srv import SetParameters
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(JointTrajectoryControllerState,
                                      topics.CONTROLLER_STATE_TOPIC,
                                      self._on_state, reliable)
        self.node.create_subscription(JointState, topics.REFERENCE_TOPIC, self._on_reference,
                                      reliable)
        self.node.create_subscription(DiagnosticStatus, topics.TRAJECTORY_STATUS_TOPIC,
                                      self._on_status, reliable)
        self.node.create_subscription(
            String, topics.SETTINGS_TOPIC, self._on_settings,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._goal_pub = self.node.create_publisher(
            JointTrajectory, topics.JOINT_TRAJECTORY_TOPIC,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._set_parameters = self.node.create_client(
            SetParameters, f'/{topics.CONTROLLER_NODE}/set_parameters')
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._running and self.context.ok():
            self._executor.spin_once(timeout_sec=0.05)

    def close(self):
        self._running = False
        self._thread.join(5.0)
        self._executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # --- records -----------------------------------------------------------------------------
    def _add(self, kind, record):
        with self._lock:
            self._records[kind].append(record)

    def records(self, kind) -> list:
        with self._lock:
            return list(self._records[kind])

    def _on_state(self, msg):
        assert msg.speed_scaling_factor == 1.0
        reference, feedback, error, output = msg.reference, msg.feedback, msg.error, msg.output
        self._add('state', {
            'stamp': msg.header.stamp.sec * NS + msg.header.stamp.nanosec,
            'names': list(msg.joint_names), 'q_d': list(reference.positions),
            'dq_d': list(reference.velocities), 'ddq_d': list(reference.accelerations),
            'q': list(feedback.positions), 'dq': list(feedback.velocities),
            'error': list(error.positions), 'tau': list(output.effort)})

    def _on_reference(self, msg):
        self._add('reference', {'stamp': msg.header.stamp.sec * NS + msg.header.stamp.nanosec,
                                'q_d': list(msg.position), 'dq_d': list(msg.velocity),
                                'ddq_d': list(msg.effort)})

    def _on_status(self, msg):
        values = {kv.key: kv.value for kv in msg.values}
        self._add('status', {'level': int.from_bytes(msg.level, 'little')
                             if isinstance(msg.level, bytes) else int(msg.level),
                             'name': msg.name, 'message': msg.message,
                             'hardware_id': msg.hardware_id, **values, 't': time.time()})

    def _on_settings(self, msg):
        self._add('settings', json.loads(msg.data))

    def states(self, since_stamp: int = 0) -> dict:
        """The controller states answered so far as arrays (stamps in ns)."""
        rows = [r for r in self.records('state') if r['stamp'] >= since_stamp]
        return {key: np.array([r[key] for r in rows]) for key in
                ('stamp', 'q_d', 'dq_d', 'ddq_d', 'q', 'dq', 'error', 'tau')}

    def status_of(self, client_id: str, outcome: str | None = None) -> list:
        return [s for s in self.records('status') if s['hardware_id'] == client_id
                and (outcome is None or s['outcome'] == outcome)]

    # --- requests ------------------------------------------------------------------------------
    def send(self, client_id: str, joint_names, points, stamp_ns: int = 0):
        """Publish a JointTrajectory; ``points`` are (time_from_start_s, positions[,
        velocities[, accelerations[, effort]]]); times are written as given (sec, nanosec)."""
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory()
        msg.header.frame_id = client_id
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS)
        msg.joint_names = list(joint_names)
        for point in points:
            p = JointTrajectoryPoint(positions=[float(v) for v in point[1]])
            for field, values in zip(('velocities', 'accelerations', 'effort'), point[2:],
                                     strict=False):
                setattr(p, field, [float(v) for v in values])
            whole = math.floor(point[0])
            p.time_from_start.sec = int(whole)
            p.time_from_start.nanosec = int(round((point[0] - whole) * NS))
            msg.points.append(p)
        self._goal_pub.publish(msg)

    def set_parameter(self, name: str, value):
        """SetParameters on the controller; the result (successful, reason)."""
        from rcl_interfaces.srv import SetParameters

        if not self._set_parameters.wait_for_service(timeout_sec=START_TIMEOUT_S):
            pytest.fail('no set_parameters service on the controller')
        future = self._set_parameters.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        wait_until(future.done, 15.0, f'the answer to setting {name}')
        return future.result().results[0]

    def wait_subscribed(self, watch):
        wait_until(lambda: self._goal_pub.get_subscription_count() > 0, START_TIMEOUT_S,
                   'the controller subscribing ~/joint_trajectory', watch=watch)


def wait_status(client: Client, client_id: str, outcome: str, watch, timeout_s: float = 15.0):
    return wait_until(lambda: client.status_of(client_id, outcome), timeout_s,
                      f'{outcome} for goal {client_id!r}', watch=watch)[0]
