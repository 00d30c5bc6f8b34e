"""Read a recording back: checks, per-topic numpy arrays, the run's config metadata.

    rec = load_recording('run.mcap')
    rec.topics['/contact/force'].fields['force'][:, 2]     # contact force P [N]
    rec.topics['/contact/force'].time_s                    # header stamps [s]
    rec.config                                             # model config as a dict

Every problem with the file (missing, not MCAP, not a ROS 2 recording, truncated, damaged)
raises RecordingFileError with one line: the file, what is wrong, how much could be read.
"""
import dataclasses
import importlib
import os
from typing import Dict, Iterable, Iterator, List, Optional, Tuple

import numpy as np
from mcap.reader import make_reader

from .metadata import CONFIG_RECORD, PARAMETERS_RECORD, decode_dict
from .scan import MAGIC, scan

_FOOTER_RECORD_SIZE = 1 + 8 + 8 + 8 + 4


class RecordingFileError(ValueError):
    """A recording that cannot be used; str() is one line naming the file."""


@dataclasses.dataclass
class TopicInfo:
    topic: str
    type_name: str
    message_count: int
    message_encoding: str
    schema_encoding: str
    metadata: Dict[str, str]


@dataclasses.dataclass
class RecordingInfo:
    path: str
    file_size: int
    profile: str
    library: str
    message_count: int
    start_ns: int
    end_ns: int
    chunk_count: int
    compression: Tuple[str, ...]
    topics: Dict[str, TopicInfo]
    metadata_names: Tuple[str, ...]
    attachment_names: Tuple[str, ...]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9


def _fail(path, what: str, readable: Optional[str] = None) -> RecordingFileError:
    text = f'{path}: {what}'
    if readable:
        text += f'; {readable}'
    return RecordingFileError(text)


def _has_footer(path: str, size: int) -> bool:
    if size < 2 * len(MAGIC) + _FOOTER_RECORD_SIZE:
        return False
    with open(path, 'rb') as stream:
        stream.seek(size - len(MAGIC) - _FOOTER_RECORD_SIZE)
        tail = stream.read()
    return tail[-len(MAGIC):] == MAGIC and tail[0] == 0x02


def _damaged(path: str) -> RecordingFileError:
    report = scan(path)
    if not report.is_mcap:
        return _fail(path, report.problem or 'not an MCAP file', '0 bytes readable')
    what = report.problem or (report.damage[0] if report.damage else 'damaged data')
    if report.problem and 'footer' in report.problem and 'cut off' not in report.problem:
        what = 'truncated or unfinished recording: ' + report.problem
    elif report.problem:
        what = 'truncated or corrupt recording: ' + report.problem
    return _fail(path, what, report.readable_text()
                 + f'; `catenary recover {path}` rebuilds a valid file from it')


