"""Read a rosbag2 MCAP bag into numpy arrays, fast, even when the recorder was killed.

:func:`read_bag` takes a bag directory (``metadata.yaml`` + ``*.mcap``) or a bare ``.mcap``
and returns a :class:`BagContents`: per topic the type, message count, log times and the
numeric fields of the messages as arrays with one row per message, in log-time order.

How it stays fast (≥ 1e6 JointState/s where rosbags' per-message deserialisation does
~1e5/s):

* Records are located without parsing them one by one in Python. The message index that
  follows each chunk gives every message's offset; decompressed chunks are joined into one
  buffer and all record headers (channel, log time, length) are read with one numpy gather.
  Only what no index covers (schema/channel records inside chunks, a chunk whose index was
  cut off by a crash, unchunked files) is walked record by record.
* Messages of one topic whose CDR layout is identical (same length, same strings and
  sequence lengths: a JointState with fixed joint names, a Float64MultiArray of fixed size)
  are decoded together: the layout is computed once from the first message by a CDR walker
  driven by the type definition, every other message is checked to share the first one's
  non-numeric bytes, and each numeric field becomes a strided view of the stacked bytes.
  The first and last messages are also decoded with rosbags and must agree exactly.
  Anything else (varying names or lengths, big-endian CDR, unknown layouts) falls back to
  rosbags' per-message ``deserialize_cdr``, with the same field names in the result.

Crash tolerance: the file is read sequentially up to the last complete record, with no
need for the summary section or footer, so a bag cut by ``kill -9`` reads up to the cut
(:attr:`BagContents.truncated` tells).

Field names are dotted paths of the message definition: ``'position'``, ``'data'``,
``'header.stamp.sec'``, ``'layout.data_offset'``, ``'layout.dim[0].size'``. Every
``builtin_interfaces/Time`` or ``Duration`` at path ``p`` also gives ``p + '_ns'`` (int64
nanoseconds), e.g. ``'header.stamp_ns'`` and ``'clock_ns'``. Strings are not fields: they
are in :attr:`TopicData.first_message` (and :attr:`TopicData.messages` on the per-message
path), and :attr:`TopicData.joint_names` gives JointState names.

No rclpy here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import functools
import keyword
from pathlib import Path
import struct
import zlib

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
import yaml

MCAP_MAGIC = b'\x89MCAP0\r\n'
_OP_HEADER = 0x01
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_OP_DATA_END = 0x0F
_RECORD_PREFIX = 9  # opcode (1) + record length (8)
# A message record: prefix, channel_id u16, sequence u32, log_time u64, publish_time u64.
_MESSAGE_HEADER = _RECORD_PREFIX + 2 + 4 + 8 + 8
_PAD = 64  # zero bytes after the joined buffer: fixed-width windows never run off its end

_U16 = struct.Struct('<H').unpack_from
_U32 = struct.Struct('<I').unpack_from
_U64 = struct.Struct('<Q').unpack_from

_CDR_LE = b'\x00\x01'  # encapsulation id of plain little-endian CDR, what ROS 2 sends
_PRIMITIVE_DTYPES = {
    'bool': np.dtype(np.bool_),
    'byte': np.dtype(np.uint8),
    'char': np.dtype(np.uint8),
    'octet': np.dtype(np.uint8),
    'int8': np.dtype(np.int8),
    'uint8': np.dtype(np.uint8),
    'int16': np.dtype('<i2'),
    'uint16': np.dtype('<u2'),
    'int32': np.dtype('<i4'),
    'uint32': np.dtype('<u4'),
    'int64': np.dtype('<i8'),
    'uint64': np.dtype('<u8'),
    'float32': np.dtype('<f4'),
    'float64': np.dtype('<f8'),
}
_STRING_TYPES = {'string'}
_TIME_TYPES = {'builtin_interfaces/msg/Time', 'builtin_interfaces/msg/Duration'}
_NODE_BASE, _NODE_NAME, _NODE_ARRAY, _NODE_SEQUENCE = 1, 2, 3, 4  # rosbags' Nodetype values


class BagFormatError(ValueError):
    """The path exists but is not a bag this reader understands (not MCAP, sqlite3, ...)."""


@dataclass
class TopicData:
    """Everything read for one topic; arrays have one row per message, in log-time order.

    Attributes
    ----------
    topic, type_name : str
    count : int
        Messages read.
    log_time_ns, publish_time_ns : (K,) int64 ndarray
        Receive and send times recorded with each message.
    fields : dict of str to ndarray
        Numeric fields by dotted path (see the module docstring): shape (K,) for scalars,
        (K, n) for arrays and sequences. Per-message decoding pads sequences whose length
        varies with NaN (and then uses float64).
    first_message : object or None
        The first message deserialised by rosbags (strings, names, frame_id).
    messages : list or None
        All messages deserialised by rosbags, only when the per-message path was taken.
    bulk_decoded : bool
        Whether the fast bulk decoder produced ``fields``.
    offered_qos_profiles : str
        The channel's ``offered_qos_profiles`` metadata (YAML text).
    decode_error : str or None
        Why ``fields`` is empty although there are messages (unknown type, bad CDR).
    dropped : int
        Messages that rosbags could not deserialise either (corrupt data): left out of
        ``count`` and of every array.
    """

    topic: str
    type_name: str
    count: int
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    first_message: object | None = None
    messages: list | None = None
    bulk_decoded: bool = False
    offered_qos_profiles: str = ''
    decode_error: str | None = None
    dropped: int = 0

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            raise KeyError(
                f'{self.topic} ({self.type_name}) has no field {name!r}; '
                f'fields: {sorted(self.fields)}'
                + (f' (decode error: {self.decode_error})' if self.decode_error else '')
            ) from None

    @property
    def stamp_ns(self) -> np.ndarray | None:
        """``header.stamp`` in int64 ns, or None for types without a header."""
        return self.fields.get('header.stamp_ns')

    @property
    def joint_names(self) -> list[str] | None:
        """JointState names when every message has the same ones, else None."""
        if self.first_message is None or not hasattr(self.first_message, 'name'):
            return None
        names = list(self.first_message.name)
        if self.messages is not None and any(list(m.name) != names for m in self.messages):
            return None
        return names


@dataclass
class BagContents:
    """What :func:`read_bag` found.

    Attributes
    ----------
    path : Path
        The path given.
    files : list of Path
        The MCAP files read, in order.
    topics : dict of str to TopicData
        Every topic with a channel in the bag, also those without messages.
    truncated : bool
        A file ended before its data-end record (recorder killed, disk full): everything
        up to the last complete record was read. A file cut later, inside its summary
        section, has all its messages and does not count as truncated.
    metadata : dict or None
        ``rosbag2_bagfile_information`` from ``metadata.yaml``, when there is one.
    warnings : list of str
        Problems that did not stop reading (a corrupt chunk, an unparseable schema, ...).
    """

    path: Path
    files: list[Path]
    topics: dict[str, TopicData]
    truncated: bool
    metadata: dict | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def counts(self) -> dict[str, int]:
        """Messages read per topic."""
        return {name: data.count for name, data in self.topics.items()}

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())

    def __getitem__(self, topic: str) -> TopicData:
        try:
            return self.topics[topic]
        except KeyError:
            raise KeyError(
                f'bag {self.path} has no topic {topic!r}; topics: {sorted(self.topics)}'
            ) from None

    def __contains__(self, topic: object) -> bool:
        return topic in self.topics

    def summary(self) -> str:
        """One line per topic: message count, type and how it was decoded."""
        lines = [
            f'{self.path}: {self.message_count} messages'
            + (' (truncated file: read up to the cut)' if self.truncated else '')
        ]
        for name, data in sorted(self.topics.items()):
            how = 'bulk' if data.bulk_decoded else ('per-message' if data.fields else '-')
            lines.append(f'  {name}: {data.count} ({data.type_name}, {how})')
        return '\n'.join(lines)


def read_bag(path, *, topics=None, bulk: bool = True, verify_crc: bool = False
             ) -> BagContents:
    """Read a bag directory or a bare ``.mcap`` file, truncated or not.

    Parameters
    ----------
    path : str or Path
        A rosbag2 directory with MCAP storage, or one ``.mcap`` file.
    topics : iterable of str, optional
        Decode only these topics (the others are still counted, with log times).
    bulk : bool
        Use the bulk decoder where the layout allows; ``False`` forces rosbags'
        per-message deserialisation (for comparisons).
    verify_crc : bool
        Check each chunk's CRC-32 and skip (with a warning) chunks that fail: catches
        corruption inside compressed data, at ~20 % more read time.

    Returns
    -------
    BagContents

    Raises
    ------
    FileNotFoundError
        The path does not exist, or metadata.yaml lists files that are not there.
    BagFormatError
        Not an MCAP file, a directory without one, or a storage rosbag2 other than mcap.
    """
    path = Path(path)
    files, metadata, warnings = _resolve_files(path)
    wanted = None if topics is None else set(topics)
    scans = []
    segments = _Segments()
    for index, file_path in enumerate(files):
        scans.append(_scan_file(file_path, index, segments))
    located = _locate_messages(segments, scans, verify_crc)
    for scan in scans:
        warnings.extend(scan.warnings)
    warnings.extend(located.warnings)
    topic_data = _decode_topics(located, scans, wanted, bulk, warnings)
    return BagContents(
        path=path,
        files=files,
        topics=topic_data,
        truncated=any(scan.truncated for scan in scans),
        metadata=metadata,
        warnings=warnings,
    )


# -- finding the files --------------------------------------------------------------------


def _resolve_files(path: Path) -> tuple[list[Path], dict | None, list[str]]:
    if not path.exists():
        raise FileNotFoundError(f'bag {path} does not exist')
    warnings: list[str] = []
    if not path.is_dir():
        return [path], None, warnings
    info = None
    metadata_path = path / 'metadata.yaml'
    if metadata_path.is_file():
        try:
            info = yaml.safe_load(metadata_path.read_text())['rosbag2_bagfile_information']
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            warnings.append(f'{metadata_path} unreadable ({exc}); using the .mcap files')
            info = None
    files: list[Path] = []
    if info:
        storage = info.get('storage_identifier')
        if storage and storage != 'mcap':
            raise BagFormatError(
                f'bag {path} uses storage {storage!r}; only mcap bags are supported'
            )
        if info.get('compression_mode') == 'file':
            raise BagFormatError(f'bag {path} is file-compressed; decompress it first')
        files = [path / name for name in info.get('relative_file_paths') or []]
        missing = [f for f in files if not f.exists()]
        if missing:
            raise FileNotFoundError(
                f'bag {path}: metadata.yaml lists files that do not exist: '
                + ', '.join(str(f) for f in missing)
            )
    if not files:
        files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'bag directory {path} holds no .mcap file')
    return files, info, warnings


# -- pass 1: top-level records of each file -----------------------------------------------


@dataclass
class _Schema:
    name: str
    encoding: str
    text: str


@dataclass
class _Channel:
    topic: str
    schema_id: int
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class _FileScan:
    path: Path
    truncated: bool = True
    schemas: dict[int, _Schema] = field(default_factory=dict)
    channels: dict[int, _Channel] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


@dataclass
class _Segment:
    """A run of records: a chunk (compressed or not) or the top-level messages of a file."""

    source: object  # the file's bytes, or the joined top-level message records
    start: int
    length: int
    compression: str
    size: int  # uncompressed
    file_index: int
    where: str
    crc: int = 0  # CRC-32 of the uncompressed records; 0 = not given


class _Segments:
    """Record sections to be decompressed side by side into one buffer, with the message
    offsets already known in them (from message indexes)."""

    def __init__(self):
        self.segments: list[_Segment] = []
        # Pairs of arrays: segment number, offset of a message record inside that segment.
        self.known: list[tuple[np.ndarray, np.ndarray]] = []

    def add(self, segment: _Segment) -> int:
        self.segments.append(segment)
        return len(self.segments) - 1

    def join(self, warnings: list[str], verify_crc: bool = False
             ) -> tuple[bytearray, np.ndarray, np.ndarray]:
        """The records of all segments, back to back (plus zero padding), in a buffer
        allocated once: decompressing in place avoids joining a copy of everything."""
        sizes = np.array([s.size for s in self.segments], dtype=np.int64)
        bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        buffer = bytearray(int(bounds[-1]) + _PAD)
        view = memoryview(buffer)
        decompress = _Decompressor()
        for segment, start in zip(self.segments, bounds[:-1].tolist(), strict=True):
            records = memoryview(segment.source)[segment.start:segment.start + segment.length]
            try:
                if segment.compression == '':
                    view[start:start + segment.size] = records
                else:
                    view[start:start + segment.size] = decompress(
                        segment.compression, records, segment.size)
            except BagFormatError:
                raise
            except Exception as exc:  # left zero: its messages are lost, not the others
                warnings.append(f'{segment.where}: chunk unreadable ({exc})')
                continue
            if verify_crc and segment.crc and segment.crc != zlib.crc32(
                    view[start:start + segment.size]):
                view[start:start + segment.size] = bytes(segment.size)
                warnings.append(f'{segment.where}: chunk CRC mismatch; its messages skipped')
        file_index = np.array([s.file_index for s in self.segments], dtype=np.int64)
        self.segments.clear()  # drop the references to the files' bytes
        return buffer, bounds, file_index


def _string(buf, pos: int) -> tuple[str, int]:
    (length,) = _U32(buf, pos)
    start = pos + 4
    return bytes(buf[start:start + length]).decode('utf-8'), start + length


def _parse_definition(opcode: int, buf, body: int, end: int, scan: _FileScan) -> None:
    """Parse a schema or channel record, confined to its own bytes; a malformed one costs a
    warning (its topic then has no type), not the whole read."""
    record = memoryview(buf)[body:end]
    try:
        if opcode == _OP_SCHEMA:
            _parse_schema(record, 0, scan)
        else:
            _parse_channel(record, 0, scan)
    except (struct.error, UnicodeDecodeError) as exc:
        scan.warnings.append(f'{scan.path}: malformed schema/channel record ({exc})')


def _parse_schema(buf, pos: int, scan: _FileScan) -> None:
    (schema_id,) = _U16(buf, pos)
    name, pos = _string(buf, pos + 2)
    encoding, pos = _string(buf, pos)
    (length,) = _U32(buf, pos)
    text = bytes(buf[pos + 4:pos + 4 + length]).decode('utf-8', errors='replace')
    scan.schemas[schema_id] = _Schema(name, encoding, text)


def _parse_channel(buf, pos: int, scan: _FileScan) -> None:
    channel_id, schema_id = struct.unpack_from('<HH', buf, pos)
    topic, pos = _string(buf, pos + 4)
    message_encoding, pos = _string(buf, pos)
    (map_length,) = _U32(buf, pos)
    pos += 4
    end = pos + map_length
    metadata = {}
    while pos < end:
        key, pos = _string(buf, pos)
        metadata[key], pos = _string(buf, pos)
    scan.channels[channel_id] = _Channel(topic, schema_id, message_encoding, metadata)


_DECOMPRESSIONS = ('', 'zstd', 'lz4')
_MAX_CHUNK = 1 << 32  # a larger uncompressed size is a corrupt header, not a chunk


class _Decompressor:
    def __init__(self):
        self._zstd = None

    def __call__(self, compression: str, data, size: int) -> bytes:
        if compression == 'zstd':
            if self._zstd is None:
                import zstandard

                self._zstd = zstandard.ZstdDecompressor()
            return self._zstd.decompress(data, max_output_size=size)
        if compression == 'lz4':
            import lz4.frame

            return lz4.frame.decompress(data)
        raise BagFormatError(f'unsupported chunk compression {compression!r}')


def _scan_file(path: Path, file_index: int, segments: _Segments) -> _FileScan:
    """Walk the top-level records: collect schemas, channels, chunks (decompressed later,
    all into one buffer) and their message indexes; stop at the footer or at the first
    incomplete record."""
    data = path.read_bytes()
    if len(data) == 0:
        raise BagFormatError(f'{path} is empty, not an MCAP file')
    if data[:8] != MCAP_MAGIC:
        hint = ' (a sqlite3 .db3 bag? only mcap is supported)' if data[:6] == b'SQLite' else ''
        raise BagFormatError(f'{path} is not an MCAP file: no MCAP magic bytes{hint}')
    scan = _FileScan(path)
    top_level_parts: list[bytes] = []
    top_level_offsets: list[int] = []
    top_level_size = 0
    indexed_segment = None  # the chunk whose message indexes may follow
    # Message indexes found: (segment, file position of the first (log_time, offset) pair,
    # number of pairs); their offsets are read all at once after the walk.
    index_segment, index_start, index_count = [], [], []
    pos, size = len(MCAP_MAGIC), len(data)
    while pos + _RECORD_PREFIX <= size:
        opcode = data[pos]
        (length,) = _U64(data, pos + 1)
        body = pos + _RECORD_PREFIX
        end = body + length
        if end > size:
            break  # cut inside this record
        if opcode == _OP_CHUNK:
            indexed_segment = None
            try:
                (uncompressed_size,) = _U64(data, body + 16)
                (uncompressed_crc,) = _U32(data, body + 24)
                compression, records_pos = _string(data, body + 28)
                (records_length,) = _U64(data, records_pos)
            except (struct.error, UnicodeDecodeError) as exc:
                scan.warnings.append(f'{path}: malformed chunk at byte {pos} ({exc}); stopped')
                break
            records_pos += 8
            if compression not in _DECOMPRESSIONS:
                raise BagFormatError(f'{path}: unsupported chunk compression {compression!r}')
            if records_pos + records_length > end or uncompressed_size > _MAX_CHUNK or (
                    compression == '' and uncompressed_size != records_length):
                scan.warnings.append(f'{path}: chunk at byte {pos} is malformed; skipped')
            else:
                indexed_segment = segments.add(_Segment(
                    data, records_pos, records_length, compression, uncompressed_size,
                    file_index, f'{path} byte {pos}', uncompressed_crc))
        elif opcode == _OP_MESSAGE_INDEX:
            if indexed_segment is not None:
                (pairs_length,) = _U32(data, body + 2)
                index_segment.append(indexed_segment)
                index_start.append(body + 6)
                index_count.append(max(0, min(pairs_length, length - 6)) // 16)
        else:
            indexed_segment = None
            if opcode == _OP_MESSAGE:
                top_level_offsets.append(top_level_size)
                top_level_parts.append(data[pos:end])
                top_level_size += end - pos
            elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                _parse_definition(opcode, data, body, end, scan)
            elif opcode == _OP_DATA_END:
                # Complete file. Read on through the summary: it repeats schemas and
                # channels, among them those of topics that never had a message.
                scan.truncated = False
            elif opcode == _OP_FOOTER:
                scan.truncated = False
                break
            elif opcode == _OP_HEADER:
                try:
                    profile, _ = _string(memoryview(data)[body:end], 0)
                except (struct.error, UnicodeDecodeError):
                    profile = '<malformed header>'
                if profile != 'ros2':
                    scan.warnings.append(f'{path}: MCAP profile {profile!r}, not ros2')
        pos = end
    if index_count:
        counts = np.asarray(index_count, dtype=np.int64)
        first = np.cumsum(counts) - counts
        pair = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(first, counts)
        # The offset is the second u64 of each 16-byte (log_time, offset) pair.
        where = np.repeat(np.asarray(index_start, dtype=np.int64), counts) + 16 * pair + 8
        offsets = _gather(np.frombuffer(data, dtype=np.uint8), where, 8).view('<u8')[:, 0]
        segments.known.append((np.repeat(np.asarray(index_segment), counts), offsets))
    if top_level_parts:  # unchunked file: its messages become one segment of their own
        joined = b''.join(top_level_parts)
        segment = segments.add(
            _Segment(joined, 0, len(joined), '', len(joined), file_index, str(path)))
        offsets = np.asarray(top_level_offsets, dtype=np.int64)
        segments.known.append((np.full(len(offsets), segment), offsets))
    return scan


# -- pass 2: every message record in the joined buffer ------------------------------------


@dataclass
class _Located:
    buffer: bytearray
    u8: np.ndarray
    offsets: np.ndarray        # record start of every message, in file order
    file_index: np.ndarray
    channel_id: np.ndarray
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray
    data_length: np.ndarray
    warnings: list[str]


def _gather(u8: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """Rows ``u8[s:s + width]`` for every s in starts, as a (len(starts), width) copy."""
    return sliding_window_view(u8, width)[starts]


def _field(rows: np.ndarray, start: int, dtype: str) -> np.ndarray:
    width = np.dtype(dtype).itemsize
    return np.ascontiguousarray(rows[:, start:start + width]).view(dtype)[:, 0]


def _locate_messages(segments: _Segments, scans: list[_FileScan], verify_crc: bool
                     ) -> _Located:
    warnings: list[str] = []
    buffer, bounds, segment_file = segments.join(warnings, verify_crc)
    total = int(bounds[-1])
    u8 = np.frombuffer(buffer, dtype=np.uint8)

    known = _sorted_unique(_concatenate_known(segments.known, bounds, total))
    known, ends, header, segment = _validated_index(u8, known, bounds, total)

    # Whatever the message indexes do not cover: walk it record by record.
    found = _walk_gaps(buffer, known, ends, bounds, segment_file, scans, warnings)
    offsets = known
    if found:
        found = np.asarray(found, dtype=np.int64)
        offsets = np.concatenate([known, found])
        order = np.argsort(offsets, kind='stable')
        offsets = offsets[order]
        header = np.concatenate([header, _gather(u8, found, _MESSAGE_HEADER)])[order]
        segment = np.concatenate(
            [segment, np.searchsorted(bounds, found, side='right') - 1])[order]
    return _Located(
        buffer=buffer,
        u8=u8,
        offsets=offsets,
        file_index=segment_file[segment] if len(offsets) else np.zeros(0, np.int64),
        channel_id=_field(header, 9, '<u2').astype(np.int64),
        log_time_ns=_field(header, 15, '<u8').astype(np.int64),
        publish_time_ns=_field(header, 23, '<u8').astype(np.int64),
        data_length=(_field(header, 1, '<u8') - (_MESSAGE_HEADER - _RECORD_PREFIX))
        .astype(np.int64),
        warnings=warnings,
    )


def _concatenate_known(known, bounds, total) -> np.ndarray:
    if not known:
        return np.zeros(0, np.int64)
    segment = np.concatenate([k[0] for k in known]).astype(np.int64)
    offsets = np.concatenate([k[1] for k in known])
    # An index entry pointing past its chunk is garbage; clip so the sum cannot overflow,
    # validation then rejects it.
    offsets = np.minimum(offsets, np.uint64(total)).astype(np.int64)
    return offsets + bounds[segment]


def _sorted_unique(values: np.ndarray) -> np.ndarray:
    # Sort-based: numpy's hash-based np.unique is several times slower on ~1e5 offsets.
    values = np.sort(values)
    if len(values) > 1:
        values = values[np.concatenate([[True], values[1:] != values[:-1]])]
    return values


def _validated_index(u8, known, bounds, total):
    """Drop index entries of any segment whose index does not describe message records
    that fit in it without overlapping; those segments are then walked instead."""
    while len(known):
        # An offset at or past the end (a corrupt index) still gets a segment, the last.
        segment = np.minimum(np.searchsorted(bounds, known, side='right') - 1, len(bounds) - 2)
        in_range = known <= total - _MESSAGE_HEADER
        safe = np.where(in_range, known, 0)
        header = _gather(u8, safe, _MESSAGE_HEADER)
        length = _field(header, 1, '<u8')
        ends = safe + _RECORD_PREFIX + np.minimum(length, np.uint64(total)).astype(np.int64)
        good = (
            in_range
            & (header[:, 0] == _OP_MESSAGE)
            & (length >= _MESSAGE_HEADER - _RECORD_PREFIX)
            & (ends <= bounds[segment + 1])
        )
        good[:-1] &= known[1:] >= ends[:-1]  # overlapping records: not a real index
        if good.all():
            return known, ends, header, segment
        known = known[~np.isin(segment, segment[~good])]
    empty = np.zeros(0, np.int64)
    return empty, empty, np.zeros((0, _MESSAGE_HEADER), np.uint8), empty


def _walk_gaps(buffer, known, ends, bounds, segment_file, scans, warnings) -> list[int]:
    # Zero-length sentinels at every segment boundary make "segment start to first message"
    # and "last message to segment end" ordinary gaps between neighbours; they sort first
    # at equal offsets so a message starting on a boundary leaves no false gap.
    starts = np.concatenate([bounds, known])
    stops = np.concatenate([bounds, ends])
    order = np.lexsort((np.concatenate([np.zeros(len(bounds)), np.ones(len(known))]), starts))
    starts, stops = starts[order], stops[order]
    gap = np.nonzero(starts[1:] > stops[:-1])[0]
    found: list[int] = []
    for gap_start, gap_stop in zip(stops[gap].tolist(), starts[gap + 1].tolist(), strict=True):
        segment = int(np.searchsorted(bounds, gap_start, side='right') - 1)
        scan = scans[int(segment_file[segment])]
        pos = gap_start
        while pos + _RECORD_PREFIX <= gap_stop:
            opcode = buffer[pos]
            (length,) = _U64(buffer, pos + 1)
            end = pos + _RECORD_PREFIX + length
            if end > gap_stop:
                break
            body = pos + _RECORD_PREFIX
            if opcode == _OP_MESSAGE and length >= _MESSAGE_HEADER - _RECORD_PREFIX:
                found.append(pos)
            elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                _parse_definition(opcode, buffer, body, end, scan)
            pos = end
        if pos != gap_stop:
            warnings.append(
                f'{scan.path}: {gap_stop - pos} bytes inside a chunk are not whole records'
            )
    return found


# -- pass 3: decoding ---------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _jazzy_typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@functools.lru_cache(maxsize=256)
def _parse_schema_text(name: str, encoding: str, text: str):
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    if encoding == 'ros2msg':
        return get_types_from_msg(text, name)
    if encoding == 'ros2idl':
        return get_types_from_idl(text)
    raise BagFormatError(f'schema encoding {encoding!r} of {name!r} is not supported')


def _typestore_for(schemas: list[_Schema], warnings: list[str]):
    """rosbags' Jazzy store, extended by (or, on a conflict, replaced with) the schemas
    stored in the bag, so types rosbags does not ship still decode."""
    base = _jazzy_typestore()
    parsed: dict = {}
    for schema in schemas:
        if not schema.text.strip():
            continue
        try:
            parsed.update(_parse_schema_text(schema.name, schema.encoding, schema.text))
        except Exception as exc:  # a bad schema only costs that topic its decoding
            warnings.append(f'schema {schema.name!r} could not be parsed ({exc})')
    new = {name: definition for name, definition in parsed.items()
           if name not in base.fielddefs}
    conflicting = [
        name for name, definition in parsed.items()
        if name in base.fielddefs and not _same_fields(base.fielddefs[name], definition)
    ]
    if not new and not conflicting:
        return base
    from rosbags.typesys import Stores, get_typestore

    if conflicting:
        warnings.append(
            'bag defines ' + ', '.join(conflicting) + ' differently from ROS 2 Jazzy; '
            'decoding with the bag\'s definitions'
        )
        store = get_typestore(Stores.EMPTY)
        store.register(parsed)
    else:
        store = get_typestore(Stores.ROS2_JAZZY)
        store.register(new)
    return store


def _same_fields(have, new) -> bool:
    return [(n.lower(), d) for n, d in have[1]] == [(n.lower(), d) for n, d in new[1]]


def _decode_topics(located: _Located, scans, wanted, bulk, warnings) -> dict[str, TopicData]:
    # Every (file, channel) maps onto a topic key; channels of one topic merge.
    channel_topic: dict[tuple[int, int], tuple[str, str, _Channel | None]] = {}
    for file_index, scan in enumerate(scans):
        for channel_id, channel in scan.channels.items():
            schema = scan.schemas.get(channel.schema_id)
            channel_topic[(file_index, channel_id)] = (
                channel.topic, schema.name if schema else '', channel)
    keys = located.file_index * 65536 + located.channel_id
    present = np.bincount(keys) if len(keys) else np.zeros(0, np.int64)
    unique_keys = np.nonzero(present)[0]
    rank = np.zeros(len(present), dtype=np.int64)
    rank[unique_keys] = np.arange(len(unique_keys))
    message_key = rank[keys]

    topic_names: dict[str, tuple[str, _Channel | None]] = {}
    key_topic = []
    for key in unique_keys.tolist():
        entry = channel_topic.get((key // 65536, key % 65536))
        if entry is None:
            name, type_name, channel = f'<unknown channel {key % 65536}>', '', None
            warnings.append(f'messages on channel {key % 65536} whose channel record is lost')
        else:
            name, type_name, channel = entry
        key_topic.append(_topic_key(name, type_name, topic_names, channel))
    for name, type_name, channel in channel_topic.values():
        _topic_key(name, type_name, topic_names, channel)

    topic_list = list(topic_names)
    topic_code = np.array([topic_list.index(k) for k in key_topic], dtype=np.int64)
    message_topic = topic_code[message_key] if len(keys) else np.zeros(0, np.int64)
    order = np.argsort(message_topic, kind='stable')
    counts = np.bincount(message_topic, minlength=len(topic_list))
    splits = np.split(order, np.cumsum(counts)[:-1]) if topic_list else []

    store = _typestore_for([s for scan in scans for s in scan.schemas.values()], warnings)
    result = {}
    for key, rows in zip(topic_list, splits, strict=True):
        type_name, channel = topic_names[key]
        result[key] = _decode_topic(
            key, type_name, channel, rows, located, store,
            bulk=bulk, decode=wanted is None or key in wanted,
        )
        if result[key].dropped:
            warnings.append(f'{key}: {result[key].dropped} corrupt messages left out')
        if result[key].decode_error:
            warnings.append(f'{key}: {result[key].decode_error}')
    return result


def _topic_key(name, type_name, topic_names, channel) -> str:
    known = topic_names.get(name)
    if known is None or known[0] == type_name:
        topic_names.setdefault(name, (type_name, channel))
        return name
    key = f'{name}:{type_name}'  # same topic name, another type: keep them apart
    topic_names.setdefault(key, (type_name, channel))
    return key


def _decode_topic(name, type_name, channel, rows, located: _Located, store, *, bulk, decode):
    log_time = located.log_time_ns[rows]
    if len(log_time) > 1 and np.any(np.diff(log_time) < 0):
        rows = rows[np.argsort(log_time, kind='stable')]
        log_time = located.log_time_ns[rows]
    data = TopicData(
        topic=name,
        type_name=type_name,
        count=len(rows),
        log_time_ns=log_time,
        publish_time_ns=located.publish_time_ns[rows],
        offered_qos_profiles=channel.metadata.get('offered_qos_profiles', '') if channel else '',
    )
    if not decode or not len(rows):
        return data
    if channel is not None and channel.message_encoding != 'cdr':
        data.decode_error = f'message encoding {channel.message_encoding!r} is not cdr'
        return data
    if type_name not in store.fielddefs:
        data.decode_error = f'type {type_name!r} unknown (no schema in the bag, not in Jazzy)'
        return data
    data_offsets = located.offsets[rows] + _MESSAGE_HEADER
    lengths = located.data_length[rows]
    try:
        if bulk and _decode_bulk(data, store, located.u8, data_offsets, lengths):
            return data
        _decode_each(data, store, located.buffer, data_offsets, lengths)
    except (KeyError, TypeError, ValueError, struct.error) as exc:
        # A type definition that does not hold together (a corrupt or partial schema in the
        # bag): this topic cannot be decoded, the others can.
        data.fields, data.messages, data.first_message = {}, None, None
        data.bulk_decoded = False
        data.decode_error = f'cannot decode {type_name!r}: {type(exc).__name__}: {exc}'
    return data


# -- the layout of one CDR message --------------------------------------------------------


class _LayoutError(Exception):
    """The message does not fit a fixed layout the bulk decoder can use."""


@dataclass
class _Layout:
    leaves: list  # (path, byte offset in the message, dtype, shape)
    times: list   # paths of builtin_interfaces Time/Duration fields
    structural: np.ndarray  # bool per byte: encodes strings/lengths, must match across rows


def _cdr_layout(store, type_name: str, raw: bytes) -> _Layout:
    """Walk one little-endian CDR message as rosbags' deserialiser does (alignment relative
    to the byte after the 4-byte encapsulation header; a sequence's elements are aligned
    only when there are some) and note where each numeric field lies."""
    if len(raw) < 4 or raw[:2] != _CDR_LE:
        raise _LayoutError('not little-endian plain CDR')
    body = memoryview(raw)[4:]
    leaves: list = []
    times: list = []
    structural = np.ones(len(raw), dtype=bool)
    padding: list = []

    def align(pos: int, size: int) -> int:
        aligned = (pos + size - 1) & -size
        if aligned > pos:
            padding.append((pos, aligned))
        return aligned

    def take(pos: int, size: int) -> None:
        if pos + size > len(body):
            raise _LayoutError('message shorter than its layout')

    def count_at(pos: int) -> tuple[int, int]:
        pos = align(pos, 4)
        take(pos, 4)
        return _U32(body, pos)[0], pos + 4

    def skip_string(pos: int) -> int:
        length, pos = count_at(pos)
        take(pos, length)
        return pos + length

    def numeric(path, base, pos, shape):
        dtype = _PRIMITIVE_DTYPES.get(base)
        if dtype is None:
            raise _LayoutError(f'unsupported primitive {base!r}')
        n = int(np.prod(shape)) if shape else 1
        if n:
            pos = align(pos, dtype.itemsize)
        take(pos, dtype.itemsize * n)
        leaves.append((path, pos + 4, dtype, shape))
        return pos + dtype.itemsize * n

    def walk_type(name: str, prefix: str, pos: int) -> int:
        if name in _TIME_TYPES:
            times.append(prefix[:-1])
        for field_name, (node, args) in store.fielddefs[name][1]:
            pos = walk_field(prefix + field_name, node, args, pos)
        return pos

    def walk_field(path, node, args, pos) -> int:
        if node == _NODE_BASE:
            base = args[0]
            if base in _STRING_TYPES:
                return skip_string(pos)
            return numeric(path, base, pos, ())
        if node == _NODE_NAME:
            return walk_type(args, path + '.', pos)
        (sub_node, sub_args), length = args
        if node == _NODE_SEQUENCE:
            length, pos = count_at(pos)
        elif node != _NODE_ARRAY:
            raise _LayoutError(f'unknown node type {node}')
        if sub_node == _NODE_BASE and sub_args[0] not in _STRING_TYPES:
            return numeric(path, sub_args[0], pos, (length,))
        for i in range(length):
            pos = walk_field(f'{path}[{i}]', sub_node, sub_args, pos)
        return pos

    end = walk_type(type_name, '', 0)
    if not 0 <= len(body) - end <= 3:
        raise _LayoutError('message longer than its layout')
    for _path, offset, dtype, shape in leaves:
        structural[offset:offset + dtype.itemsize * (int(np.prod(shape)) if shape else 1)] = 0
    for start, stop in padding:  # padding carries nothing: it may differ between messages
        structural[start + 4:stop + 4] = False
    structural[2:4] = False  # encapsulation options (padding count)
    structural[4 + end:] = False
    return _Layout(leaves, times, structural)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start/stop of each run of True in a 1-d bool array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.nonzero(edges == 1)[0].tolist(), np.nonzero(edges == -1)[0].tolist()
    return list(zip(starts, stops, strict=True))


def _decode_bulk(data: TopicData, store, u8, data_offsets, lengths) -> bool:
    length = int(lengths[0])
    if not np.all(lengths == length):
        return False
    first = bytes(u8[data_offsets[0]:data_offsets[0] + length])
    try:
        layout = _cdr_layout(store, data.type_name, first)
    except _LayoutError:
        return False
    # Gather whole 8-byte words per message so the structural comparison runs on uint64,
    # 8x fewer elements than bytes (the zero padding after the buffer covers the overrun).
    width = -(-length // 8) * 8
    rows = _gather(u8, data_offsets, width)
    words = rows.view('<u8')
    mask = np.zeros(width, dtype=np.uint8)
    mask[:length] = np.where(layout.structural, 0xFF, 0)
    mask = mask.view('<u8')
    checked = np.nonzero(mask)[0]
    if ((words[:, checked] ^ words[0, checked]) & mask[checked]).any():
        return False
    fields = {}
    for path, offset, dtype, shape in layout.leaves:
        width = dtype.itemsize * (int(np.prod(shape)) if shape else 1)
        values = np.ascontiguousarray(rows[:, offset:offset + width]).view(dtype)
        fields[path] = values.reshape((len(rows),) + shape).astype(
            dtype.newbyteorder('='), copy=False)
    _add_time_fields(fields, layout.times)
    # Cross-check against rosbags: first and last message must decode identically.
    first_message = store.deserialize_cdr(first, data.type_name)
    last = bytes(u8[data_offsets[-1]:data_offsets[-1] + length])
    for index, message in ((0, first_message), (-1, store.deserialize_cdr(last, data.type_name))):
        flat: dict = {}
        _flatten(store, data.type_name, message, '', flat, [])
        if flat.keys() != {p for p, *_ in layout.leaves}:
            return False
        if not all(np.array_equal(fields[p][index], np.asarray(v)) for p, v in flat.items()):
            return False
    data.fields = fields
    data.first_message = first_message
    data.bulk_decoded = True
    return True


def _add_time_fields(fields: dict, times) -> None:
    for path in times:
        sec, nanosec = fields.get(path + '.sec'), fields.get(path + '.nanosec')
        if sec is None or nanosec is None:
            continue
        if sec.dtype.kind not in 'iu' or nanosec.dtype.kind not in 'iu':
            continue  # NaN-padded per-message result: no exact ns
        fields[path + '_ns'] = sec.astype(np.int64) * 1_000_000_000 + nanosec.astype(np.int64)


def _attribute(name: str) -> str:
    # rosbags renames fields that are Python keywords, as its generated classes do.
    return f'{name}_' if keyword.iskeyword(name) else name


def _flatten(store, type_name, message, prefix, out: dict, times: list, dtypes=None) -> None:
    """Numeric leaves of a deserialised message by dotted path (as the layout walker)."""
    if type_name in _TIME_TYPES:
        times.append(prefix[:-1])
    for field_name, (node, args) in store.fielddefs[type_name][1]:
        value = getattr(message, _attribute(field_name))
        path = prefix + field_name
        if node == _NODE_BASE:
            if args[0] not in _STRING_TYPES:
                out[path] = value
                if dtypes is not None:
                    dtypes[path] = _PRIMITIVE_DTYPES[args[0]]
        elif node == _NODE_NAME:
            _flatten(store, args, value, path + '.', out, times, dtypes)
        else:
            (sub_node, sub_args), _ = args
            if sub_node == _NODE_BASE:
                if sub_args[0] not in _STRING_TYPES:
                    out[path] = value
                    if dtypes is not None:
                        dtypes[path] = _PRIMITIVE_DTYPES[sub_args[0]]
            elif sub_node == _NODE_NAME:
                for i, element in enumerate(value):
                    _flatten(store, sub_args, element, f'{path}[{i}].', out, times, dtypes)
            else:
                for i, element in enumerate(value):  # arrays of arrays do not exist in ROS
                    out[f'{path}[{i}]'] = element


def _decode_each(data: TopicData, store, buffer, data_offsets, lengths) -> None:
    from rosbags.serde import SerdeError

    view = memoryview(buffer)
    messages, kept = [], []
    for row, (start, size) in enumerate(
            zip(data_offsets.tolist(), lengths.tolist(), strict=True)):
        try:
            messages.append(store.deserialize_cdr(view[start:start + size], data.type_name))
        except SerdeError:  # a corrupt message: drop it, keep the topic
            continue
        kept.append(row)
    if len(kept) < data.count:
        data.dropped = data.count - len(kept)
        data.count = len(kept)
        data.log_time_ns = data.log_time_ns[kept]
        data.publish_time_ns = data.publish_time_ns[kept]
    if not messages:
        data.decode_error = 'no message could be deserialised'
        return
    flats = []
    times: list = []
    dtypes: dict = {}
    for message in messages:
        flat: dict = {}
        message_times: list = []
        _flatten(store, data.type_name, message, '', flat, message_times, dtypes)
        times.extend(t for t in message_times if t not in times)
        flats.append(flat)
    paths = list(dict.fromkeys(path for flat in flats for path in flat))
    fields = {}
    for path in paths:
        values = [flat.get(path) for flat in flats]
        shapes = {np.shape(v) for v in values if v is not None}
        if all(v is not None for v in values) and len(shapes) == 1:
            fields[path] = np.array(values, dtype=dtypes[path].newbyteorder('='))
            continue
        # Length varies between messages (or the field is missing in some): NaN-pad.
        width = max((s[0] for s in shapes if s), default=0)
        padded = np.full((len(values), width) if any(shapes - {()}) else len(values), np.nan)
        for i, value in enumerate(values):
            if value is None:
                continue
            if padded.ndim == 2:
                value = np.atleast_1d(value)
                padded[i, :len(value)] = value
            else:
                padded[i] = value
        fields[path] = padded
    _add_time_fields(fields, times)
    data.fields = fields
    data.messages = messages
    data.first_message = messages[0]


__all__ = ['BagContents', 'BagFormatError', 'MCAP_MAGIC', 'TopicData', 'read_bag']
