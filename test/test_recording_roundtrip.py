"""McapRecorder files read back by independent readers: mcap + mcap_ros2, and rosbags."""
import collections
import re
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from catenary_ros.recording.qos import profiles_from_yaml  # noqa: E402
from catenary_ros.recording.writer import McapRecorder, RecorderOptions  # noqa: E402
from recording_samples import assert_same, topic_types, write_sample  # noqa: E402

STEPS = 300


@pytest.fixture(scope='module', params=['background', 'inline', 'background-batched'])
def recording(request, tmp_path_factory):
    path = tmp_path_factory.mktemp('rt') / 'run.mcap'
    # small chunks, so the file has several chunks and message indexes to check
    options = RecorderOptions(chunk_size_bytes=16 * 1024,
                              background=request.param != 'inline')
    rec = McapRecorder(str(path), options)
    written = write_sample(rec, STEPS, every={**{t: 1 for t in topic_types()},
                                              '/catenary/wire_profile': 25, '/diagnostics': 100},
                           batched=request.param.endswith('batched'))
    rec.close()
    rec.close()  # idempotent
    assert rec.messages_written == len(written)
    assert rec.bytes_written == path.stat().st_size
    return path, written


def test_mcap_reader_with_mcap_ros2_decoder(recording):
    path, written = recording
    with open(path, 'rb') as stream:
        reader = make_reader(stream, validate_crcs=True, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages(log_time_order=True))
    assert len(decoded) == len(written)
    # The reader's log-time order keeps file order for equal times: same sequence as written.
    for (topic, log_ns, pub_ns, msg), (schema, channel, message, value) in zip(written, decoded):
        assert channel.topic == topic
        assert (message.log_time, message.publish_time) == (log_ns, pub_ns)
        assert_same(msg, value, topic)