def inspect_recording(path) -> RecordingInfo:
    """Check that `path` is a complete ROS 2 MCAP recording and summarise it."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise _fail(path, 'no such file')
    size = os.path.getsize(path)
    with open(path, 'rb') as stream:
        magic = stream.read(len(MAGIC))
    if magic != MAGIC:
        raise _fail(path, f'not an MCAP file (starts with {magic!r})', '0 bytes readable')
    if not _has_footer(path, size):
        raise _damaged(path)
    try:
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            header = reader.get_header()
            summary = reader.get_summary()
            metadata_names = tuple(m.name for m in reader.iter_metadata())
            attachment_names = tuple(a.name for a in reader.iter_attachments())
    except Exception as exc:  # noqa: BLE001 - McapError, struct.error ...: damaged summary
        raise _damaged(path) from exc
    if header.profile != 'ros2':
        raise _fail(path, f"MCAP profile is {header.profile!r}, expected 'ros2' "
                          '(not a ROS 2 recording)',
                    f'{summary.statistics.message_count if summary and summary.statistics else "?"}'
                    ' messages in the file')
    if summary is None or summary.statistics is None:
        raise _fail(path, 'MCAP file has no summary/statistics (unindexed)',
                    '`catenary recover` writes an indexed copy')
    topics: Dict[str, TopicInfo] = {}
    counts = summary.statistics.channel_message_counts
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if channel.message_encoding != 'cdr':
            raise _fail(path, f'channel {channel.topic!r} has message encoding '
                              f'{channel.message_encoding!r}, expected cdr')
        if schema is None or schema.encoding not in ('ros2msg', 'ros2idl'):
            raise _fail(path, f'channel {channel.topic!r} has no ros2msg schema')
        topics[channel.topic] = TopicInfo(channel.topic, schema.name,
                                          int(counts.get(channel.id, 0)),
                                          channel.message_encoding, schema.encoding,
                                          dict(channel.metadata))
    stats = summary.statistics
    return RecordingInfo(
        path=path, file_size=size, profile=header.profile, library=header.library,
        message_count=stats.message_count, start_ns=stats.message_start_time,
        end_ns=stats.message_end_time, chunk_count=stats.chunk_count,
        compression=tuple(sorted({ci.compression or 'none' for ci in summary.chunk_indexes})),
        topics=topics, metadata_names=metadata_names, attachment_names=attachment_names)


@dataclasses.dataclass
class RawMessage:
    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


def iter_raw_messages(path, topics: Optional[Iterable[str]] = None,
                      info: Optional[RecordingInfo] = None,
                      start_ns: Optional[int] = None) -> Iterator[RawMessage]:
    """Messages in log-time order (from start_ns on), CDR bytes as recorded (CRCs checked)."""
    path = os.fspath(path)
    info = info or inspect_recording(path)
    wanted = None if topics is None else list(topics)
    count = 0
    try:
        with open(path, 'rb') as stream:
            reader = make_reader(stream, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(
                    topics=wanted, log_time_order=True, starting_at=start_ns):
                count += 1
                yield RawMessage(channel.topic, schema.name if schema else '',
                                 message.log_time, message.publish_time, message.sequence,
                                 message.data)
    except Exception as exc:  # noqa: BLE001 - CRC, zstd, framing: one clear line
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise _fail(path, f'damaged data while reading ({first})',
                    f'{count} of {info.message_count} messages read; '
                    f'`catenary recover {path}` keeps the good chunks') from None


# ---------------------------------------------------------------------------- decoding
_CLASSES: Dict[str, object] = {}


def message_class(type_name: str):
    """The rclpy class for 'pkg/msg/Type', or None when it is not installed."""
    if type_name not in _CLASSES:
        cls = None
        parts = type_name.split('/')
        if len(parts) == 3:
            try:
                cls = getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
            except (ImportError, AttributeError):
                cls = None
        _CLASSES[type_name] = cls
    return _CLASSES[type_name]


class _Decoder:
    """rclpy's C deserializer when the type is installed, else mcap_ros2's (from the schema)."""

    def __init__(self, path: str):
        self.path = path
        self._fallback = {}

    def __call__(self, raw: RawMessage):
        cls = message_class(raw.type_name)
        if cls is not None:
            from rclpy.serialization import deserialize_message
            return deserialize_message(raw.data, cls)
        decoder = self._fallback.get(raw.type_name)
        if decoder is None:
            decoder = self._fallback[raw.type_name] = self._schema_decoder(raw.type_name)
        return decoder(raw.data)

    def _schema_decoder(self, type_name: str):
        from mcap_ros2.decoder import DecoderFactory
        with open(self.path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        schema = next(s for s in summary.schemas.values() if s.name == type_name)
        return DecoderFactory().decoder_for('cdr', schema)


def _stamp_s(msg) -> Optional[float]:
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _vec(v) -> Tuple[float, float, float]:
    return (v.x, v.y, v.z)


def _padded(rows: List[List[float]]) -> np.ndarray:
    width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        out[i, :len(row)] = row
    return out


class _Collector:
    """Accumulates the numeric content of one topic's messages."""

    def __init__(self, type_name: str):
        self.type_name = type_name
        self.rows: Dict[str, list] = {}
        self.names: Tuple[str, ...] = ()

    def add(self, msg) -> None:
        kind = self.type_name
        rows = self.rows
        if kind == 'geometry_msgs/msg/WrenchStamped':
            rows.setdefault('force', []).append(_vec(msg.wrench.force))
            rows.setdefault('torque', []).append(_vec(msg.wrench.torque))
        elif kind in ('geometry_msgs/msg/PointStamped',):
            rows.setdefault('point', []).append(_vec(msg.point))
        elif kind == 'sensor_msgs/msg/JointState':
            if not self.names:
                self.names = tuple(msg.name)
            rows.setdefault('position', []).append(list(msg.position))
            rows.setdefault('velocity', []).append(list(msg.velocity))
            rows.setdefault('effort', []).append(list(msg.effort))
        elif kind == 'std_msgs/msg/Bool':
            rows.setdefault('data', []).append(bool(msg.data))
        elif kind in ('std_msgs/msg/Float64', 'std_msgs/msg/Float32'):
            rows.setdefault('data', []).append(float(msg.data))
        elif kind == 'rosgraph_msgs/msg/Clock':
            rows.setdefault('clock_s', []).append(msg.clock.sec + msg.clock.nanosec * 1e-9)
        elif kind == 'diagnostic_msgs/msg/DiagnosticArray':
            n = len(rows.get('__n__', []))
            rows.setdefault('__n__', []).append(1)
            for status in msg.status:
                for kv in status.values:
                    try:
                        value = float(kv.value)
                    except ValueError:
                        continue
                    column = rows.setdefault(f'{status.name}/{kv.key}', [])
                    column.extend([np.nan] * (n - len(column)))
                    column.append(value)

    def arrays(self, count: int) -> Dict[str, np.ndarray]:
        out = {}
        for key, rows in self.rows.items():
            if key == '__n__':
                continue
            if key in ('position', 'velocity', 'effort'):
                out[key] = _padded(rows)
            elif key == 'data' and self.type_name == 'std_msgs/msg/Bool':
                out[key] = np.asarray(rows, dtype=bool)
            else:
                if self.type_name == 'diagnostic_msgs/msg/DiagnosticArray':
                    rows = rows + [np.nan] * (count - len(rows))
                out[key] = np.asarray(rows, dtype=float)
        return out


