"""The recorder as a separate process: clean stop on SIGINT, bounded loss on SIGKILL.

Each test runs the recorder and a publisher (test/support/ros_helpers.py) in a private ROS domain.
The publisher waits for the recorder's subscription to match before it publishes, so the
0.3-3 s discovery delay costs time, not messages.
"""
from __future__ import annotations

import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
import support.ros_helpers as helpers
import yaml

from anat_control.bag.reader import read_bag
from anat_control.tools.processes import clean_shared_memory, stop

pytestmark = pytest.mark.dds

STARTUP_TIMEOUT_S = 20.0  # process start (~1 s) plus discovery (up to ~3 s), with margin


def start_recorder(env, output, topics=('/joint_states',)):
    return subprocess.Popen(helpers.recorder_command(output, list(topics)), env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


class PublisherProcess:
    """The helper publisher, with its progress ('published <i>') read in the background."""

    def __init__(self, env, count, rate_hz):
        self.process = subprocess.Popen(helpers.publisher_command(count, rate_hz), env=env,
                                        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                        text=True)
        self.published = 0
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stdout:
            self.lines.append(line)
            if line.startswith('published '):
                self.published = int(line.split()[1]) + 1

    def wait_published(self, count, timeout_s):
        deadline = time.monotonic() + timeout_s
        while self.published < count:
            if self.process.poll() is not None and self.published < count:
                break
            if time.monotonic() > deadline:
                break
            time.sleep(0.01)
        return self.published

    def output(self):
        self._reader.join(timeout=5)
        return ''.join(self.lines)


def check_content(states, count):
    assert states.count == count
    expected = [helpers.joint_state_values(k) for k in range(count)]
    np.testing.assert_array_equal(states.stamp_ns, [e[0] for e in expected])
    np.testing.assert_array_equal(states['position'], [e[1] for e in expected])
    np.testing.assert_array_equal(states['velocity'], [e[2] for e in expected])
    np.testing.assert_array_equal(states['effort'], [e[3] for e in expected])
    assert states.joint_names == helpers.JOINT_NAMES
    assert np.all(np.diff(states.log_time_ns) >= 0)


@pytest.mark.parallel
def test_records_every_message_and_closes_cleanly_on_sigint(ros_env, tmp_path):
    output = tmp_path / 'bag'
    count = 300
    recorder = start_recorder(ros_env, output)
    try:
        publisher = subprocess.run(helpers.publisher_command(count, 300.0), env=ros_env,
                                   capture_output=True, text=True, timeout=40)
        assert publisher.returncode == 0, publisher.stdout + publisher.stderr
        assert f'done {count}' in publisher.stdout
    finally:
        code = stop(recorder, signal.SIGINT)
    log = recorder.stdout.read()
    assert code == 0, log
    assert f'{count} messages (/joint_states: {count})' in log

    contents = read_bag(output)
    assert not contents.truncated
    assert contents.counts == {'/joint_states': count}
    states = contents['/joint_states']
    assert states.bulk_decoded
    check_content(states, count)
    assert 'reliability: reliable' in states.offered_qos_profiles

    info = yaml.safe_load((output / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == count
    assert info['topics_with_message_count'][0]['message_count'] == count
    with AnyReader([output]) as reader:  # the clean bag is a regular rosbag2
        assert [c.msgcount for c in reader.connections] == [count]


def test_sigkill_loses_at_most_about_one_second(ros_env, tmp_path):
    output = tmp_path / 'bag'
    rate_hz = 100.0
    recorder = start_recorder(ros_env, output)
    publisher = PublisherProcess(ros_env, count=3000, rate_hz=rate_hz)
    try:
        # 2.5 s of data after the match, then kill while messages keep coming.
        published = publisher.wait_published(250, STARTUP_TIMEOUT_S)
        assert published >= 250, publisher.output()
        recorder.send_signal(signal.SIGKILL)
        published_at_kill = publisher.published
        recorder.wait(10)
    finally:
        stop(recorder, signal.SIGKILL)
        stop(publisher.process, signal.SIGINT)
        clean_shared_memory(ros_env)
    assert recorder.returncode == -signal.SIGKILL

    contents = read_bag(output)
    states = contents['/joint_states']
    # flush_interval_s = 0.5: the lost tail is the open chunk (< 0.5 s) plus the flush
    # timer's period and delivery latency; 1 s at 100 Hz is 100 messages. The upper side: the
    # messages published between the count read and the kill (10, 0.1 s of a loaded machine).
    assert published_at_kill - rate_hz <= states.count <= published_at_kill + 10, (
        states.count, published_at_kill)
    check_content(states, states.count)  # a gap-free prefix, decoded in bulk
    assert states.bulk_decoded
    info = yaml.safe_load((output / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert [t['topic_metadata']['name'] for t in info['topics_with_message_count']] == [
        '/joint_states']


@pytest.mark.parallel
def test_refuses_to_overwrite_a_non_empty_directory(ros_env, tmp_path):
    output = tmp_path / 'bag'
    output.mkdir()
    (output / 'precious.txt').write_text('keep me')
    recorder = start_recorder(ros_env, output)
    try:
        recorder.wait(STARTUP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail('recorder kept running with a non-empty output directory')
    finally:
        stop(recorder, signal.SIGKILL)
    log = recorder.stdout.read()
    assert recorder.returncode == 2, log
    assert 'not empty' in log and 'refusing to overwrite' in log
    assert sorted(p.name for p in output.iterdir()) == ['precious.txt']
