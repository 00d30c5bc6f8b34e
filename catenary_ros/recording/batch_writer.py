"""mcap's Writer plus one call that adds the messages of a whole simulation step.

Why: mcap.writer.Writer.add_message builds a Message record object and writes it field by field
(~3.3 us per message here); at ~7 messages per physics step and several thousand steps per second
that alone took ~15 % of the sim node's throughput, in a thread that shares the GIL with the loop.
add_messages() writes the same bytes (one precompiled struct per record header) and keeps the
writer's statistics, message indexes and chunk bound exactly as add_message() would, so the file
is byte for byte the one the per-message path writes (test_recording_writer checks that).

It reaches into the Writer's private state (name-mangled attributes of mcap 1.6, the version
requirements.txt pins). If a different mcap lacks them, `fast` is False and add_messages() falls
back to add_message() per message: slower, never wrong.
"""
from __future__ import annotations

import itertools
import struct
from typing import Sequence

from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

#: opcode, record length, channel id, sequence, log time, publish time (the Message record header)
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')
_MESSAGE_FIXED_BYTES = 2 + 4 + 8 + 8
_MESSAGE_OPCODE = int(Opcode.MESSAGE)   # a plain int packs faster than the IntEnum


class _PackedMessageIndex(MessageIndex):
    """A MessageIndex record written with one struct call: mcap's write() makes two calls per
    message, which took a quarter of the recorder's time."""

    def write(self, stream) -> None:
        n = len(self.records)
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write2(self.channel_id)
        stream.write4(n * 16)
        stream.write(struct.pack(f'<{2 * n}Q', *itertools.chain.from_iterable(self.records)))
        stream.finish_record()


class BatchWriter(Writer):

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        builder = getattr(self, '_Writer__chunk_builder', None)
        self.fast = (builder is not None
                     and hasattr(self, '_Writer__statistics')
                     and hasattr(self, '_Writer__maybe_finalize_chunk')
                     and hasattr(getattr(builder, 'record_writer', None), '_buffer')
                     and hasattr(builder, 'message_indices'))

    def add_messages(self, log_time: int, publish_time: int, channel_ids: Sequence[int],
                     sequences: Sequence[int], datas: Sequence[bytes]) -> None:
        """Add messages that share log and publish time, in order: message i is datas[i] on
        channel_ids[i] with sequences[i]."""
        if not self.fast:
            for channel_id, sequence, data in zip(channel_ids, sequences, datas):
                self.add_message(channel_id, log_time, data, publish_time, sequence)
            return
        if not datas:
            return
        builder = self._Writer__chunk_builder
        stats = self._Writer__statistics
        buffer = builder.record_writer._buffer
        indices = builder.message_indices
        counts = stats.channel_message_counts
        pack = _MESSAGE_HEADER.pack
        offset = buffer.tell()
        parts = []
        for channel_id, sequence, data in zip(channel_ids, sequences, datas):
            index = indices.get(channel_id)
            if index is None:
                index = indices[channel_id] = _PackedMessageIndex(channel_id=channel_id, records=[])
            index.records.append((log_time, offset))
            size = len(data)
            parts.append(pack(_MESSAGE_OPCODE, _MESSAGE_FIXED_BYTES + size, channel_id, sequence,
                              log_time, publish_time))
            parts.append(data)
            offset += _MESSAGE_HEADER.size + size
            counts[channel_id] += 1
        buffer.write(b''.join(parts))
        added = len(datas)
        # The same bookkeeping as Writer.add_message + ChunkBuilder.add_message, once per batch.
        if stats.message_count == 0 or log_time < stats.message_start_time:
            stats.message_start_time = log_time
        stats.message_end_time = max(log_time, stats.message_end_time)
        stats.message_count += added
        if builder.num_messages == 0 or log_time < builder.message_start_time:
            builder.message_start_time = log_time
        builder.message_end_time = max(log_time, builder.message_end_time)
        builder.num_messages += added
        # The chunk bound is checked once per batch: a chunk may pass chunk_size by one batch.
        self._Writer__maybe_finalize_chunk()
