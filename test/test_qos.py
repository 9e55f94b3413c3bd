"""The recommended command and state QoS (anat_control.control.qos) against rclpy itself."""
import time

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from std_msgs.msg import Float64MultiArray

from anat_control.control.qos import (
    COMMAND_LIFESPAN_S,
    COMMAND_PUBLISHER_QOS,
    COMMAND_QOS,
    COMMAND_SUBSCRIPTION_QOS,
    STATE_SUBSCRIPTION_QOS,
    QosDescription,
    command_subscription_qos,
)

pytestmark = pytest.mark.dds


def profile(description: QosDescription) -> QoSProfile:
    """A description as rclpy's profile (what the nodes do)."""
    kwargs = dict(
        depth=description.depth, history=HistoryPolicy.KEEP_LAST,
        reliability={'reliable': ReliabilityPolicy.RELIABLE,
                     'best_effort': ReliabilityPolicy.BEST_EFFORT}[description.reliability],
        durability=DurabilityPolicy.VOLATILE, liveliness=LivelinessPolicy.AUTOMATIC)
    if description.lifespan_s is not None:
        kwargs['lifespan'] = Duration(nanoseconds=round(description.lifespan_s * 1e9))
    if description.deadline_s is not None:
        kwargs['deadline'] = Duration(nanoseconds=round(description.deadline_s * 1e9))
    return QoSProfile(**kwargs)


@pytest.mark.parallel
def test_the_command_qos_matches_plant_recorder_and_a_ros2_control_subscriber():
    assert COMMAND_QOS == {'publisher': COMMAND_PUBLISHER_QOS,
                           'subscription': COMMAND_SUBSCRIPTION_QOS}
    publisher = profile(COMMAND_PUBLISHER_QOS)
    reliable_reader = QoSProfile(depth=10, liveliness=LivelinessPolicy.AUTOMATIC)
    for subscription in (COMMAND_SUBSCRIPTION_QOS, command_subscription_qos(True)):
        compatible, reason = qos_check_compatible(publisher, profile(subscription))
        assert compatible == QoSCompatibility.OK, reason
    # a reliable reader (a recorder, forward_command_controller's SystemDefaults) matches too;
    # it would not match a best-effort publisher: why the publisher stays reliable
    assert qos_check_compatible(publisher, reliable_reader)[0] == QoSCompatibility.OK
    best_effort_writer = profile(COMMAND_SUBSCRIPTION_QOS)
    assert qos_check_compatible(best_effort_writer, reliable_reader)[0] == \
        QoSCompatibility.ERROR
    assert command_subscription_qos(True).lifespan_s == COMMAND_LIFESPAN_S
    assert command_subscription_qos().lifespan_s is None
    assert STATE_SUBSCRIPTION_QOS.reliability == 'best_effort'


def test_a_keep_last_1_subscription_takes_only_the_newest_waiting_command():
    rclpy.init()
    node = Node('command_qos_probe')
    try:
        got = []
        node.create_subscription(Float64MultiArray, 'command_qos_probe',
                                 lambda msg: got.append(list(msg.data)),
                                 profile(COMMAND_SUBSCRIPTION_QOS))
        publisher = node.create_publisher(Float64MultiArray, 'command_qos_probe',
                                          profile(COMMAND_PUBLISHER_QOS))
        deadline = time.monotonic() + 10.0
        while publisher.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'no match'
            rclpy.spin_once(node, timeout_sec=0.05)
        for i in range(50):                   # the executor is not taking meanwhile
            publisher.publish(Float64MultiArray(data=[float(i)]))
        time.sleep(0.3)                       # all 50 have reached the reader by now
        while True:
            before = len(got)
            rclpy.spin_once(node, timeout_sec=0.2)
            if len(got) == before:
                break
        assert got == [[49.0]]                # the newest; none of the 49 waiting before it
    finally:
        node.destroy_node()
        rclpy.shutdown()


@pytest.mark.parallel
def test_bad_descriptions_are_refused_by_name():
    with pytest.raises(ValueError, match='reliability'):
        QosDescription('sometimes', depth=1)
    with pytest.raises(ValueError, match='depth'):
        QosDescription('reliable', depth=0)
    with pytest.raises(ValueError, match='lifespan_s'):
        QosDescription('reliable', depth=1, lifespan_s=0.0)
    assert COMMAND_SUBSCRIPTION_QOS.as_dict() == {
        'reliability': 'best_effort', 'depth': 1, 'history': 'keep_last',
        'durability': 'volatile', 'lifespan_s': None, 'deadline_s': None}