def test_rosbags_anyreader_on_the_bare_file(recording):
    from rosbags.highlevel import AnyReader
    path, written = recording
    expected = collections.defaultdict(list)
    for topic, log_ns, _pub, msg in written:
        expected[topic].append((log_ns, msg))
    got = collections.defaultdict(list)
    with AnyReader([Path(path)]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {t: f'{c.__module__.split(".")[0]}/msg/{c.__name__}'
                         for t, c in topic_types().items()}
        last = -1
        for connection, timestamp, raw in reader.messages():
            assert timestamp >= last, 'rosbags must yield messages in time order'
            last = timestamp
            got[connection.topic].append((timestamp, reader.deserialize(raw, connection.msgtype)))
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {t: len(v) for t, v in expected.items()}
    for topic, items in expected.items():
        assert [t for t, _ in got[topic]] == [t for t, _ in items], topic
        for (_, msg), (_, value) in zip(items, got[topic]):
            assert_same(msg, value, topic)


def test_file_layout_is_what_rosbag2_writes(recording):
    path, written = recording
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == 'ros2'
    stats = summary.statistics
    assert stats.message_count == len(written)
    assert stats.message_start_time == min(w[1] for w in written)
    assert stats.message_end_time == max(w[1] for w in written)
    assert stats.channel_count == len(topic_types())
    assert stats.chunk_count == len(summary.chunk_indexes) > 1
    for index in summary.chunk_indexes:
        assert index.compression == 'zstd'
        assert index.message_index_offsets, 'each chunk has message indexes'
    by_topic = {c.topic: c for c in summary.channels.values()}
    counts = collections.Counter(w[0] for w in written)
    for topic, cls in topic_types().items():
        channel = by_topic[topic]
        schema = summary.schemas[channel.schema_id]
        assert schema.name == f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'
        assert schema.encoding == 'ros2msg'
        assert channel.message_encoding == 'cdr'
        assert stats.channel_message_counts[channel.id] == counts[topic]
        assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', channel.metadata['topic_type_hash'])
        (profile,) = profiles_from_yaml(channel.metadata['offered_qos_profiles'])
        assert profile.depth == (10 if topic in ('/diagnostics', '/catenary/wire_profile') else 100)
        assert profile.reliability.short_key == 'reliable'
    # one schema per type, shared by the two PointStamped topics
    assert len(summary.schemas) == len(set(topic_types().values()))
    assert by_topic['/catenary/uplift'].schema_id == by_topic['/pantograph/panhead_height'].schema_id


def test_write_refuses_unregistered_topics_wrong_types_and_negative_times(tmp_path):
    from std_msgs.msg import Bool, Float64
    rec = McapRecorder(str(tmp_path / 'x.mcap'), RecorderOptions(background=False))
    rec.register('/flag', Bool, None)
    with pytest.raises(KeyError, match='/other'):
        rec.write('/other', Bool(), 0)
    with pytest.raises(TypeError, match='Bool'):
        rec.write('/flag', Float64(), 0)
    with pytest.raises(ValueError, match='negative'):
        rec.write('/flag', Bool(), -1)
    with pytest.raises(ValueError, match='another type'):
        rec.register('/flag', Float64, None)
    with pytest.raises(ValueError, match='resolved'):
        rec.register('flag', Bool, None)
    rec.write('/flag', Bool(data=True), 5)
    rec.close()
    rec.write('/flag', Bool(), 6)      # after close: dropped, not an exception in shutdown paths
    assert (rec.messages_written, rec.messages_dropped) == (1, 1)
    with pytest.raises(Exception, match='exists'):
        McapRecorder(str(tmp_path / 'x.mcap'))


def test_bad_options_are_refused(tmp_path):
    for bad in (dict(chunk_size_bytes=0), dict(flush_interval_s=0), dict(compression='gzip'),
                dict(split_size_bytes=10), dict(split_duration_s=-1.0)):
        with pytest.raises(ValueError):
            McapRecorder(str(tmp_path / 'y.mcap'), RecorderOptions(**bad))
    assert not (tmp_path / 'y.mcap').exists()


def test_close_from_inside_a_write_like_a_signal_handler(tmp_path):
    """close() re-entered in the middle of an inline write (a SIGTERM handler's path)."""
    from std_msgs.msg import Bool

    from catenary_ros.recording.loader import inspect_recording
    path = tmp_path / 'sig.mcap'
    rec = McapRecorder(str(path), RecorderOptions(background=False))
    rec.register('/flag', Bool, None)

    class Interrupting(dict):
        def get(self, *args):
            rec.close()      # runs while write() is still filling the chunk
            return dict.get(self, *args)
    rec._sequence = Interrupting()
    rec.write('/flag', Bool(data=True), 1)
    rec.write('/flag', Bool(data=False), 2)      # after the close: dropped, no exception
    assert rec.closed and rec.messages_dropped == 1
    assert inspect_recording(path).message_count == 1


def test_close_while_another_thread_writes(tmp_path):
    import threading

    from std_msgs.msg import Bool

    from catenary_ros.recording.loader import inspect_recording
    path = tmp_path / 'threads.mcap'
    rec = McapRecorder(str(path), RecorderOptions(chunk_size_bytes=2048))
    rec.register('/flag', Bool, None)
    started = threading.Event()

    def writer():
        k = 0
        while not rec.closed:
            rec.write('/flag', Bool(data=bool(k % 2)), k)
            k += 1
            if k == 500:
                started.set()
    thread = threading.Thread(target=writer)
    thread.start()
    assert started.wait(10)
    rec.close()
    thread.join(10)
    info = inspect_recording(path)               # complete and indexed
    assert 500 <= info.message_count <= rec.messages_written


def test_packed_chunks_are_the_bytes_mcaps_own_writer_writes(tmp_path):
    """The recorder packs message records itself (open_chunk.py, BatchWriter.add_chunk). Given
    the same CDR bytes (serialized once: rclpy leaves padding bytes undefined) and the same chunk
    boundaries, its file is identical byte for byte to the one mcap's Writer.add_message makes,
    through write() or write_many()."""
    from rclpy.serialization import serialize_message

    from recording_samples import make_message, qos
    types = topic_types()
    rates = {'/catenary/wire_profile': 25, '/diagnostics': 100}
    steps = [[(topic, serialize_message(make_message(topic, k, k * 1_000_000)))
              for topic in types if k % rates.get(topic, 1) == 0]
             for k in range(170)]
    files = {}
    for batched, fast in ((False, True), (True, True), (True, False)):
        path = tmp_path / f'batched_{batched}_fast_{fast}.mcap'
        rec = McapRecorder(str(path), RecorderOptions(background=False, flush_interval_s=3600.0))
        assert rec._files.writer.fast, 'mcap changed its Writer: BatchWriter falls back to add_message'
        rec._files.writer.fast = fast        # False: every message through mcap's own add_message()
        for topic, cls in types.items():
            rec.register(topic, cls, qos(100))
        for k, messages in enumerate(steps):
            if batched:
                rec.write_many(tuple(t for t, _ in messages), [d for _, d in messages], k * 1_000_000)
            else:
                for topic, data in messages:
                    rec.write(topic, data, k * 1_000_000)
            if k == 120:
                rec.flush()   # a chunk boundary at the same place in all files
        rec.close()
        files[(batched, fast)] = path.read_bytes()
    reference = files[(True, False)]
    assert len(reference) > 10_000
    assert files[(False, True)] == reference
    assert files[(True, True)] == reference


def _fast_steps(steps: int) -> list:
    """The fast topics' CDR bytes per step, serialized once (rclpy leaves padding bytes undefined)."""
    from rclpy.serialization import serialize_message

    from recording_samples import make_message
    fast = tuple(t for t in topic_types() if t not in ('/catenary/wire_profile', '/diagnostics'))
    return [(fast, [serialize_message(make_message(t, k, k * 1_000_000)) for t in fast]) for k in range(steps)]


def _record_steps(rec, steps: list, flush_at: int):
    """Records the steps, a flush() after step `flush_at`, and closes."""
    from recording_samples import qos
    for topic, cls in topic_types().items():
        rec.register(topic, cls, qos(100))
    for k, (topics, datas) in enumerate(steps):
        rec.write_many(topics, datas, k * 1_000_000)
        if k == flush_at:
            rec.flush()
    rec.close()


def test_chunks_packed_in_blocks_with_gil_hand_overs_are_the_same_bytes(tmp_path, monkeypatch):
    """The writer thread packs a chunk's records a block at a time (open_chunk.BLOCK_BYTES) and
    sleeps between two blocks, so that the node's loop gets the GIL within one block's work. With
    blocks of 4 steps, the file is byte for byte the inline recorder's (whole-chunk blocks, no
    pauses, compressed in the caller), and the writer thread paused at least once per block."""
    from catenary_ros.recording import open_chunk, writer
    from catenary_ros.recording.open_chunk import HEADER_BYTES
    steps, flush_at = _fast_steps(400), 150
    inline = tmp_path / 'inline.mcap'
    _record_steps(McapRecorder(str(inline), RecorderOptions(background=False, flush_interval_s=3600.0)),
                  steps, flush_at)
    pauses = []
    monkeypatch.setattr(open_chunk, 'BLOCK_BYTES', 2 * 1024)
    monkeypatch.setattr(writer, '_hand_over_the_gil', lambda: pauses.append(1))
    blocked = tmp_path / 'blocked.mcap'
    background = McapRecorder(str(blocked), RecorderOptions(flush_interval_s=3600.0))
    _record_steps(background, steps, flush_at)
    assert blocked.read_bytes() == inline.read_bytes()
    smallest_step = min(sum(map(len, datas)) + HEADER_BYTES * len(datas) for _, datas in steps)
    assert smallest_step >= 512      # so a block is at most 4 steps: chunks of 151 and 249 steps, 101 blocks
    assert len(pauses) >= -(-(flush_at + 1) // 4) + -(-(len(steps) - flush_at - 1) // 4)


def test_write_many_refuses_bad_arguments(tmp_path):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Bool
    rec = McapRecorder(str(tmp_path / 'many.mcap'), RecorderOptions(background=False))
    rec.register('/a', Bool, None)
    rec.register('/b', Bool, None)
    data = serialize_message(Bool(data=True))
    with pytest.raises(KeyError, match='/c'):
        rec.write_many(('/a', '/c'), [data, data], 0)
    with pytest.raises(ValueError, match='2 topics but 1'):
        rec.write_many(('/a', '/b'), [data], 0)
    with pytest.raises(ValueError, match='once per call'):
        rec.write_many(('/a', '/a'), [data, data], 0)
    with pytest.raises(TypeError, match='Bool'):
        rec.write_many(('/a',), [Bool()], 0)
    with pytest.raises(ValueError, match='negative'):
        rec.write_many(('/a',), [data], -5)
    rec.write_many(('/a', '/b'), [data, data], 7)
    rec.close()
    rec.write_many(('/a', '/b'), [data, data], 8)     # after close: dropped, counted
    assert (rec.messages_written, rec.messages_dropped) == (2, 2)


def test_memory_kept_per_closed_chunk_is_small(tmp_path):
    """A recording keeps nothing in memory per closed chunk, neither of its messages nor of its
    chunk index (written to a temporary file until the summary needs it). mcap's own ChunkIndex
    objects took ~1 KB per chunk, ~8 MB per hour of a 1 kHz run; kept serialized in memory, ~290 B."""
    import gc
    import tracemalloc

    from rclpy.serialization import serialize_message

    from recording_samples import make_message, qos
    types = topic_types()
    fast = tuple(t for t in types if t not in ('/catenary/wire_profile', '/diagnostics'))
    datas = [serialize_message(make_message(t, 1, 1000)) for t in fast]
    rec = McapRecorder(str(tmp_path / 'mem.mcap'), RecorderOptions(chunk_size_bytes=16 * 1024, fsync=False))
    for topic, cls in types.items():
        rec.register(topic, cls, qos(100))

    def steps(k0, n):
        for k in range(k0, k0 + n):
            rec.write_many(fast, datas, k * 1_000_000)
        rec.flush()

    steps(0, 3000)
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        steps(3000, 12000)
        gc.collect()
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    rec.close()
    retained = sum(stat.size_diff for stat in after.compare_to(before, 'filename'))
    with open(tmp_path / 'mem.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.message_count == 15000 * len(fast)
    n_chunks = sum(1 for index in summary.chunk_indexes if index.message_start_time >= 3000 * 1_000_000)
    assert n_chunks > 200
    # (a serialized chunk index is ~170 B; one chunk's buffers may still be referenced by the writer thread:
    # the last one, allocated while tracing, where the last one before it was not traced)
    assert retained < 16 * n_chunks + 16 * 1024, (retained, n_chunks)
