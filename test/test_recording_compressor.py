"""The recorder's compressor helper process (catenary_ros/recording/compressor.py).

It must give exactly the bytes in-process compression gives, survive the signals a Ctrl-C sends
the whole process group, cost no message when it dies, and never outlive its recorder or process.
"""
import os
import signal
import subprocess
import sys
import textwrap
import zlib

import numpy as np
import pytest

pytest.importorskip('rclpy')

from mcap.reader import make_reader  # noqa: E402

from catenary_ros.recording.compressor import CompressorProcess  # noqa: E402
from catenary_ros.recording.scan import scan  # noqa: E402
from catenary_ros.recording.writer import McapRecorder, RecorderOptions  # noqa: E402
from recording_samples import process_ended  # noqa: E402


#: The helper runs at SCHED_IDLE: with every core busy (a loaded CI machine) it may wait seconds for a
#: time slice, which the recorder answers by compressing itself. The tests of its bytes and memory wait.
PATIENT_S = 60.0


def _recorder(path, **options):
    from std_msgs.msg import Float64MultiArray
    rec = McapRecorder(str(path), RecorderOptions(chunk_size_bytes=16 * 1024, **options))
    rec.register('/samples', Float64MultiArray, None)
    return rec


def _write(rec, first: int, count: int) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray
    rng = np.random.default_rng(first)
    for k in range(first, first + count):
        data = serialize_message(Float64MultiArray(data=rng.normal(size=40).round(3).tolist()))
        rec.write_many(('/samples',), [data], k * 1_000_000)


def _recording_with_helper(path):
    """A recorder that has written 300 messages and one chunk, so its helper runs; and the helper's pid."""
    rec = _recorder(path)
    _write(rec, 0, 300)
    rec.flush()
    assert rec.compressor_pid is not None
    return rec, rec.compressor_pid


def _messages(path) -> int:
    with open(path, 'rb') as stream:
        return sum(1 for _ in make_reader(stream, validate_crcs=True).iter_messages())


def test_the_helper_gives_the_bytes_of_zstandard_in_process():
    import zstandard
    rng = np.random.default_rng(1)
    samples = [b'', os.urandom(10), rng.normal(size=200_000).round(2).tobytes(), b'ab' * 600_000]
    helper = CompressorProcess(level=3, answer_timeout_s=PATIENT_S)
    helper.start()
    try:
        for data in samples:
            frame, crc = helper.compress(data)
            assert frame == zstandard.ZstdCompressor(level=3).compress(data)
            assert crc == zlib.crc32(data)
    finally:
        helper.close()
    assert helper.pid is None


def test_the_helper_ignores_the_signals_of_a_ctrl_c(tmp_path):
    path = tmp_path / 'sigint.mcap'
    rec, pid = _recording_with_helper(path)
    os.kill(pid, signal.SIGINT)
    os.kill(pid, signal.SIGTERM)
    _write(rec, 300, 300)
    rec.flush()
    assert rec.compressor_pid == pid and rec.compressor_failure is None
    rec.close()
    assert _messages(path) == 600
    assert process_ended(pid)


def test_a_killed_helper_costs_no_message(tmp_path):
    path = tmp_path / 'killed.mcap'
    rec, pid = _recording_with_helper(path)
    assert rec.compression_site == f'helper process {pid}'
    os.kill(pid, signal.SIGKILL)
    _write(rec, 300, 300)        # chunks after the kill: compressed in the writer thread
    rec.close()
    assert rec.compressor_failure is not None and str(pid) in rec.compressor_failure
    assert rec.compression_site.startswith('writer thread (the helper process failed: ')
    assert rec.compressor_pid is None
    report = scan(str(path))
    assert report.complete and not report.damage
    assert _messages(path) == rec.messages_written == 600


def test_no_helper_without_zstd_or_without_the_option(tmp_path):
    assert _recorder(tmp_path / 'fresh.mcap').compression_site == 'helper process (started with the first chunk)'
    for name, options, site in (('lz4', dict(compression='lz4'), 'writer thread'),
                                ('off', dict(compressor_process=False), 'writer thread'),
                                ('inline', dict(background=False), 'caller')):
        rec = _recorder(tmp_path / f'{name}.mcap', **options)
        assert rec.compression_site == site, name
        _write(rec, 0, 300)
        rec.flush()
        assert rec.compressor_pid is None, name
        rec.close()
        assert _messages(tmp_path / f'{name}.mcap') == 300


