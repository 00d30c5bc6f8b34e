"""The MCAP chunk being filled, kept as runs of steps and packed into records all at once.

Why: packing a Message record per message in Python (mcap's add_message: ~3.3 us; a
struct.pack per message: ~1 us in a micro-benchmark, ~3 us in the node on cold data) costs
the sim node 10-25 % of its steps/s at 7 messages per 1 kHz step, in whichever thread it
runs (the GIL). Steps of a loop are alike: the same topics with the same CDR sizes, only the
bytes and times differ. So the recorder appends each step's CDR bytes and times to a *run*
(one bytearray += and two array appends), and the records of a whole run are built when the
chunk is sealed, with numpy: one structured header array and a few column copies per topic,
whatever the number of steps. The bytes are exactly those mcap.writer.Writer puts into a
chunk for add_message() (test_recording_roundtrip checks that), with the message index
entries (log time, offset in the chunk) per channel.
"""
from __future__ import annotations

import struct
import time
from array import array
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
from mcap.opcode import Opcode

#: the Message record header: opcode, record length, channel id, sequence, log time, publish time
HEADER = np.dtype({'names': ['opcode', 'length', 'channel', 'sequence', 'log_time', 'publish_time'],
                   'formats': ['u1', '<u8', '<u2', '<u4', '<u8', '<u8'],
                   'offsets': [0, 1, 9, 11, 15, 23], 'itemsize': 31})
HEADER_BYTES = HEADER.itemsize
MESSAGE_FIXED_BYTES = 2 + 4 + 8 + 8      # the record's length counts these and the data
_INDEX_ENTRY = np.dtype([('log_time', '<u8'), ('offset', '<u8')])
_HEADER_STRUCT = struct.Struct('<BQHIQQ')   # HEADER, for a record or two
_ENTRY_STRUCT = struct.Struct('<QQ')        # _INDEX_ENTRY
#: runs of at most this many steps are packed record by record (a single write(), the wire profile)
_FEW_STEPS = 4
#: records are built this many bytes at a time (see OpenChunk.build)
BLOCK_BYTES = 128 * 1024
Buffer = Union[bytes, memoryview, np.ndarray]


class _Run:
    """Consecutive steps with the same channels and message sizes."""

    __slots__ = ('channels', 'sizes', 'first_sequences', 'data', 'log_times', 'publish_times')

    def __init__(self, channels: Tuple[int, ...], sizes: Tuple[int, ...], first_sequences: List[int]):
        self.channels, self.sizes, self.first_sequences = channels, sizes, first_sequences
        self.data = bytearray()             # the steps' CDR bytes, step after step
        self.log_times = array('Q')
        self.publish_times = array('Q')

    @property
    def steps(self) -> int:
        return len(self.log_times)

    def records(self, start: int, stop: int) -> Tuple[np.ndarray, List[Tuple[int, np.ndarray]]]:
        """The Message records of steps [start, stop) (steps x record bytes, uint8) and, per
        message of a step, (channel, offsets of its records within those bytes)."""
        n = stop - start
        step_data = sum(self.sizes)
        step_bytes = step_data + HEADER_BYTES * len(self.sizes)
        out = np.empty((n, step_bytes), dtype=np.uint8)
        data = np.frombuffer(self.data, dtype=np.uint8, count=n * step_data,
                             offset=start * step_data).reshape(n, step_data)
        header = np.empty(n, dtype=HEADER)
        header['opcode'] = int(Opcode.MESSAGE)
        header['log_time'] = np.frombuffer(self.log_times, dtype=np.uint64)[start:stop]
        header['publish_time'] = np.frombuffer(self.publish_times, dtype=np.uint64)[start:stop]
        header_bytes = header.view(np.uint8).reshape(n, HEADER_BYTES)
        steps = np.arange(start, stop, dtype=np.uint64)
        offsets = []
        at, source = 0, 0
        for channel, size, first in zip(self.channels, self.sizes, self.first_sequences):
            header['length'] = MESSAGE_FIXED_BYTES + size
            header['channel'] = channel
            header['sequence'] = (first + steps) & 0xFFFFFFFF
            out[:, at:at + HEADER_BYTES] = header_bytes
            out[:, at + HEADER_BYTES:at + HEADER_BYTES + size] = data[:, source:source + size]
            offsets.append((channel, (steps - np.uint64(start)) * np.uint64(step_bytes) + np.uint64(at)))
            at += HEADER_BYTES + size
            source += size
        return out, offsets


