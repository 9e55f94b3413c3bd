"""The ROS side of ``send_trajectory`` (:mod:`anat_control.tools.send_trajectory`): one rclpy
node that reads the controller's latched settings, hears its trajectory statuses and sends a
goal once both ways are matched: a FollowJointTrajectory action goal (waiting for its
result; a Ctrl-C cancels it), or with ``--topic`` a JointTrajectory message.

What to send and what a status means are the tool's plain functions; this module only
spins, subscribes, publishes and waits.
"""
from __future__ import annotations

import os
import time

from diagnostic_msgs.msg import DiagnosticStatus
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ..paths import config_file
from .conversions import STATUS_DEPTH

RELIABLE = dict(reliability=ReliabilityPolicy.RELIABLE)


class TrajectoryClient:
    """A client node for the controller's topics ``names`` (trajectory, status, settings and
    the controller's node name, as ``controller_topics`` gives them); :meth:`close` ends it."""

    def __init__(self, names: dict[str, str]):
        # The nodes' Fast DDS profile: a short heartbeat, so a lost sample is re-sent in 50 ms.
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(config_file('fastdds.xml')))
        self.names = names
        # Python's own SIGINT handling (KeyboardInterrupt), not rclpy's: rclpy stays up after
        # a Ctrl-C, so that the goal can still be cancelled
        rclpy.init(args=['--ros-args', '--disable-rosout-logs'],
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f'send_trajectory_{os.getpid()}')
        self._statuses = None
        self._publisher = None
        self._action = None

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()

    def wait(self, condition, deadline: float) -> bool:
        """Spin until ``condition()`` holds (True) or ``deadline`` (time.monotonic) passes.

        Raises
        ------
        KeyboardInterrupt
            Also once rclpy has shut down (its SIGINT handler took the Ctrl-C).
        """
        try:
            while not condition():
                if not rclpy.ok():
                    raise KeyboardInterrupt()
                if time.monotonic() > deadline:
                    return False
                rclpy.spin_once(self.node, timeout_sec=0.05)
        except ExternalShutdownException:
            raise KeyboardInterrupt() from None
        return True

    def latched_settings(self, deadline: float) -> str | None:
        """The controller's latched settings (JSON text), None if none came in time."""
        settings = []
        self.node.create_subscription(
            String, self.names['settings'], lambda m: settings.append(m.data),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **RELIABLE))
        return settings[-1] if self.wait(lambda: bool(settings), deadline) else None

    def connect(self, on_status, deadline: float, *, action: bool = False) -> bool:
        """Subscribe the statuses (``on_status(DiagnosticStatus)``), and advertise the
        trajectory topic (or, ``action``, make the action client), and wait until both are
        matched with the controller: the status topic is volatile, so an outcome published
        before the match would never reach this client."""
        self._statuses = self.node.create_subscription(
            DiagnosticStatus, self.names['status'], on_status,
            QoSProfile(depth=STATUS_DEPTH, **RELIABLE))
        if action:
            from control_msgs.action import FollowJointTrajectory
            from rclpy.action import ActionClient

            self._action = ActionClient(self.node, FollowJointTrajectory, self.names['action'])
            return self.wait(lambda: self._statuses.get_publisher_count() >= 1
                             and self._action.server_is_ready(), deadline)
        self._publisher = self.node.create_publisher(JointTrajectory, self.names['trajectory'],
                                                     QoSProfile(depth=10, **RELIABLE))
        return self.wait(lambda: self._statuses.get_publisher_count() >= 1
                         and self._controller_listens(), deadline)

    def send_goal(self, goal, deadline: float):
        """Send a FollowJointTrajectory goal; its handle once answered (None: no answer)."""
        future = self._action.send_goal_async(goal)
        return future.result() if self.wait(future.done, deadline) else None

    def result(self, handle, deadline: float):
        """The goal's result (``.status``, ``.result``) once it ended; None: not in time."""
        future = handle.get_result_async()
        return future.result() if self.wait(future.done, deadline) else None

    def cancel(self, handle, deadline: float) -> bool:
        """Ask to cancel the goal; whether the controller answered in time."""
        future = handle.cancel_goal_async()
        return self.wait(future.done, deadline)

    def send(self, message: JointTrajectory) -> None:
        self._publisher.publish(message)

    def _controller_listens(self) -> bool:
        """The controller's subscription is in the graph and every subscription the graph
        knows is matched (so the one matched is not only some other listener, e.g. a
        recorder)."""
        base = self.names['node'].rstrip('/').rsplit('/', 1)
        namespace, name = (base[0] or '/'), base[1]
        endpoints = self.node.get_subscriptions_info_by_topic(self.names['trajectory'])
        ours = any(e.node_name == name and e.node_namespace == namespace for e in endpoints)
        return ours and self._publisher.get_subscription_count() >= len(endpoints)