def test_the_helper_ends_with_its_process_even_killed(tmp_path, wait_until):
    """A SIGKILLed recording process leaves no helper behind: its input closes, it exits."""
    script = textwrap.dedent(f'''
        import sys, time
        sys.path[:0] = {[p for p in sys.path if p]!r}
        from test_recording_compressor import _recorder, _write
        rec = _recorder({str(tmp_path / 'orphan.mcap')!r})
        _write(rec, 0, 300)
        rec.flush()
        print(rec.compressor_pid, flush=True)
        time.sleep(60)
    ''')
    proc = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE, text=True,
                            cwd=os.path.dirname(__file__))
    try:
        pid = int(proc.stdout.readline())
        assert not process_ended(pid)
        proc.kill()
        proc.wait(10)
        wait_until(lambda: process_ended(pid), 10, f'the helper {pid} to exit after its recorder process was killed')
    finally:
        proc.kill()
        proc.wait()


def test_a_hung_helper_is_given_up_on_and_costs_no_message(tmp_path, monkeypatch):
    """A helper that stops answering (here: SIGSTOPped; a starved one looks the same) is killed
    after its answer timeout, and the writer thread compresses the chunks itself."""
    import functools
    from catenary_ros.recording import writer
    monkeypatch.setattr(writer, 'CompressorProcess', functools.partial(CompressorProcess, answer_timeout_s=0.3))
    path = tmp_path / 'hung.mcap'
    rec, pid = _recording_with_helper(path)
    os.kill(pid, signal.SIGSTOP)
    _write(rec, 300, 300)
    rec.close()
    assert rec.compressor_failure is not None and 'no answer within 0.3 s' in rec.compressor_failure
    assert process_ended(pid)
    assert _messages(path) == rec.messages_written == 600


def test_the_helper_runs_at_idle_priority(tmp_path):
    """SCHED_IDLE: the node's threads preempt it whenever they wake (see compressor.py)."""
    rec, pid = _recording_with_helper(tmp_path / 'idle.mcap')
    try:
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE
    finally:
        rec.close()


def test_a_stopped_helper_does_not_hang_the_writer_on_a_chunk_larger_than_the_pipe():
    """The pipe holds 1 MiB at most: a 3 MB chunk to a helper that reads nothing must time out, not block."""
    import threading
    from catenary_ros.recording.compressor import CompressorGone
    helper = CompressorProcess(answer_timeout_s=0.3)
    helper.start()
    pid = helper.pid
    os.kill(pid, signal.SIGSTOP)
    outcome = []

    def compress():
        try:
            helper.compress(os.urandom(3_000_000))
            outcome.append('answered')
        except CompressorGone as exc:
            outcome.append(str(exc))
    thread = threading.Thread(target=compress, daemon=True)
    thread.start()
    thread.join(20)
    assert not thread.is_alive(), 'compress() blocked on a helper that takes nothing'
    assert outcome and 'not taken within 0.3 s' in outcome[0]
    assert process_ended(pid) and helper.pid is None


def _rss_mb(pid: int) -> float:
    with open(f'/proc/{pid}/status') as status:
        return next(int(line.split()[1]) for line in status if line.startswith('VmRSS:')) / 1024.0


def test_the_helper_keeps_its_memory_over_many_chunks():
    """With glibc's defaults the helper's heap kept the freed ~1 MB request and answer buffers: its RSS grew
    ~10 MB per 300 chunks (15.5 -> 39 MB over 1,500, i.e. ~12 minutes of recording). It sets the node's
    mallopt() values (nodes/heap.py) itself and stays flat."""
    rng = np.random.default_rng(3)
    pool = [rng.normal(size=140_000).round(2).tobytes() for _ in range(8)]      # ~1.1 MB, compressible
    helper = CompressorProcess(answer_timeout_s=PATIENT_S)
    helper.start()
    try:
        sizes = rng.uniform(0.5, 1.0, 400)
        for k, share in enumerate(sizes):
            data = pool[k % len(pool)]
            helper.compress(data[:int(len(data) * share)])
            if k == 49:
                warm = _rss_mb(helper.pid)
        grown = _rss_mb(helper.pid) - warm
    finally:
        helper.close()
    assert grown < 4.0, f'helper RSS grew {grown:.1f} MB over 350 chunks'
