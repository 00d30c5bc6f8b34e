"""Chunk compression (zstd and the CRC of the uncompressed bytes) in a helper process.

Why a process: the recorder's writer thread compresses a ~1 MB chunk about once a second
(~2 ms of zstd and CRC). Both release the GIL, yet the node's loop, in the same process, wakes
late while they run: a thread sleeping 0.2 ms at a time beside compress + CRC of the sim's real
chunks, interleaved in 0.4 s segments (30 per case), was late by 1.2 / 1.6 ms at p99 with them
in a thread, 0.40 / 0.50 ms with them in another process, 0.37 / 0.39 ms with nothing beside it.
So the writer thread hands the bytes to this process through a pipe (a write() of the chunk)
and writes the answer into the file itself: the file, its crash bound and its errors stay where
they were (writer.py).

The helper runs at SCHED_IDLE: on a machine whose cores are all busy (the node's loop, its DDS
threads, a controller), the kernel lets any of them preempt it at once when it wakes, instead
of waiting for the helper's time slice. A chunk takes ~2 ms of its CPU per second of recording;
if it is starved anyway (or hangs), it has `answer_timeout_s` to take the chunk and as long
to answer, then it is killed and the writer thread compresses itself.

The helper ignores SIGINT and SIGTERM: a Ctrl-C reaches the whole process group, and the node
still has its last chunk to write. It exits when its input closes: the recorder's close(), or
the end of the node, however it ends (SIGKILL included). If it is gone or answers nonsense,
the recorder compresses in its own thread from then on and loses nothing.

Protocol on the pipes: request = u64 length + the bytes; answer = u32 CRC + u64 length + the
zstd frame, exactly what zstandard.ZstdCompressor(level).compress() returns.
"""
from __future__ import annotations

import fcntl
import os
import select
import signal
import struct
import subprocess
import sys
import zlib
from typing import Optional, Tuple

#: zstandard.compress()'s default level, which mcap's Writer uses
ZSTD_LEVEL = 3
_REQUEST = struct.Struct('<Q')
_ANSWER = struct.Struct('<IQ')
_F_SETPIPE_SZ = 1031          # Linux; a 1 MiB pipe takes a chunk in one write()
_PIPE_BYTES = 1 << 20
_PACKAGE_PARENT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class CompressorGone(RuntimeError):
    """The helper process is not there (any more) or broke the protocol."""


def _read_exactly(fd: int, n: int, timeout_s: Optional[float] = None) -> bytes:
    parts, left = [], n
    while left:
        if timeout_s is not None and not select.select([fd], [], [], timeout_s)[0]:
            raise TimeoutError(f'no answer within {timeout_s} s')
        part = os.read(fd, min(left, _PIPE_BYTES))
        if not part:
            raise EOFError
        parts.append(part)
        left -= len(part)
    return b''.join(parts) if len(parts) != 1 else parts[0]


def _write_all(fd: int, data, timeout_s: Optional[float] = None) -> None:
    """All of data to fd; with a timeout, fd must be non-blocking (a stopped reader must not hang us)."""
    view = memoryview(data).cast('B')
    while view:
        try:
            view = view[os.write(fd, view):]
        except BlockingIOError:
            if not select.select([], [fd], [], timeout_s)[1]:
                raise TimeoutError(f'the chunk not taken within {timeout_s} s') from None


def _widen_pipe(fd: int) -> None:
    try:
        fcntl.fcntl(fd, _F_SETPIPE_SZ, _PIPE_BYTES)
    except OSError:       # above /proc/sys/fs/pipe-max-size, or not Linux: more write() calls
        pass


class CompressorProcess:
    """One helper process, used by one writer thread (not thread-safe)."""

    def __init__(self, level: int = ZSTD_LEVEL, answer_timeout_s: float = 2.0):
        self.level = int(level)
        self.answer_timeout_s = float(answer_timeout_s)
        self._proc: Optional[subprocess.Popen] = None

    @property
    def pid(self) -> Optional[int]:
        return self._proc.pid if self._proc is not None else None

    def start(self) -> None:
        # The helper imports this module from where this process found it, whatever its PYTHONPATH.
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(p for p in (_PACKAGE_PARENT, env.get('PYTHONPATH')) if p)
        self._proc = subprocess.Popen([sys.executable, '-m', __name__, str(self.level)],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0,
                                      close_fds=True, env=env)
        _widen_pipe(self._proc.stdin.fileno())
        os.set_blocking(self._proc.stdin.fileno(), False)    # see _write_all

    def compress(self, data) -> Tuple[bytes, int]:
        """(zstd frame, CRC-32 of data); CompressorGone if the helper cannot answer."""
        proc = self._proc
        if proc is None:
            raise CompressorGone('not started')
        timeout = self.answer_timeout_s
        try:
            _write_all(proc.stdin.fileno(), _REQUEST.pack(len(data)), timeout)
            _write_all(proc.stdin.fileno(), data, timeout)
            out = proc.stdout.fileno()
            crc, size = _ANSWER.unpack(_read_exactly(out, _ANSWER.size, timeout))
            if size > 2 * len(data) + 1024:
                raise ValueError(f'answer of {size} bytes for {len(data)}')
            return _read_exactly(out, size, timeout), crc
        except (OSError, EOFError, ValueError) as exc:    # TimeoutError is an OSError
            proc.kill()
            self.close()
            raise CompressorGone(f'compressor process {proc.pid}: {exc!r}') from None

    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is None:
            return
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()
            except OSError:
                pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def serve(level: int, stdin_fd: int = 0, stdout_fd: int = 1) -> int:
    """The helper's loop: answer requests until the input closes."""
    import zstandard
    from catenary_ros.nodes.heap import limit_heap_fragmentation
    limit_heap_fragmentation()    # its ~1 MB buffers go back to the system when freed, as in the node
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):      # not Linux: an ordinary priority
        pass
    _widen_pipe(stdout_fd)
    compressor = zstandard.ZstdCompressor(level=level)
    while True:
        try:
            (size,) = _REQUEST.unpack(_read_exactly(stdin_fd, _REQUEST.size))
            data = _read_exactly(stdin_fd, size) if size else b''
        except EOFError:
            return 0
        frame = compressor.compress(data)
        _write_all(stdout_fd, _ANSWER.pack(zlib.crc32(data), len(frame)))
        _write_all(stdout_fd, frame)


if __name__ == '__main__':
    sys.exit(serve(int(sys.argv[1]) if len(sys.argv) > 1 else ZSTD_LEVEL))
