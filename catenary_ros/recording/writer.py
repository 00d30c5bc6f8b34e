"""Record ROS 2 messages to MCAP files the way rosbag2 (Jazzy, mcap storage) writes them.

Profile 'ros2', schemas 'pkg/msg/Type' with the full `ros2msg` definition, messages as CDR
(rclpy's serializer), channel metadata `offered_qos_profiles` + `topic_type_hash`, zstd
chunks, summary with statistics and chunk/message indexes (mcap.writer.Writer does those).

Crash bound: a chunk is closed and handed to the OS (and fsync'ed) when its uncompressed size
passes `chunk_size_bytes` or when it has been open for `flush_interval_s` of wall time,
whichever comes first. After a SIGKILL or power loss, only messages of the chunk still open
are lost (at most ~flush_interval_s of wall time, at most ~chunk_size_bytes of data); the
rest can be rebuilt into a valid file by catenary_ros.recording.recover.

Cost in the caller: write() serializes the message if needed (so the caller may reuse it),
write_many() takes the already-serialized messages of a whole simulation step; both pack the
message records into the open chunk right away (open_chunk.py: ~0.5 us per message, on data
still in the caller's cache). A background thread compresses and writes whole chunks
(mcap_files.py: _mcap_adapter.BatchWriter, on mcap's Writer) and closes a chunk that an idle
caller left open past the flush interval.

Cost to a caller's loop in the same process (the sim node's): the writer thread builds a
chunk's records a block at a time and sleeps between blocks (_hand_over_the_gil), so a tick
that falls into a chunk write waits for one block, not the whole chunk; zstd and the CRC
release the GIL.
`python -m bench.bench_recorder_gil` measures it.
"""
import collections
import dataclasses
import os
import threading
import time
from typing import Dict, List, Optional

from .mcap_files import (
    COMPRESSION,
    McapFiles,
    RecordingError,
    split_path,  # noqa: F401  (a public name of this module, as RecordingError is)
)
from .msg_definitions import full_definition_text, type_hash, type_name_of
from .open_chunk import OpenChunk
from .qos import profiles_to_yaml

#: how long the writer thread sleeps between two blocks of a chunk's packing (OpenChunk.build)
GIL_HAND_OVER_S = 20e-6


def _hand_over_the_gil() -> None:
    """Let a thread that waits for the GIL (the node's loop, woken for its tick) take it now.

    Why a sleep: a thread that only releases the GIL and takes it back (sleep(0), a numpy
    call) almost always gets it again before the waiting one has woken, which would then
    wait for the interpreter's 5 ms switch interval or the end of the chunk. A real sleep
    (Linux makes it ~60 us) leaves it the GIL."""
    time.sleep(GIL_HAND_OVER_S)


@dataclasses.dataclass
class RecorderOptions:
    chunk_size_bytes: int = 1024 * 1024   # uncompressed bytes of messages per chunk (bound)
    flush_interval_s: float = 1.0         # a chunk open this long (wall time) is closed
    split_size_bytes: Optional[int] = None     # start a new file once this size is passed
    split_duration_s: Optional[float] = None   # ... or once this much log time is in it
    compression: str = 'zstd'             # 'zstd', 'lz4' or 'none'
    fsync: bool = True                    # fsync each chunk: the bound holds for power loss
    background: bool = True               # compress and write in a worker thread
    max_pending_chunks: int = 64          # write() waits when the worker is this many chunks behind

    def validate(self) -> None:
        if int(self.chunk_size_bytes) < 1:
            raise ValueError(f'chunk_size_bytes must be >= 1, got {self.chunk_size_bytes}')
        if not self.flush_interval_s > 0:
            raise ValueError(f'flush_interval_s must be > 0, got {self.flush_interval_s}')
        if self.split_size_bytes is not None and int(self.split_size_bytes) < 1024:
            raise ValueError(f'split_size_bytes must be >= 1024, got {self.split_size_bytes}')
        if self.split_duration_s is not None and not self.split_duration_s > 0:
            raise ValueError(f'split_duration_s must be > 0, got {self.split_duration_s}')
        if self.compression not in COMPRESSION:
            raise ValueError(f'compression must be one of {sorted(COMPRESSION)}, '
                             f'got {self.compression!r}')
        if int(self.max_pending_chunks) < 1:
            raise ValueError('max_pending_chunks must be >= 1')


