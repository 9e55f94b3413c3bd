"""Crash-tolerant rosbag2 writer (MCAP storage) for raw CDR messages.

A bag is a directory holding ``<name>_0.mcap`` and ``metadata.yaml``, laid out as rosbag2
(Jazzy, metadata version 9, ``storage_identifier: mcap``) writes it, so rosbags, the ``mcap``
package, Foxglove and ``ros2 bag`` can read it.

Crash safety is the point of this module. mcap's chunked writer holds the chunk in progress
in memory until it is full (1 MiB by default: about a minute of 100 Hz JointState), so a
``kill -9`` would lose that minute. :class:`BagWriter` closes the current chunk, with
``mcap.writer.Writer.flush()``, as soon as it spans ``flush_interval_s`` of log time or has
been open that long on the wall clock, and flushes the file. What a SIGKILL can lose is then
the open chunk (at most ``flush_interval_s`` old, plus the caller's polling period when
messages stop arriving: see :meth:`BagWriter.flush_if_due`). ``metadata.yaml`` is written at
start and rewritten on flushes (at most every ``metadata_interval_s``), so even a killed bag
has one listing its topics; the summary section and footer come only with :meth:`close`.
Readers that need the summary (rosbags, ``ros2 bag``) then refuse a killed bag;
:func:`anat_control.bag_reader.read_bag` reads it up to the cut.

No rclpy here: the writer is used by the recorder node and by offline tools and tests alike.
"""
from __future__ import annotations

from dataclasses import dataclass
import functools
import os
from pathlib import Path
import time

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
import yaml

ROSBAG2_METADATA_VERSION = 9
_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
# mcap < 1.2 has no public way to close a chunk early; without it we fall back to unchunked
# writing, where every message reaches the stream at once (bigger file, slower to index).
_CAN_CLOSE_CHUNK = callable(getattr(McapWriter, 'flush', None))
# C implementation of the YAML emitter when libyaml is there: metadata.yaml is rewritten
# while recording, so it should stay cheap.
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


@functools.lru_cache(maxsize=1)
def _jazzy_typestore():
    # Imported lazily and cached: building the store takes ~50 ms.
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def message_definition(type_name: str) -> tuple[str, str]:
    """Full ``ros2msg`` definition (with dependencies) and RIHS01 hash of a ROS 2 Jazzy type.

    Parameters
    ----------
    type_name : str
        For example ``'sensor_msgs/msg/JointState'``.

    Returns
    -------
    msgdef : str
        The text rosbag2 stores as the MCAP schema.
    type_hash : str
        ``'RIHS01_…'``, rosbag2's ``type_description_hash``.

    Raises
    ------
    KeyError
        If rosbags' Jazzy type store does not know the type.
    """
    store = _jazzy_typestore()
    if type_name not in store.fielddefs:
        store = _installed_typestore(type_name)
    msgdef, _ = store.generate_msgdef(type_name, ros_version=2)
    return msgdef, store.hash_rihs01(type_name)


def _nested_names(node) -> set:
    """The ``pkg/msg/Name`` type names anywhere in a rosbags field definition."""
    if isinstance(node, str):
        return {node} if '/msg/' in node else set()
    if isinstance(node, (tuple, list)):
        return set().union(*(_nested_names(item) for item in node)) if node else set()
    return set()


