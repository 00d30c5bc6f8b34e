"""How much the MCAP recorder's writer thread delays a 1 kHz loop in the same process (no ROS, no physics).

A loop sleeps to 1 kHz deadlines, optionally busy-waits `--busy-us` per tick (the sim's step work holds the GIL
for ~0.6 ms per 1 ms), and writes 7 messages per tick (the sizes of the sim's fast topics) into McapRecorder with
its background writer thread, or into none. Runs alternate recording off / on, `--pairs` times; the table has the
loop's wake-up lateness (p50, p99, max) and the ticks more than 1 ms late. With recording, it also has the worst
lateness while the writer writes a chunk (median over the chunks) next to the same half a second later, when the
writer idles: that pair is the writer's own effect, apart from the machine's stalls. Not a test: the numbers depend
on the machine.

    python -m bench.bench_recorder_gil [--seconds 15] [--pairs 2] [--busy-us 600] [--chunk-kib 1024]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: CDR sizes of the sim's 7 fast messages of one step, roughly
MESSAGE_BYTES = (60, 80, 90, 140, 180, 44, 360)


def watch_chunk_writes(recorder) -> list:
    """(start, end) monotonic times of each chunk the writer thread writes, appended as it goes."""
    windows, files = [], recorder._files
    write_chunk = files.write_chunk

    def timed(chunk, pause=None):
        start = time.monotonic()
        write_chunk(chunk, pause)
        windows.append((start, time.monotonic()))
    files.write_chunk = timed
    return windows


def worst_lateness_in(wakes: np.ndarray, late_ms: np.ndarray, windows: list, shift_s: float = 0.0) -> list:
    """Per window (start, end), shifted by shift_s, the worst lateness of the loop's wake-ups that
    were due or came within it."""
    due = wakes - late_ms * 1e-3
    worst = []
    for start, end in windows:
        inside = (wakes >= start + shift_s) & (due <= end + shift_s)
        if inside.any():
            worst.append(float(late_ms[inside].max()))
    return worst


def lateness_during_writes(wakes: np.ndarray, late_ms: np.ndarray, windows: list) -> dict:
    """The loop's worst lateness while the writer wrote a chunk (median over the chunks), and the
    same in windows as long half a second later, when it idles: the machine's own stalls hit both
    alike, so the difference is the writer's (its GIL holds)."""
    during = worst_lateness_in(wakes, late_ms, windows)
    idle = worst_lateness_in(wakes, late_ms, windows, shift_s=0.5)
    median = lambda x: float(np.median(x)) if x else None      # noqa: E731
    return {'chunk_writes': len(windows), 'write_ms_p50': median([1e3 * (b - a) for a, b in windows]),
            'worst_in_write_p50_ms': median(during), 'worst_in_idle_p50_ms': median(idle)}


def run_loop(seconds: float, busy_s: float, recorder) -> dict:
    topics = tuple(f'/bench/t{i}' for i in range(len(MESSAGE_BYTES)))
    datas = [os.urandom(n) for n in MESSAGE_BYTES]
    work = np.ones(2000)
    period, late, wakes, log_ns = 0.001, [], [], 0
    windows = watch_chunk_writes(recorder) if recorder is not None else []
    next_s = time.monotonic()
    end = next_s + seconds
    while next_s < end:
        next_s += period
        wait = next_s - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        woke = time.monotonic()
        late.append(woke - next_s)
        wakes.append(woke)
        busy_until = time.perf_counter() + busy_s
        while time.perf_counter() < busy_until:
            work.sum()
        if recorder is not None:
            log_ns += 1_000_000
            recorder.write_many(topics, datas, log_ns)
    ms = 1e3 * np.array(late)
    during = lateness_during_writes(np.array(wakes), ms, windows) if recorder is not None else {}
    return {'p50_ms': float(np.percentile(ms, 50)), 'p99_ms': float(np.percentile(ms, 99)),
            'max_ms': float(ms.max()), 'over_1ms': int((ms > 1.0).sum()), 'ticks': len(ms), **during}


def measure(recording: bool, seconds: float, busy_s: float, chunk_bytes: int) -> dict:
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64MultiArray

    from catenary_ros.recording.writer import McapRecorder, RecorderOptions
    if not recording:
        return dict(run_loop(seconds, busy_s, None), recording=False)
    with tempfile.TemporaryDirectory(prefix='bench_recorder_gil_') as tmp:
        recorder = McapRecorder(os.path.join(tmp, 'bench.mcap'), RecorderOptions(chunk_size_bytes=chunk_bytes))
        for i in range(len(MESSAGE_BYTES)):
            recorder.register(f'/bench/t{i}', Float64MultiArray, QoSProfile(depth=10))
        try:
            result = run_loop(seconds, busy_s, recorder)
        finally:
            recorder.close()
    return dict(result, recording=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=15.0, help='wall s per run')
    ap.add_argument('--pairs', type=int, default=2)
    ap.add_argument('--busy-us', type=float, default=600.0, help='busy work per tick [us], holding the GIL')
    ap.add_argument('--chunk-kib', type=int, default=1024, help="the recorder's chunk size [KiB]")
    ap.add_argument('--json', type=Path)
    a = ap.parse_args(argv)
    runs = [measure(recording, a.seconds, a.busy_us * 1e-6, a.chunk_kib * 1024)
            for _ in range(a.pairs) for recording in (False, True)]
    print(f'1 kHz loop, {a.busy_us:g} us busy per tick, {a.chunk_kib} KiB chunks, {a.seconds:g} s per run')
    print(f'{"recording":<10} {"p50 ms":>8} {"p99 ms":>8} {"max ms":>8} {"> 1 ms":>8}   '
          f'{"chunks":>6} {"write ms":>8} {"worst in write":>14} {"0.5 s later":>11}')
    for r in runs:
        line = (f'{"on" if r["recording"] else "off":<10} {r["p50_ms"]:>8.3f} {r["p99_ms"]:>8.3f} {r["max_ms"]:>8.2f} '
                f'{r["over_1ms"]:>8d}')
        if r.get('worst_in_write_p50_ms') is not None:
            line += (f'   {r["chunk_writes"]:>6d} {r["write_ms_p50"]:>8.2f} {r["worst_in_write_p50_ms"]:>14.3f} '
                     f'{r["worst_in_idle_p50_ms"]:>11.3f}')
        print(line)
    if a.json:
        a.json.write_text(json.dumps({'busy_us': a.busy_us, 'chunk_kib': a.chunk_kib, 'seconds': a.seconds,
                                      'runs': runs}, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
