"""Helpers for tests that run ROS 2 nodes as separate processes.

Run as a script, it publishes test JointState messages (``python test/support/ros_helpers.py
--count 200 --rate 200``): it waits for a matched subscription (never a fixed sleep),
publishes message i with the content of :func:`joint_state_values` (so a test can check
every recorded message), prints ``published <i>`` after each one, waits until every
subscriber has acknowledged, and prints ``done <count>``.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

HERE = Path(__file__).resolve().parent
JOINT_NAMES = ['joint_1', 'joint_2', 'joint_3']
STAMP_PERIOD_NS = 10_000_000  # message i is stamped i * 10 ms


def joint_state_values(i: int) -> tuple[int, list[float], list[float], list[float]]:
    """Stamp (ns), position, velocity, effort of test message i."""
    return (i * STAMP_PERIOD_NS, [float(i), i + 0.5, -float(i)],
            [0.25 * i, 1.0, 2.0], [1e-3 * i, -1e-3 * i, 7.0])


def publisher_command(count: int, rate_hz: float, topic: str = '/joint_states',
                      match_timeout_s: float = 15.0) -> list[str]:
    return [sys.executable, str(HERE / 'ros_helpers.py'), '--count', str(count),
            '--rate', str(rate_hz), '--topic', topic, '--match-timeout', str(match_timeout_s)]


def recorder_command(output: Path, topics: list[str], flush_interval_s: float = 0.5):
    return [sys.executable, '-m', 'anat_control.nodes.recorder', '--ros-args',
            '-p', f'output:={output}', '-p', 'topics:=[' + ','.join(topics) + ']',
            '-p', f'flush_interval_s:={flush_interval_s}']


def _publish(count: int, rate_hz: float, topic: str, match_timeout_s: float) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f'test_publisher_{os.getpid()}')
    publisher = node.create_publisher(JointState, topic, QoSProfile(depth=1000))
    try:
        deadline = time.monotonic() + match_timeout_s
        while publisher.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                print(f'no subscriber on {topic} after {match_timeout_s} s', flush=True)
                return 3
            rclpy.spin_once(node, timeout_sec=0.05)
        start = time.monotonic()
        for i in range(count):
            if not rclpy.ok():  # SIGINT/SIGTERM: rclpy's handler shut the context
                return 0
            stamp_ns, position, velocity, effort = joint_state_values(i)
            message = JointState(name=JOINT_NAMES, position=position, velocity=velocity,
                                 effort=effort)
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(
                stamp_ns, 1_000_000_000)
            publisher.publish(message)
            print(f'published {i}', flush=True)
            # Pace against the start time, so a late wake-up does not slow the whole run.
            delay = start + (i + 1) / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        publisher.wait_for_all_acked(Duration(seconds=10))
        print(f'done {count}', flush=True)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--count', type=int, required=True)
    parser.add_argument('--rate', type=float, default=100.0)
    parser.add_argument('--topic', default='/joint_states')
    parser.add_argument('--match-timeout', type=float, default=15.0)
    options = parser.parse_args()
    return _publish(options.count, options.rate, options.topic, options.match_timeout)


if __name__ == '__main__':
    sys.exit(main())