@functools.lru_cache(maxsize=32)
def _installed_typestore(type_name: str):
    """rosbags' Jazzy store plus ``type_name`` (and the types it uses that rosbags lacks),
    from the ``.msg`` files of the installed interface packages (``share/<pkg>/msg/`` under
    ``AMENT_PREFIX_PATH``): control_msgs, for instance, which rosbags does not ship."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    pending = [type_name]
    while pending:
        name = pending.pop()
        if name in types or name in store.fielddefs:
            continue
        package, _, message = name.partition('/msg/')
        found = [Path(prefix) / 'share' / package / 'msg' / f'{message}.msg'
                 for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                 if prefix]
        found = [path for path in found if path.is_file()]
        if not package or not message or not found:
            raise KeyError(
                f'message type {name!r} is neither in rosbags\' ROS 2 Jazzy type store nor '
                'installed (share/<package>/msg/ under AMENT_PREFIX_PATH); pass its '
                'definition as msgdef= (and type_description_hash=) to BagWriter.add_topic')
        parsed = get_types_from_msg(found[0].read_text(), name)
        types.update(parsed)
        pending.extend(_nested_names(parsed[name]))
    store.register(types)
    return store


@dataclass
class _Topic:
    channel_id: int
    type_name: str
    serialization: str
    offered_qos_yaml: str
    type_hash: str
    count: int = 0


class BagWriter:
    """Write raw CDR messages into a new rosbag2 directory with one MCAP file.

    Parameters
    ----------
    path_dir : str or Path
        Bag directory to create. It may exist only if it is empty (never overwritten).
    chunk_size : int
        Upper bound on a chunk's uncompressed size in bytes; chunks usually close earlier,
        on ``flush_interval_s``.
    flush_interval_s : float
        A chunk is closed and the file flushed once it spans this much log time or has been
        open this long on the wall clock, bounding what a crash loses.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    metadata_interval_s : float
        Minimum wall time between rewrites of the preliminary ``metadata.yaml`` (it is also
        rewritten when a topic is added, and finally on :meth:`close`).
    fsync : bool
        Also ``os.fsync`` on every flush: survives power loss, not only a killed process, at
        the cost of a disk sync every ``flush_interval_s``.

    Examples
    --------
    >>> with BagWriter('bags/run1') as bag:                      # doctest: +SKIP
    ...     bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState', qos_yaml)
    ...     bag.write('/joint_states', cdr_bytes, log_time_ns)
    """

    def __init__(
        self,
        path_dir: str | os.PathLike,
        chunk_size: int = 1024 * 1024,
        flush_interval_s: float = 0.5,
        compression: str = 'zstd',
        metadata_interval_s: float = 1.0,
        fsync: bool = False,
    ):
        if flush_interval_s <= 0:
            raise ValueError(f'flush_interval_s must be > 0, got {flush_interval_s}')
        if compression not in _COMPRESSIONS:
            raise ValueError(
                f'compression must be one of {sorted(_COMPRESSIONS)}, got {compression!r}'
            )
        self.path = Path(path_dir)
        if self.path.exists():
            if not self.path.is_dir():
                raise FileExistsError(f'bag path {self.path} exists and is not a directory')
            if any(self.path.iterdir()):
                raise FileExistsError(
                    f'bag directory {self.path} exists and is not empty; refusing to overwrite'
                )
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f'{self.path.name}_0.mcap'
        self.metadata_path = self.path / 'metadata.yaml'

        self._flush_interval_ns = int(flush_interval_s * 1e9)
        self._flush_interval_s = float(flush_interval_s)
        self._metadata_interval_s = float(metadata_interval_s)
        self._fsync = fsync
        self._topics: dict[str, _Topic] = {}
        self._schema_ids: dict[str, int] = {}
        self._message_count = 0
        self._first_log_ns: int | None = None
        self._last_log_ns: int | None = None
        # The chunk in progress: log time and wall time of its first message.
        self._chunk_first_log_ns: int | None = None
        self._chunk_opened_wall = 0.0
        self._metadata_written_wall = float('-inf')
        self._topics_changed = True
        self._closed = False

        self._file = open(self.mcap_path, 'wb')  # noqa: SIM115 (closed by close())
        self._mcap = McapWriter(
            self._file,
            chunk_size=chunk_size,
            compression=_COMPRESSIONS[compression],
            use_chunking=_CAN_CLOSE_CHUNK,
        )
        self._mcap.start(profile='ros2', library='anat_control.bag.writer (mcap-python)')
        self._file.flush()  # magic and header on disk: even an instantly killed bag reads
        self._write_metadata()

    # -- public API ---------------------------------------------------------------------

    def add_topic(
        self,
        topic: str,
        type_name: str,
        offered_qos_yaml: str = '',
        serialization: str = 'cdr',
        *,
        msgdef: str | None = None,
        type_description_hash: str | None = None,
    ) -> int:
        """Register a topic (an MCAP channel) before writing its messages.

        Parameters
        ----------
        topic : str
            Fully qualified topic name, e.g. ``'/joint_states'``.
        type_name : str
            ROS 2 type, e.g. ``'sensor_msgs/msg/JointState'``.
        offered_qos_yaml : str
            The publishers' offered QoS profiles as rosbag2 serialises them (a YAML list of
            mappings with history, depth, reliability, ...); ``''`` if unknown. Stored as the
            channel's ``offered_qos_profiles`` metadata, which the MCAP ros2 profile requires.
        serialization : str
            Message encoding; rosbag2 uses ``'cdr'``.
        msgdef, type_description_hash : str, optional
            Schema text and RIHS01 hash for types rosbags does not know; by default generated
            from rosbags' Jazzy type store.

        Returns
        -------
        int
            The MCAP channel id.
        """
        self._check_open()
        if topic in self._topics:
            known = self._topics[topic]
            if known.type_name != type_name:
                raise ValueError(
                    f'topic {topic!r} already added with type {known.type_name!r}, '
                    f'not {type_name!r}'
                )
            return known.channel_id
        if msgdef is None:
            msgdef, generated_hash = message_definition(type_name)
            type_description_hash = type_description_hash or generated_hash
        type_description_hash = type_description_hash or ''
        if type_name not in self._schema_ids:
            self._schema_ids[type_name] = self._mcap.register_schema(
                name=type_name, encoding='ros2msg', data=msgdef.encode()
            )
        channel_metadata = {'offered_qos_profiles': offered_qos_yaml}
        if type_description_hash:
            channel_metadata['topic_type_hash'] = type_description_hash
        channel_id = self._mcap.register_channel(
            topic=topic,
            message_encoding=serialization,
            schema_id=self._schema_ids[type_name],
            metadata=channel_metadata,
        )
        self._topics[topic] = _Topic(
            channel_id, type_name, serialization, offered_qos_yaml, type_description_hash
        )
        self._topics_changed = True
        return channel_id

    def write(
        self,
        topic: str,
        cdr_bytes: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_topic`.
        cdr_bytes : bytes
            The message as received (CDR with its 4-byte encapsulation header).
        log_time_ns : int
            Receive time in ns (rosbag2's ``recv_timestamp``).
        publish_time_ns : int, optional
            Send time in ns; defaults to ``log_time_ns``.
        """
        self._check_open()
        try:
            state = self._topics[topic]
        except KeyError:
            raise KeyError(
                f'topic {topic!r} was not added to the bag; call add_topic first'
            ) from None
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        state.count += 1
        self._mcap.add_message(
            channel_id=state.channel_id,
            log_time=log_time_ns,
            data=cdr_bytes,
            publish_time=publish_time_ns,
            sequence=state.count,
        )
        self._message_count += 1
        if self._first_log_ns is None:
            self._first_log_ns = self._last_log_ns = log_time_ns
        else:
            self._first_log_ns = min(self._first_log_ns, log_time_ns)
            self._last_log_ns = max(self._last_log_ns, log_time_ns)
        if self._chunk_first_log_ns is None:
            self._chunk_first_log_ns = log_time_ns
            self._chunk_opened_wall = time.monotonic()
        # abs(): sim time may jump backwards (a restarted /clock); that must not hold the chunk.
        elif (
            abs(log_time_ns - self._chunk_first_log_ns) >= self._flush_interval_ns
            or time.monotonic() - self._chunk_opened_wall >= self._flush_interval_s
        ):
            self.flush()

    def flush_if_due(self) -> bool:
        """Flush if the chunk in progress has been open for ``flush_interval_s`` (wall time).

        :meth:`write` checks this itself, but only when a message arrives. Call it from a
        timer (every ``flush_interval_s / 4`` or so) when messages may pause, so the last
        ones before a pause do not sit in memory.

        Returns
        -------
        bool
            Whether it flushed.
        """
        if self._closed or self._chunk_first_log_ns is None:
            return False
        if time.monotonic() - self._chunk_opened_wall < self._flush_interval_s:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the chunk in progress, push everything to the OS, refresh metadata.yaml."""
        self._check_open()
        if _CAN_CLOSE_CHUNK:
            self._mcap.flush()  # finalises the open chunk (and its message index)
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._chunk_first_log_ns = None
        now = time.monotonic()
        if self._topics_changed or now - self._metadata_written_wall >= self._metadata_interval_s:
            self._write_metadata()

    def close(self) -> None:
        """Write the summary and footer, close the file and write the final metadata.yaml.

        Safe to call twice.
        """
        if self._closed:
            return
        if _CAN_CLOSE_CHUNK:
            self._mcap.flush()
        # rosbag2 keeps a copy of metadata.yaml inside the MCAP (a Metadata record 'rosbag2'),
        # which lets tools rebuild the directory from the file alone.
        self._mcap.add_metadata(
            'rosbag2', {'serialized_metadata': self._dump_yaml(self._bagfile_information())}
        )
        self._mcap.finish()
        self._file.flush()
        if self._fsync:
            os.fsync(self._file.fileno())
        self._file.close()
        self._closed = True
        self._write_metadata()

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic (topics with none included)."""
        return {name: state.count for name, state in self._topics.items()}

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return self._message_count

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        # Close even on an exception: a clean footer keeps everything written so far readable.
        self.close()

    # -- internals ----------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {self.path} is closed')

    def _bagfile_information(self) -> dict:
        start = self._first_log_ns or 0
        duration = 0 if self._first_log_ns is None else self._last_log_ns - self._first_log_ns
        topics = []
        for name, state in self._topics.items():
            topics.append({
                'topic_metadata': {
                    'name': name,
                    'type': state.type_name,
                    'serialization_format': state.serialization,
                    'offered_qos_profiles': _qos_for_metadata(state.offered_qos_yaml),
                    'type_description_hash': state.type_hash,
                },
                'message_count': state.count,
            })
        return {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._message_count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_path.name],
            'files': [{
                'path': self.mcap_path.name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._message_count,
            }],
            'custom_data': None,
            'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
        }

    @staticmethod
    def _dump_yaml(data) -> str:
        return yaml.dump(data, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False)

    def _write_metadata(self) -> None:
        text = self._dump_yaml({'rosbag2_bagfile_information': self._bagfile_information()})
        # Write-then-rename: a kill in the middle leaves the previous metadata.yaml intact.
        tmp = self.metadata_path.with_name('.metadata.yaml.tmp')
        tmp.write_text(text, encoding='utf-8')
        os.replace(tmp, self.metadata_path)
        self._metadata_written_wall = time.monotonic()
        self._topics_changed = False


def _qos_for_metadata(offered_qos_yaml: str):
    """The channel's QoS string in the form metadata.yaml version 9 keeps it: a YAML list.

    rosbag2 (>= Jazzy, version 9) embeds the profiles as a structured list in metadata.yaml,
    while the MCAP channel metadata carries the same list serialised to a string.
    """
    if not offered_qos_yaml.strip():
        return []
    try:
        parsed = yaml.safe_load(offered_qos_yaml)
    except yaml.YAMLError:
        return offered_qos_yaml
    return parsed if isinstance(parsed, list) else offered_qos_yaml


__all__ = ['BagWriter', 'ROSBAG2_METADATA_VERSION', 'message_definition']