@dataclasses.dataclass
class TopicData:
    topic: str
    type_name: str
    log_time_ns: np.ndarray          # int64, recording (simulated) time
    publish_time_ns: np.ndarray      # int64
    time_s: np.ndarray               # header stamp [s] if the type has one, else log time
    fields: Dict[str, np.ndarray]    # e.g. force (N,3), point (N,3), position (N,k), data
    names: Tuple[str, ...] = ()      # JointState joint names
    raw: Optional[List[bytes]] = None  # CDR bytes for types without numeric extraction

    def __len__(self) -> int:
        return len(self.log_time_ns)


@dataclasses.dataclass
class Recording:
    path: str
    info: RecordingInfo
    topics: Dict[str, TopicData]
    metadata: Dict[str, Dict[str, str]]      # last record of each name
    attachments: Dict[str, bytes]
    config: Optional[dict]
    parameters: Optional[dict]

    def pantograph_namespaces(self) -> List[str]:
        """'' for a single pantograph ('/contact/force'), else ['/pan_a', '/pan_b', ...]."""
        found = [t[:-len('/contact/force')] for t in self.topics if t.endswith('/contact/force')]
        return sorted(found)


_NUMERIC_TYPES = {'geometry_msgs/msg/WrenchStamped', 'geometry_msgs/msg/PointStamped',
                  'sensor_msgs/msg/JointState', 'std_msgs/msg/Bool', 'std_msgs/msg/Float64',
                  'std_msgs/msg/Float32', 'rosgraph_msgs/msg/Clock',
                  'diagnostic_msgs/msg/DiagnosticArray'}


def load_recording(path, topics: Optional[Iterable[str]] = None) -> Recording:
    """Read the whole recording (or the given topics) into numpy arrays."""
    path = os.fspath(path)
    info = inspect_recording(path)
    selected = list(info.topics) if topics is None else list(topics)
    unknown = [t for t in selected if t not in info.topics]
    if unknown:
        raise _fail(path, f'no topic {unknown[0]!r} in the recording',
                    f'topics: {", ".join(sorted(info.topics))}')
    decode = _Decoder(path)
    per_topic: Dict[str, dict] = {t: {'log': [], 'pub': [], 'stamp': [], 'raw': [],
                                      'col': _Collector(info.topics[t].type_name)}
                                  for t in selected}
    for raw in iter_raw_messages(path, selected, info):
        slot = per_topic[raw.topic]
        slot['log'].append(raw.log_time_ns)
        slot['pub'].append(raw.publish_time_ns)
        if raw.type_name in _NUMERIC_TYPES:
            try:
                msg = decode(raw)
            except Exception as exc:  # noqa: BLE001
                raise _fail(path, f'message on {raw.topic} at {raw.log_time_ns} ns does not '
                                  f'decode as {raw.type_name} ({exc})') from None
            stamp = _stamp_s(msg)
            slot['stamp'].append(raw.log_time_ns * 1e-9 if stamp is None else stamp)
            slot['col'].add(msg)
        else:
            slot['stamp'].append(raw.log_time_ns * 1e-9)
            slot['raw'].append(raw.data)
    data = {}
    for topic, slot in per_topic.items():
        col = slot['col']
        count = len(slot['log'])
        data[topic] = TopicData(
            topic=topic, type_name=col.type_name,
            log_time_ns=np.asarray(slot['log'], dtype=np.int64),
            publish_time_ns=np.asarray(slot['pub'], dtype=np.int64),
            time_s=np.asarray(slot['stamp'], dtype=float),
            fields=col.arrays(count), names=col.names,
            raw=slot['raw'] if col.type_name not in _NUMERIC_TYPES else None)
    metadata, attachments = _read_metadata(path)
    return Recording(path=path, info=info, topics=data, metadata=metadata,
                     attachments=attachments,
                     config=_decoded(path, metadata, CONFIG_RECORD),
                     parameters=_decoded(path, metadata, PARAMETERS_RECORD, nested=False))


def _read_metadata(path: str):
    metadata, attachments = {}, {}
    try:
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            for record in reader.iter_metadata():
                metadata[record.name] = dict(record.metadata)
            for record in reader.iter_attachments():
                attachments[record.name] = bytes(record.data)
    except Exception as exc:  # noqa: BLE001
        raise _fail(path, f'damaged metadata/attachment records ({exc})') from None
    return metadata, attachments


def _decoded(path: str, metadata: dict, name: str, nested: bool = True) -> Optional[dict]:
    if name not in metadata:
        return None
    try:
        return decode_dict(metadata[name], nested=nested)
    except ValueError as exc:
        raise _fail(path, f'metadata {name!r} does not decode ({exc})') from None


def decode_message(raw: RawMessage, path: str):
    """Decode one RawMessage (e.g. a MarkerArray from TopicData.raw via iter_raw_messages)."""
    return _Decoder(path)(raw)


__all__ = ['RecordingFileError', 'RecordingInfo', 'TopicInfo', 'TopicData', 'Recording',
           'RawMessage', 'inspect_recording', 'iter_raw_messages', 'load_recording',
           'message_class', 'decode_message']