class OpenChunk:
    """Messages of one future chunk, as runs of alike steps; see the module docstring.

    Only bytearrays and arrays grow: nothing the caller made outlives its call, so the
    caller's allocator keeps reusing the same warm memory."""

    __slots__ = ('runs', 'size', 'count', 'start_ns', 'end_ns', 'opened_at', '_run', '_key')

    def __init__(self):
        self.runs: List[_Run] = []
        self.size = 0                # bytes of the records so far
        self.count = 0
        self.start_ns: Optional[int] = None
        self.end_ns = 0
        self.opened_at = time.monotonic()
        self._run: Optional[_Run] = None
        self._key = None

    def add_step(self, channels: Tuple[int, ...], sizes: Tuple[int, ...], sequences: Dict[int, int],
                 log_time: int, publish_time: int, datas: Sequence[bytes]) -> None:
        """Messages sharing one log and publish time, in order; `sequences` (channel -> next
        sequence number) is advanced. A channel may appear once per step."""
        key = (channels, sizes)
        run = self._run
        if key != self._key:
            run = self._run = _Run(channels, sizes, [sequences.get(c, 0) for c in channels])
            self._key = key
            self.runs.append(run)
        for channel in channels:
            sequences[channel] = sequences.get(channel, 0) + 1
        buffer = run.data
        for data in datas:
            buffer += data
        run.log_times.append(log_time)
        run.publish_times.append(publish_time)
        if self.start_ns is None or log_time < self.start_ns:
            self.start_ns = log_time
        if log_time > self.end_ns:
            self.end_ns = log_time
        n = len(datas)
        self.count += n
        self.size += n * HEADER_BYTES + sum(sizes)

    def build(self, base: int = 0, pause: Optional[Callable[[], None]] = None,
              block_bytes: Optional[int] = None) -> Tuple[List[Buffer], Dict[int, bytes]]:
        """The records (pieces, back to back) and each channel's message index entries (the
        body of its MessageIndex record), for a chunk whose records start at offset `base`.

        Built in blocks of about `block_bytes`, calling `pause()` between two blocks: a writer
        thread passes one that sleeps, so that a loop waiting for the GIL gets it within one
        block's work (~0.1 ms) instead of the whole chunk's (~1 ms)."""
        pieces: List[Buffer] = []
        entries: Dict[int, list] = {}     # channel -> index entries (arrays, or bytes of one)
        at = base
        block_bytes = BLOCK_BYTES if block_bytes is None else block_bytes
        for run in self.runs:
            if run.steps <= _FEW_STEPS:     # numpy's per-call cost would dominate: pack each record
                at = self._pack_few(run, at, pieces, entries)
                continue
            step_bytes = sum(run.sizes) + HEADER_BYTES * len(run.sizes)
            block_steps = max(_FEW_STEPS, block_bytes // step_bytes)
            log_times = np.frombuffer(run.log_times, dtype=np.uint64)
            for start in range(0, run.steps, block_steps):
                if pause is not None and pieces:
                    pause()
                stop = min(start + block_steps, run.steps)
                records, offsets = run.records(start, stop)
                for channel, offset in offsets:
                    pairs = np.empty(stop - start, dtype=_INDEX_ENTRY)
                    pairs['log_time'] = log_times[start:stop]
                    pairs['offset'] = offset + np.uint64(at)
                    entries.setdefault(channel, []).append(pairs)
                pieces.append(records.reshape(-1))
                at += records.size
        if pause is not None and pieces:
            pause()
        return pieces, {c: b''.join(p if type(p) is bytes else p.tobytes() for p in parts)
                        for c, parts in entries.items()}

    @staticmethod
    def _pack_few(run: _Run, at: int, pieces: List[Buffer], entries: Dict[int, list]) -> int:
        view = memoryview(run.data)
        source = 0
        for k in range(run.steps):
            log_time, publish_time = run.log_times[k], run.publish_times[k]
            for channel, size, first in zip(run.channels, run.sizes, run.first_sequences):
                pieces.append(_HEADER_STRUCT.pack(int(Opcode.MESSAGE), MESSAGE_FIXED_BYTES + size, channel,
                                                  (first + k) & 0xFFFFFFFF, log_time, publish_time))
                pieces.append(view[source:source + size])
                entries.setdefault(channel, []).append(_ENTRY_STRUCT.pack(log_time, at))
                source += size
                at += HEADER_BYTES + size
        return at

    def messages(self) -> Iterator[Tuple[int, int, int, int, bytes]]:
        """(channel, sequence, log time, publish time, data) of every message, in order (the
        per-message path, for a Writer this module cannot feed directly)."""
        for run in self.runs:
            step_data = sum(run.sizes)
            view = memoryview(run.data)
            for k in range(run.steps):
                at = k * step_data
                for channel, size, first in zip(run.channels, run.sizes, run.first_sequences):
                    yield (channel, (first + k) & 0xFFFFFFFF, run.log_times[k], run.publish_times[k],
                           bytes(view[at:at + size]))
                    at += size
