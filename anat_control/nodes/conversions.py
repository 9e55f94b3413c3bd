"""Plain descriptions to rclpy objects and messages, for every node: QoS, diagnostics, stamps.

The decisions are made without rclpy (:mod:`anat_control.control.qos`,
:mod:`anat_control.control.diagnostics`); these functions only build what rclpy takes.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..control.diagnostics import DiagnosticReport
from ..control.qos import QosDescription
from ..reference.trajectory import TrajectoryPoint

NS_PER_S = 1_000_000_000
#: /diagnostics publisher depth (ros2 diagnostic_updater's default is 1; a few reports kept
#: for a reader that is late to take them)
DIAGNOSTICS_DEPTH = 10
# ~/trajectory_status: the controller's publisher and the clients' subscriptions
STATUS_DEPTH = 100

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST, 'keep_all': HistoryPolicy.KEEP_ALL}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}


def qos_profile(description: QosDescription) -> QoSProfile:
    """The rclpy QoSProfile of a :class:`~anat_control.control.qos.QosDescription`."""
    profile = QoSProfile(depth=description.depth,
                         reliability=_RELIABILITY[description.reliability],
                         history=_HISTORY[description.history],
                         durability=_DURABILITY[description.durability])
    if description.lifespan_s is not None:
        profile.lifespan = Duration(nanoseconds=round(description.lifespan_s * NS_PER_S))
    if description.deadline_s is not None:
        profile.deadline = Duration(nanoseconds=round(description.deadline_s * NS_PER_S))
    return profile


def stamp_to_ns(stamp) -> int:
    """A builtin_interfaces Time (or Duration) as integer nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def points_from_message(msg) -> tuple:
    """The points of a trajectory_msgs/JointTrajectory as the core's TrajectoryPoints (an
    empty field = not given)."""
    return tuple(TrajectoryPoint(stamp_to_ns(p.time_from_start) / NS_PER_S, list(p.positions),
                                 list(p.velocities) or None, list(p.accelerations) or None,
                                 list(p.effort) or None)
                 for p in msg.points)


def diagnostic_status(report: DiagnosticReport) -> DiagnosticStatus:
    """A :class:`~anat_control.control.diagnostics.DiagnosticReport` as the message."""
    return DiagnosticStatus(level=bytes([report.level]), name=report.name,
                            message=report.message, hardware_id=report.hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in report.values])


def diagnostic_array(report: DiagnosticReport, now) -> DiagnosticArray:
    """One report in a DiagnosticArray stamped ``now`` (an rclpy Time), as /diagnostics has."""
    array = DiagnosticArray(status=[diagnostic_status(report)])
    array.header.stamp = now.to_msg()
    return array
