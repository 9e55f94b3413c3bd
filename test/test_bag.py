"""BagWriter -> read_bag / rosbags / mcap round trips, truncated files, bulk vs per-message."""
from __future__ import annotations

from pathlib import Path
import shutil
import struct
import time

from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
import yaml

from anat_control.bag.reader import BagFormatError, read_bag
from anat_control.bag.writer import BagWriter

pytestmark = pytest.mark.unit

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'
QOS_YAML = (
    '- history: unknown\n  depth: 0\n  reliability: reliable\n  durability: volatile\n'
    '  deadline:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  liveliness: automatic\n'
    '  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n'
    '  avoid_ros_namespace_conventions: false'
)
PERIOD_NS = 10_000_000  # 100 Hz
T0_NS = 1_700_000_000 * 10**9


def stamp(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def joint_state(i: int, names, frame_id: str = 'base') -> bytes:
    n = len(names)
    message = T[JOINT_STATE](
        header=T['std_msgs/msg/Header'](stamp=stamp(i * PERIOD_NS), frame_id=frame_id),
        name=list(names),
        position=np.arange(n, dtype=float) + i,
        velocity=np.arange(n, dtype=float) * -0.5 * i,
        effort=np.full(n, 1e-3 * i),
    )
    return bytes(STORE.serialize_cdr(message, JOINT_STATE))


def float_array(i: int, m: int, dims=()) -> bytes:
    layout = T['std_msgs/msg/MultiArrayLayout'](
        dim=[T['std_msgs/msg/MultiArrayDimension'](label=label, size=size, stride=stride)
             for label, size, stride in dims],
        data_offset=0)
    message = T[FLOAT_ARRAY](layout=layout, data=np.linspace(0, 1, m) * i)
    return bytes(STORE.serialize_cdr(message, FLOAT_ARRAY))


def write_bag(path: Path, count: int, names=('joint_1', 'joint_2', 'joint_3'), m: int = 3,
              **writer_options) -> Path:
    with BagWriter(path, **writer_options) as bag:
        bag.add_topic('/joint_states', JOINT_STATE, QOS_YAML)
        bag.add_topic('/effort_controller/commands', FLOAT_ARRAY, QOS_YAML)
        for i in range(count):
            bag.write('/joint_states', joint_state(i, names), T0_NS + i * PERIOD_NS)
            bag.write('/effort_controller/commands', float_array(i, m),
                      T0_NS + i * PERIOD_NS + 1000)
    return path


def mcap_file(bag_dir: Path) -> Path:
    return bag_dir / f'{bag_dir.name}_0.mcap'


@pytest.mark.parametrize('names', [('a',), ('joint_1', 'joint_2', 'joint_3'),
                                   tuple(f'j{k}' for k in range(7))])
@pytest.mark.slow
def test_round_trip_bulk_decodes_joint_states_and_arrays(tmp_path, names):
    count = 250
    bag_dir = write_bag(tmp_path / 'bag', count, names=names, m=len(names) + 1)
    contents = read_bag(bag_dir)

    assert contents.counts == {'/joint_states': count, '/effort_controller/commands': count}
    assert not contents.truncated and not contents.warnings
    states = contents['/joint_states']
    assert states.type_name == JOINT_STATE and states.bulk_decoded
    assert states.joint_names == list(names)
    n = len(names)
    i = np.arange(count)[:, None]
    np.testing.assert_array_equal(states['position'], np.arange(n) + i)
    np.testing.assert_array_equal(states['velocity'], np.arange(n) * -0.5 * i)
    np.testing.assert_array_equal(states['effort'], np.broadcast_to(1e-3 * i, (count, n)))
    np.testing.assert_array_equal(states.stamp_ns, np.arange(count) * PERIOD_NS)
    assert states.stamp_ns.dtype == np.int64 and states['position'].dtype == np.float64
    np.testing.assert_array_equal(states.log_time_ns, T0_NS + np.arange(count) * PERIOD_NS)
    assert states.first_message.header.frame_id == 'base'
    assert 'reliability: reliable' in states.offered_qos_profiles

    commands = contents['/effort_controller/commands']
    assert commands.bulk_decoded
    np.testing.assert_array_equal(commands['data'], np.linspace(0, 1, n + 1) * i)


@pytest.mark.slow
def test_rosbags_anyreader_reads_the_bag(tmp_path):
    bag_dir = write_bag(tmp_path / 'bag', 120)
    with AnyReader([bag_dir]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {
            '/joint_states': 120, '/effort_controller/commands': 120}
        positions = [reader.deserialize(raw, c.msgtype).position
                     for c, _, raw in reader.messages()
                     if c.topic == '/joint_states']
        assert [c.ext.offered_qos_profiles[0].depth for c in reader.connections] == [0, 0]
    np.testing.assert_array_equal(np.array(positions), read_bag(bag_dir)['/joint_states']
                                  ['position'])


def test_mcap_reader_sees_ros2_profile_schemas_and_qos(tmp_path):
    bag_dir = write_bag(tmp_path / 'bag', 50)
    with open(mcap_file(bag_dir), 'rb') as f:
        reader = make_reader(f)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.name for s in summary.schemas.values()} == {JOINT_STATE, FLOAT_ARRAY}
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        schema_text = next(s for s in summary.schemas.values() if s.name == JOINT_STATE).data
        assert b'MSG: std_msgs/Header' in schema_text  # dependencies included
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['offered_qos_profiles'] == QOS_YAML
        assert summary.statistics.message_count == 100
        assert sum(1 for _ in reader.iter_messages()) == 100


def test_metadata_yaml_preliminary_then_final(tmp_path):
    bag = BagWriter(tmp_path / 'bag')
    bag.add_topic('/joint_states', JOINT_STATE, QOS_YAML)
    info = yaml.safe_load((bag.path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['message_count'] == 0
    for i in range(10):
        bag.write('/joint_states', joint_state(i, ['a']), T0_NS + i * PERIOD_NS)
    bag.flush()  # a topic was added since the last write: metadata rewritten now
    info = yaml.safe_load((bag.path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['topics_with_message_count'][0]['topic_metadata']['name'] == '/joint_states'
    bag.close()
    info = yaml.safe_load((bag.path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 10
    assert info['starting_time']['nanoseconds_since_epoch'] == T0_NS
    assert info['duration']['nanoseconds'] == 9 * PERIOD_NS
    assert info['relative_file_paths'] == ['bag_0.mcap']
    (topic,) = info['topics_with_message_count']
    assert topic['message_count'] == 10
    assert topic['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    assert sorted(p.name for p in bag.path.iterdir()) == ['bag_0.mcap', 'metadata.yaml']


def test_open_bag_copied_mid_recording_reads_everything_flushed(tmp_path):
    """What a SIGKILL leaves: the file as the still-open writer has flushed it."""
    bag = BagWriter(tmp_path / 'bag', flush_interval_s=0.5)
    bag.add_topic('/joint_states', JOINT_STATE, QOS_YAML)
    names = ['a', 'b', 'c']
    for i in range(300):  # 3 s of log time: chunks close every 0.5 s by log time
        bag.write('/joint_states', joint_state(i, names), T0_NS + i * PERIOD_NS)
    bag.flush()
    flushed = bag.message_count
    for i in range(300, 320):  # 0.2 s: stays in the open chunk
        bag.write('/joint_states', joint_state(i, names), T0_NS + i * PERIOD_NS)
    killed = tmp_path / 'killed'
    shutil.copytree(bag.path, killed)
    bag.close()

    contents = read_bag(killed)
    assert contents.truncated
    states = contents['/joint_states']
    assert flushed <= states.count <= 320
    assert states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(states.count))
    info = yaml.safe_load((killed / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert [t['topic_metadata']['name'] for t in info['topics_with_message_count']] == [
        '/joint_states']


def test_log_time_and_wall_time_both_close_chunks(tmp_path):
    bag = BagWriter(tmp_path / 'bag', flush_interval_s=0.2)
    bag.add_topic('/joint_states', JOINT_STATE, QOS_YAML)
    for i in range(25):  # 0.25 s of log time, written instantly
        bag.write('/joint_states', joint_state(i, ['a']), T0_NS + i * PERIOD_NS)
    assert read_bag(mcap_file(bag.path)).counts['/joint_states'] >= 20
    bag.write('/joint_states', joint_state(25, ['a']), T0_NS + 25 * PERIOD_NS)
    assert not bag.flush_if_due()  # the new chunk is not 0.2 s old yet
    time.sleep(0.25)
    assert bag.flush_if_due()
    assert read_bag(mcap_file(bag.path)).counts['/joint_states'] == 26
    bag.close()


@pytest.mark.parametrize('fraction', [0.3, 0.7, 0.95])
@pytest.mark.slow
def test_cut_file_reads_up_to_the_cut(tmp_path, fraction):
    bag_dir = write_bag(tmp_path / 'bag', 400)
    data = mcap_file(bag_dir).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:int(len(data) * fraction)])

    contents = read_bag(cut)
    # Cut inside the summary section (after all messages): complete, not truncated.
    assert contents.truncated or contents.message_count == 800
    expected = 0
    with open(cut, 'rb') as f:  # mcap's streaming reader: messages up to the cut, then EOF
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                expected += 1
        except EndOfFile:
            pass
    assert contents.message_count == expected > 0
    states = contents['/joint_states']
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(states.count))
    assert states.count >= int(400 * fraction) - 100  # at most ~one 0.5 s chunk per topic lost


def _assert_same_fields(bulk, each):
    assert bulk.bulk_decoded and not each.bulk_decoded
    assert bulk.fields.keys() == each.fields.keys()
    for name in bulk.fields:
        assert bulk[name].dtype == each[name].dtype, name
        np.testing.assert_array_equal(bulk[name], each[name], err_msg=name)


@pytest.mark.slow
def test_bulk_decoder_equals_per_message_decoding(tmp_path):
    path = tmp_path / 'bag'
    imu_type = 'sensor_msgs/msg/Imu'
    with BagWriter(path) as bag:
        for topic, type_name in [('/js', JOINT_STATE), ('/fa', FLOAT_ARRAY),
                                 ('/fa_dims', FLOAT_ARRAY), ('/clock', 'rosgraph_msgs/msg/Clock'),
                                 ('/imu', imu_type), ('/flag', 'std_msgs/msg/Bool'),
                                 ('/bytes', 'std_msgs/msg/UInt8MultiArray')]:
            bag.add_topic(topic, type_name, QOS_YAML)
        rng = np.random.default_rng(1)
        for i in range(200):
            log_ns = T0_NS + i * PERIOD_NS
            bag.write('/js', joint_state(i, ['shoulder', 'elbow']), log_ns)
            bag.write('/fa', float_array(i, 5), log_ns)
            bag.write('/fa_dims', float_array(i, 6, dims=[('rows', 2, 6), ('cols', 3, 3)]),
                      log_ns)
            clock = T['rosgraph_msgs/msg/Clock'](clock=stamp(i * 1234567))
            bag.write('/clock', bytes(STORE.serialize_cdr(clock, 'rosgraph_msgs/msg/Clock')),
                      log_ns)
            imu = T[imu_type](
                header=T['std_msgs/msg/Header'](stamp=stamp(i), frame_id='imu'),
                orientation=T['geometry_msgs/msg/Quaternion'](*rng.normal(size=4)),
                orientation_covariance=rng.normal(size=9),
                angular_velocity=T['geometry_msgs/msg/Vector3'](*rng.normal(size=3)),
                angular_velocity_covariance=rng.normal(size=9),
                linear_acceleration=T['geometry_msgs/msg/Vector3'](*rng.normal(size=3)),
                linear_acceleration_covariance=rng.normal(size=9))
            bag.write('/imu', bytes(STORE.serialize_cdr(imu, imu_type)), log_ns)
            flag = T['std_msgs/msg/Bool'](data=bool(i % 3))
            bag.write('/flag', bytes(STORE.serialize_cdr(flag, 'std_msgs/msg/Bool')), log_ns)
            raw = T['std_msgs/msg/UInt8MultiArray'](
                layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                data=rng.integers(0, 255, size=5, dtype=np.uint8))
            bag.write('/bytes',
                      bytes(STORE.serialize_cdr(raw, 'std_msgs/msg/UInt8MultiArray')), log_ns)
    bulk, each = read_bag(path), read_bag(path, bulk=False)
    for topic in bulk.topics:
        _assert_same_fields(bulk[topic], each[topic])
    assert bulk['/clock']['clock_ns'][5] == 5 * 1234567
    assert bulk['/fa_dims']['layout.dim[1].stride'][0] == 3
    assert bulk['/imu']['orientation_covariance'].shape == (200, 9)
    assert bulk['/flag']['data'].dtype == np.bool_


def test_varying_names_fall_back_to_per_message(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/js', JOINT_STATE, QOS_YAML)
        bag.add_topic('/frames', JOINT_STATE, QOS_YAML)
        for i in range(60):
            names = ['a', 'b', 'c'] if i % 2 else ['a', 'b']  # n changes: 3, 2, 3, ...
            bag.write('/js', joint_state(i, names), T0_NS + i)
            # Same length, another frame_id: the layout check must notice the string.
            bag.write('/frames', joint_state(i, ['x'], frame_id='ab' if i % 2 else 'cd'),
                      T0_NS + i)
    contents = read_bag(path)
    states = contents['/js']
    assert not states.bulk_decoded and len(states.messages) == 60
    assert states.joint_names is None
    assert states['position'].shape == (60, 3)
    np.testing.assert_array_equal(states['position'][0], [0, 1, np.nan])
    np.testing.assert_array_equal(states['position'][1], [1, 2, 3])
    np.testing.assert_array_equal(states.stamp_ns, np.arange(60) * PERIOD_NS)
    frames = contents['/frames']
    assert not frames.bulk_decoded
    assert [m.header.frame_id for m in frames.messages[:2]] == ['cd', 'ab']
    np.testing.assert_array_equal(frames['position'][:, 0], np.arange(60))


def test_messages_come_back_in_log_time_order(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/js', JOINT_STATE, QOS_YAML)
        for i in [3, 1, 2, 0]:
            bag.write('/js', joint_state(i, ['a']), T0_NS + i * PERIOD_NS)
    states = read_bag(path)['/js']
    np.testing.assert_array_equal(states['position'][:, 0], [0, 1, 2, 3])
    assert np.all(np.diff(states.log_time_ns) > 0)


@pytest.mark.parametrize('compression', ['none', 'lz4', 'zstd'])
def test_compressions(tmp_path, compression):
    bag_dir = write_bag(tmp_path / 'bag', 80, compression=compression)
    assert read_bag(bag_dir).counts['/joint_states'] == 80


def test_bag_written_by_rosbags_reads(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / 'rosbags_bag'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/joint_states', JOINT_STATE, typestore=STORE)
        for i in range(40):
            writer.write(connection, T0_NS + i, joint_state(i, ['a', 'b']))
    states = read_bag(path)['/joint_states']
    assert states.count == 40 and states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 1], np.arange(40) + 1)


def test_topic_without_messages_is_listed(tmp_path):
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/quiet', FLOAT_ARRAY, QOS_YAML)
    contents = read_bag(path)
    assert contents.counts == {'/quiet': 0}
    assert contents['/quiet'].fields == {}


def test_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match='does not exist'):
        read_bag(tmp_path / 'nope')
    text = tmp_path / 'notes.mcap'
    text.write_text('hello, not a bag')
    with pytest.raises(BagFormatError, match='not an MCAP file'):
        read_bag(text)
    sqlite = tmp_path / 'old.db3'
    sqlite.write_bytes(b'SQLite format 3\x00' + bytes(100))
    with pytest.raises(BagFormatError, match='sqlite3'):
        read_bag(sqlite)
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(BagFormatError, match='no .mcap'):
        read_bag(tmp_path / 'empty_dir')
    bag_dir = write_bag(tmp_path / 'bag', 3)
    with pytest.raises(FileExistsError, match='not empty'):
        BagWriter(bag_dir)
    with pytest.raises(KeyError, match='add_topic'), BagWriter(tmp_path / 'other') as bag:
        bag.write('/never_added', b'', 0)
    with pytest.raises(KeyError, match='no topic'):
        read_bag(bag_dir)['/nope']
    with pytest.raises(KeyError, match='no field'):
        read_bag(bag_dir)['/joint_states']['nope']


@pytest.mark.slow
def test_every_cut_point_reads_what_mcap_streams(tmp_path):
    """Cut anywhere (inside a chunk, between a chunk and its index, inside an index)."""
    bag_dir = write_bag(tmp_path / 'bag', 150, flush_interval_s=0.1)
    data = mcap_file(bag_dir).read_bytes()
    cut = tmp_path / 'cut.mcap'
    for size in range(40, len(data), 53):
        cut.write_bytes(data[:size])
        expected = 0
        with open(cut, 'rb') as f:
            try:
                for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                    expected += 1
            except (EndOfFile, struct.error):  # mcap stops at the cut one way or another
                pass
        contents = read_bag(cut)
        assert contents.message_count == expected, size
        for topic in contents.topics.values():
            if topic.count:
                assert topic.bulk_decoded
                np.testing.assert_array_equal(topic.log_time_ns[0], T0_NS + (
                    1000 if topic.topic == '/effort_controller/commands' else 0))


@pytest.mark.parametrize('layout', ['chunks_without_index', 'no_chunks'])
def test_files_without_message_indexes(tmp_path, layout):
    from mcap.writer import IndexType, Writer

    path = tmp_path / 'raw.mcap'
    with open(path, 'wb') as f:
        writer = Writer(f, chunk_size=2000, index_types=IndexType.NONE,
                        use_chunking=layout == 'chunks_without_index')
        writer.start(profile='ros2')
        schema = writer.register_schema(
            JOINT_STATE, 'ros2msg', STORE.generate_msgdef(JOINT_STATE, ros_version=2)[0].encode())
        channel = writer.register_channel('/js', 'cdr', schema, {'offered_qos_profiles': ''})
        for i in range(100):
            writer.add_message(channel, T0_NS + i, joint_state(i, ['a', 'b']), T0_NS + i)
        writer.finish()
    states = read_bag(path)['/js']
    assert states.count == 100 and states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(100))


def test_corrupt_chunk_is_skipped_with_a_warning_when_verifying_crcs(tmp_path):
    bag_dir = write_bag(tmp_path / 'bag', 200, compression='none')
    path = mcap_file(bag_dir)
    data = bytearray(path.read_bytes())
    # Flip one byte inside the first chunk (the record after the magic and the header).
    (header_length,) = struct.unpack_from('<Q', data, 9)
    first_chunk = 8 + 9 + header_length
    assert data[first_chunk] == 0x06
    data[first_chunk + 600] ^= 0xFF
    path.write_bytes(bytes(data))
    contents = read_bag(bag_dir, verify_crc=True)
    assert any('CRC mismatch' in w for w in contents.warnings)
    states = contents['/joint_states']
    assert 0 < states.count < 200 and states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(200 - states.count, 200))


@pytest.mark.parametrize('compression', ['none', 'zstd'])
@pytest.mark.slow
def test_corrupt_bytes_never_crash_the_reader(tmp_path, compression):
    """Random byte flips and cuts: a result with warnings, or BagFormatError, nothing else."""
    data = mcap_file(write_bag(tmp_path / 'bag', 100, compression=compression,
                               flush_interval_s=0.1)).read_bytes()
    rng = np.random.default_rng(7)
    damaged = tmp_path / 'damaged.mcap'
    for trial in range(150):
        corrupt = bytearray(data)
        for _ in range(int(rng.integers(1, 6))):
            corrupt[int(rng.integers(8, len(corrupt)))] = int(rng.integers(0, 256))
        if trial % 3 == 0:
            corrupt = corrupt[:int(rng.integers(8, len(corrupt)))]
        damaged.write_bytes(bytes(corrupt))
        try:
            contents = read_bag(damaged, verify_crc=bool(trial % 2))
        except BagFormatError:
            continue
        for topic in contents.topics.values():
            for values in topic.fields.values():
                assert len(values) == topic.count == len(topic.log_time_ns)


# -- record-level cases of the mcap-library reader ----------------------------------------

OP_CHUNK, OP_MESSAGE_INDEX = 0x06, 0x07


def top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of every top-level record of a complete MCAP file, from the
    9-byte record prefix of the MCAP specification: an independent way to find where to
    cut or what to damage."""
    records, pos = [], 8
    while pos + 9 <= len(data) - 8:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        records.append((opcode, pos, pos + 9 + length))
        pos += 9 + length
    return records


def mcap_streamed_count(path: Path) -> int:
    """Messages mcap's own streaming reader yields before it stops at a cut."""
    count = 0
    with open(path, 'rb') as f:
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                count += 1
        except (EndOfFile, struct.error):
            pass
    return count


def assert_same_contents(got, want):
    assert got.counts == want.counts
    for topic, data in want.topics.items():
        np.testing.assert_array_equal(got[topic].log_time_ns, data.log_time_ns)
        assert got[topic].fields.keys() == data.fields.keys()
        for name, values in data.fields.items():
            np.testing.assert_array_equal(got[topic][name], values, err_msg=name)


@pytest.mark.parametrize('cut_at', ['chunk_end', 'first_index_end'])
def test_chunk_whose_message_index_was_cut_off_is_read_from_the_chunk(tmp_path, cut_at):
    bag_dir = write_bag(tmp_path / 'bag', 200, flush_interval_s=0.2, compression='lz4')
    data = mcap_file(bag_dir).read_bytes()
    records = top_level_records(data)
    chunks = [k for k, (opcode, *_) in enumerate(records) if opcode == OP_CHUNK]
    k = chunks[3]
    # Each chunk holds both topics: two message indexes follow it.
    assert [opcode for opcode, *_ in records[k + 1:k + 3]] == [OP_MESSAGE_INDEX] * 2
    end = records[k][2] if cut_at == 'chunk_end' else records[k + 1][2]
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:end])
    with_index = tmp_path / 'with_index.mcap'  # the same chunks, all indexes complete
    with_index.write_bytes(data[:records[k + 2][2]])

    contents = read_bag(cut)
    assert contents.truncated and not contents.warnings
    assert contents.message_count == mcap_streamed_count(cut) == mcap_streamed_count(
        with_index)
    assert_same_contents(contents, read_bag(with_index))
    states = contents['/joint_states']
    assert states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(states.count))


@pytest.mark.parametrize('damage', ['offset_shifted', 'offset_repeated', 'offset_past_end',
                                    'wrong_channel', 'length_cut'])
@pytest.mark.slow
def test_a_wrong_message_index_falls_back_to_the_chunk_itself(tmp_path, damage):
    bag_dir = write_bag(tmp_path / 'bag', 150, flush_interval_s=0.2)
    path = mcap_file(bag_dir)
    clean = read_bag(bag_dir)
    data = bytearray(path.read_bytes())
    damaged = 0
    for opcode, start, _end in top_level_records(bytes(data)):
        if opcode != OP_MESSAGE_INDEX:
            continue
        body = start + 9
        channel_id, pairs_length = struct.unpack_from('<HI', data, body)
        if pairs_length < 32:
            continue
        first, second = body + 6 + 8, body + 6 + 16 + 8  # offsets of entries 0 and 1
        if damage == 'offset_shifted':
            struct.pack_into('<Q', data, first, struct.unpack_from('<Q', data, first)[0] + 1)
        elif damage == 'offset_repeated':
            data[second:second + 8] = data[first:first + 8]
        elif damage == 'offset_past_end':
            struct.pack_into('<Q', data, second, 2**64 - 1)
        elif damage == 'wrong_channel':
            struct.pack_into('<H', data, body, 3 - channel_id)  # channels 1 and 2
        else:  # the index claims fewer entries than the chunk has
            struct.pack_into('<I', data, body + 2, pairs_length - 16)
        damaged += 1
    assert damaged > 5
    path.write_bytes(bytes(data))
    contents = read_bag(bag_dir)
    assert not contents.warnings
    assert_same_contents(contents, clean)
    assert all(topic.bulk_decoded for topic in contents.topics.values())


def test_a_malformed_record_costs_a_warning_not_the_rest_of_the_file(tmp_path):
    bag_dir = write_bag(tmp_path / 'bag', 200, flush_interval_s=0.2, compression='none')
    path = mcap_file(bag_dir)
    clean = read_bag(bag_dir)
    data = bytearray(path.read_bytes())
    chunks = [(start, end) for opcode, start, end in top_level_records(bytes(data))
              if opcode == OP_CHUNK]
    start, _ = chunks[2]
    first_log, last_log = struct.unpack_from('<QQ', data, start + 9)
    # A compression name longer than the record: the library cannot parse this chunk.
    struct.pack_into('<I', data, start + 9 + 28, 2**31)
    path.write_bytes(bytes(data))

    contents = read_bag(bag_dir)
    assert not contents.truncated
    assert [w for w in contents.warnings if 'malformed record' in w] == contents.warnings
    assert len(contents.warnings) == 1 and f'byte {start}' in contents.warnings[0]
    for topic, data_clean in clean.topics.items():
        outside = (data_clean.log_time_ns < first_log) | (data_clean.log_time_ns > last_log)
        assert 0 < outside.sum() < data_clean.count
        np.testing.assert_array_equal(contents[topic].log_time_ns,
                                      data_clean.log_time_ns[outside])
        for name, values in data_clean.fields.items():
            np.testing.assert_array_equal(contents[topic][name], values[outside])


@pytest.mark.slow
def test_library_and_numpy_parsing_of_message_indexes_agree(tmp_path, monkeypatch):
    from anat_control.bag import mcap_scan

    bag_dir = write_bag(tmp_path / 'bag', 120, flush_interval_s=0.1)
    data = mcap_file(bag_dir).read_bytes()
    cut = tmp_path / 'cut.mcap'
    for size in [len(data), *range(400, len(data), 397)]:
        cut.write_bytes(data[:size])
        monkeypatch.setattr(mcap_scan, 'LIBRARY_MESSAGE_INDEX', False)
        numpy_parsed = read_bag(cut)
        monkeypatch.setattr(mcap_scan, 'LIBRARY_MESSAGE_INDEX', True)
        library_parsed = read_bag(cut)
        assert numpy_parsed.message_count == mcap_streamed_count(cut), size
        assert numpy_parsed.truncated == library_parsed.truncated
        assert_same_contents(numpy_parsed, library_parsed)


def test_unsupported_chunk_compression_is_a_clear_error(tmp_path):
    bag_dir = write_bag(tmp_path / 'bag', 20, compression='zstd')
    path = mcap_file(bag_dir)
    data = bytearray(path.read_bytes())
    start = next(s for opcode, s, _ in top_level_records(bytes(data)) if opcode == OP_CHUNK)
    name = start + 9 + 28 + 4  # the compression name, after its u32 length
    assert data[name:name + 4] == b'zstd'
    data[name:name + 4] = b'brot'
    path.write_bytes(bytes(data))
    with pytest.raises(BagFormatError, match="unsupported chunk compression 'brot'"):
        read_bag(bag_dir)


def test_bag_of_two_files_reads_both_in_order(tmp_path):
    first = write_bag(tmp_path / 'first', 50)
    second = tmp_path / 'second'
    with BagWriter(second) as bag:
        bag.add_topic('/joint_states', JOINT_STATE, QOS_YAML)
        for i in range(50, 80):
            bag.write('/joint_states', joint_state(i, ('joint_1', 'joint_2', 'joint_3')),
                      T0_NS + i * PERIOD_NS)
    both = tmp_path / 'both'
    both.mkdir()
    shutil.copy(mcap_file(first), both / 'run_0.mcap')
    shutil.copy(mcap_file(second), both / 'run_1.mcap')
    contents = read_bag(both)
    assert contents.files == [both / 'run_0.mcap', both / 'run_1.mcap']
    assert contents.counts == {'/joint_states': 80, '/effort_controller/commands': 50}
    states = contents['/joint_states']
    assert states.bulk_decoded
    np.testing.assert_array_equal(states['position'][:, 0], np.arange(80))


def test_schema_redefining_builtin_time_costs_a_warning_not_the_read(tmp_path):
    from anat_control.bag.writer import message_definition

    msgdef, type_hash = message_definition(JOINT_STATE)
    damaged = msgdef.replace('MSG: builtin_interfaces/Time\nint32 sec\n',
                             'MSG: builtin_interfaces/Time\nint64 sec\n')
    assert damaged != msgdef
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/js', JOINT_STATE, QOS_YAML, msgdef=damaged,
                      type_description_hash=type_hash)
        for i in range(30):
            bag.write('/js', joint_state(i, ['a', 'b']), T0_NS + i * PERIOD_NS)
    contents = read_bag(path)
    assert any('do not fit together' in w for w in contents.warnings)
    states = contents['/js']
    assert states.count == 30 and states.bulk_decoded  # with Jazzy's definitions
    np.testing.assert_array_equal(states['position'][:, 1], np.arange(30) + 1)