@dataclasses.dataclass
class _Topic:
    channel_id: int
    msg_type: type
    schema_id: int


class McapRecorder:
    """One recording (one file, or several when split). See the module docstring.

    Threads: the caller packs messages into the open chunk (open_chunk.py) under `_lock`;
    a sealed chunk, like every other command (schemas, channels, metadata, flush), goes to
    the writer thread through `_pending`, in order. Only the writer thread (or the caller,
    in inline mode) touches the files (`_files`, mcap_files.McapFiles)."""

    def __init__(self, path, options: Optional[RecorderOptions] = None):
        self.options = options or RecorderOptions()
        self.options.validate()
        self.messages_written = 0          # accepted by write()
        self.messages_dropped = 0          # write() after close()
        self._topics: Dict[str, _Topic] = {}
        self._layouts: Dict[tuple, tuple] = {}    # write_many: topics -> channel ids
        self._schemas: Dict[str, int] = {}  # type name -> schema id
        self._pending = collections.deque()   # commands for the writer, in order
        self._error: Optional[BaseException] = None
        self._closed = False
        self._closing_inside_call = False
        self._busy: Optional[int] = None    # thread filling the open chunk (write(), write_many())
        # Caller-side state (under _lock): the open chunk, sequence numbers, time split.
        self._lock = threading.Lock()
        self._open: Optional[OpenChunk] = None
        self._sequence: Dict[int, int] = {}
        self._split_first_log_ns: Optional[int] = None
        # Writer-side state (only touched by the worker thread, or inline): the files.
        self._files = McapFiles(os.fspath(path), self.options)
        self.paths: List[str] = self._files.paths
        self._stop = threading.Event()
        self._worker = None
        if self.options.background:
            self._worker = threading.Thread(target=self._run, name='mcap-recorder', daemon=True)
            self._worker.start()

    # ------------------------------------------------------------------ public API
    @property
    def path(self) -> str:
        return self.paths[-1]

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the OS so far, all files together."""
        return self._files.bytes_written

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def compression_site(self) -> str:
        """Where the chunks are compressed, for diagnostics."""
        return 'writer thread' if self._worker is not None else 'caller'

    def register(self, topic: str, msg_type: type, qos) -> None:
        """Declare a topic (fully resolved name) before its first write()."""
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise ValueError(f'topic must be a fully resolved name like "/contact/force", '
                             f'got {topic!r}')
        type_name = type_name_of(msg_type)
        known = self._topics.get(topic)
        if known is not None:
            if known.msg_type is not msg_type:
                raise ValueError(f'{topic}: already registered with another type')
            return
        self._check_open()
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = full_definition_text(type_name).encode('utf-8')
            schema_id = len(self._schemas) + 1
            self._schemas[type_name] = schema_id
            self._submit(('schema', schema_id, type_name, text))
        metadata = {'offered_qos_profiles': profiles_to_yaml([qos] if qos is not None else []),
                    'topic_type_hash': type_hash(type_name)}
        channel_id = len(self._topics) + 1
        self._topics[topic] = _Topic(channel_id, msg_type, schema_id)
        self._submit(('channel', channel_id, topic, schema_id, metadata))

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        clean = {str(k): str(v) for k, v in dict(data).items()}
        self._check_open()
        self._submit(('metadata', str(name), clean))

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time_ns: int) -> None:
        self._check_open()
        self._submit(('attachment', str(name), str(media_type), bytes(data), int(log_time_ns),
                      time.time_ns()))

    def write(self, topic: str, msg, log_time_ns: int, publish_time_ns: Optional[int] = None):
        """Record one message (an rclpy message of the registered type, or its CDR bytes)."""
        if self._closed:
            self.messages_dropped += 1
            return
        if self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')
        info = self._topics.get(topic)
        if info is None:
            raise KeyError(f'{topic}: not registered with the recorder')
        if type(msg) is info.msg_type:
            from rclpy.serialization import serialize_message
            data = serialize_message(msg)
        elif isinstance(msg, (bytes, bytearray)):
            data = bytes(msg)
        else:
            raise TypeError(f'{topic}: expected {info.msg_type.__name__} or bytes, '
                            f'got {type(msg).__name__}')
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if log_time_ns < 0 or publish_time_ns < 0:
            raise ValueError(f'{topic}: negative time ({log_time_ns}, {publish_time_ns})')
        self._fill(log_time_ns, publish_time_ns, (info.channel_id,), (data,))

    def write_many(self, topics, datas, log_time_ns: int, publish_time_ns: Optional[int] = None) -> None:
        """Record messages that share one time (a simulation step's), in order: topics[i] gets the
        CDR bytes datas[i].

        The cheap path for a loop that records every step: the topics are resolved once per
        distinct `topics` tuple (pass the same tuple each step), and the messages are packed into
        the open chunk in one call."""
        if self._closed:
            self.messages_dropped += len(datas)
            return
        if self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')
        channels = self._layouts.get(topics) if type(topics) is tuple else None
        if channels is None:
            channels = self._layout(topics)
        if len(datas) != len(channels):
            raise ValueError(f'write_many: {len(channels)} topics but {len(datas)} messages')
        for data in datas:
            if type(data) is not bytes:
                raise TypeError(f'write_many takes CDR bytes, got {type(data).__name__}')
        log_time_ns = int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        if log_time_ns < 0 or publish_time_ns < 0:
            raise ValueError(f'negative time ({log_time_ns}, {publish_time_ns})')
        if channels:
            self._fill(log_time_ns, publish_time_ns, channels, datas)

    def _layout(self, topics) -> tuple:
        channels = []
        for topic in topics:
            info = self._topics.get(topic)
            if info is None:
                raise KeyError(f'{topic}: not registered with the recorder')
            channels.append(info.channel_id)
        channels = tuple(channels)
        if len(set(channels)) != len(channels):
            raise ValueError('write_many: a topic may appear once per call')
        if type(topics) is tuple:
            self._layouts[topics] = channels
        return channels

    def flush(self) -> None:
        """Close the open chunk now and hand everything to the OS (and disk, with fsync)."""
        if self._closed:
            return
        with self._lock:
            self._seal()
        done = threading.Event()
        self._submit(('flush', done))
        if self._worker is not None:
            while not done.wait(0.01):
                if not self._worker.is_alive():
                    break
        if self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')

    def close(self) -> None:
        """Finish the file (summary, indexes, footer). Idempotent."""
        if self._closed:
            return
        if self._busy == threading.get_ident():
            # Called re-entrantly (a signal handler during a write): finish after that write.
            self._closing_inside_call = True
            return
        with self._lock:
            self._seal()
            self._closed = True
        if self._worker is not None:
            self._stop.set()
            self._worker.join()
        else:
            self._drain()
        try:
            if self._error is None:
                self._files.finish()
        except Exception as exc:  # pragma: no cover - disk errors
            self._error = exc
        finally:
            self._files.close()
        if self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # ------------------------------------------------------------------ caller side
    def _fill(self, log_time, publish_time, channels, datas) -> None:
        """Add messages to the open chunk; seal it when full, old, or a time split is due."""
        sizes = tuple(map(len, datas))
        self._busy = threading.get_ident()
        try:
            with self._lock:
                if self._closed:            # closed by another thread meanwhile
                    self.messages_dropped += len(datas)
                    return
                if self.options.split_duration_s is not None:
                    self._split_by_time(log_time)
                chunk = self._open
                if chunk is None:
                    chunk = self._open = OpenChunk()
                chunk.add_step(channels, sizes, self._sequence, log_time, publish_time, datas)
                self.messages_written += len(channels)
                if (chunk.size >= self.options.chunk_size_bytes
                        or time.monotonic() - chunk.opened_at >= self.options.flush_interval_s):
                    self._seal()
        finally:
            self._busy = None
        if self._worker is None:
            self._drain()
        elif len(self._pending) > self.options.max_pending_chunks:
            self._wait_for_worker()
        if self._closing_inside_call:
            self._closing_inside_call = False
            self.close()
        elif self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')

    def _split_by_time(self, log_time) -> None:
        first = self._split_first_log_ns
        if first is None:
            self._split_first_log_ns = log_time
        elif log_time - first >= self.options.split_duration_s * 1e9:
            self._seal()
            self._pending.append(('rotate',))
            self._split_first_log_ns = log_time

    def _seal(self) -> None:
        """(Under _lock.) Queue the open chunk for the writer."""
        chunk, self._open = self._open, None
        if chunk is not None and chunk.count:
            self._pending.append(('chunk', chunk))

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f'{self.path}: recorder is closed')
        if self._error is not None:
            raise RecordingError(f'{self.path}: recording failed: {self._error}')

    def _submit(self, command) -> None:
        if self._closed:    # e.g. a signal handler closed the file while write() was running
            return
        self._pending.append(command)
        if self._worker is None:
            self._drain()
            if self._error is not None:
                raise RecordingError(f'{self.path}: recording failed: {self._error}')

    def _wait_for_worker(self) -> None:
        # Back-pressure without locks (safe if a signal handler calls close() meanwhile).
        low = self.options.max_pending_chunks // 2
        while len(self._pending) > low and self._worker.is_alive():
            time.sleep(0.001)

    # ------------------------------------------------------------------ writer side
    def _run(self) -> None:
        poll_s = min(0.02, self.options.flush_interval_s / 4)
        while True:
            stopping = self._stop.wait(poll_s)
            chunk = self._open
            if chunk is not None and time.monotonic() - chunk.opened_at >= self.options.flush_interval_s:
                with self._lock:      # an idle or paused caller: the flush interval still holds
                    chunk = self._open
                    if chunk is not None and time.monotonic() - chunk.opened_at >= self.options.flush_interval_s:
                        self._seal()
            self._drain()
            if self._error is not None:
                return
            if stopping and not self._pending:
                return

    def _drain(self) -> None:
        pending, apply = self._pending, self._files.apply
        pause = _hand_over_the_gil if self._worker is not None else None
        try:
            while pending and self._error is None:
                apply(pending.popleft(), pause)
        except Exception as exc:  # the caller learns about it at its next write()
            self._error = exc
            pending.clear()


def default_recording_name(config_name: str, speed_kmh: float, when: Optional[float] = None) -> str:
    """Readable file name: 20250101-120000_seed_ktx_300kmh.mcap (local time)."""
    stamp = time.strftime('%Y%m%d-%H%M%S', time.localtime(time.time() if when is None else when))
    safe = ''.join(c if c.isalnum() or c in '-_.' else '_' for c in str(config_name)) or 'run'
    return f'{stamp}_{safe}_{float(speed_kmh):g}kmh.mcap'


def unique_recording_path(record_dir, config_name: str, speed_kmh: float,
                          when: Optional[float] = None) -> str:
    """A path in record_dir (created) that no existing file has; '-2', '-3' added if needed."""
    os.makedirs(record_dir, exist_ok=True)
    name = default_recording_name(config_name, speed_kmh, when)
    stem, ext = os.path.splitext(name)
    candidate, n = os.path.join(record_dir, name), 1
    while os.path.exists(candidate):
        n += 1
        candidate = os.path.join(record_dir, f'{stem}-{n}{ext}')
    return candidate
