"""Memory benchmarks.

- Long run: resident memory (VmRSS from /proc) of `sim` in continuous mode at real-time factor 1 with recording,
  sampled from start-up on: start, after a warm-up, end, and the growth (bench_live.live_run does the run).
- Sweep: peak resident memory of a 64-point speed sweep, `catenary run --json --speed v1 ... v64` in a child
  process (one Simulation per speed, in sequence, as a design study runs them), read from the child's
  rusage (ru_maxrss) when it exits, through a small launcher process (see _LAUNCHER).

    source scripts/env.sh; python -m bench.bench_memory [--points 64] [--long 60]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench._common import SEED
from bench.node_runs import ros_environment


def sweep_speeds(points: int, low_kmh: float = 150.0, high_kmh: float = 300.0) -> list[float]:
    """Evenly spaced speeds, rounded to 0.01 km/h (the seed line's design range, below 70 % of its wave speed)."""
    if points == 1:
        return [high_kmh]
    return [round(low_kmh + i * (high_kmh - low_kmh) / (points - 1), 2) for i in range(points)]


#: Runs argv[1:] and prints its rusage. A child's ru_maxrss also counts the image of the process it was
#: forked from, up to the exec: started from this benchmark after its core stage (~1.2 GB, the modal
#: eigen-solve) the sweep read 1,220 MB, and 158 MB earlier was this process's size too. Started from this
#: small launcher (~10 MB), the figure is the sweep's own peak.
_LAUNCHER = r"""
import os, subprocess, sys
proc = subprocess.Popen(sys.argv[1:], stdin=subprocess.DEVNULL)
_, status, usage = os.wait4(proc.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss, usage.ru_utime + usage.ru_stime, file=sys.stderr)
"""


def sweep_peak_rss(points: int = 64, config: Path = SEED) -> dict:
    speeds = sweep_speeds(points)
    argv = [sys.executable, '-m', 'catenary_ros', 'run', '--config', str(config), '--json', '--speed',
            *[f'{v:g}' for v in speeds]]
    env = ros_environment()
    with tempfile.TemporaryFile('w+') as out, tempfile.TemporaryFile('w+') as err:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, '-c', _LAUNCHER, *argv], env=env, stdout=out, stderr=err,
                       stdin=subprocess.DEVNULL, check=True)
        wall = time.perf_counter() - t0
        out.seek(0)
        err.seek(0)
        out, err = out.read(), err.read()
    returncode, peak_kb, cpu_s = err.strip().splitlines()[-1].split()   # ru_maxrss: kilobytes on Linux
    if int(returncode) != 0:
        raise RuntimeError(f'catenary run failed ({returncode}): {err[-2000:]}')
    rows = [json.loads(line) for line in out.splitlines() if line.strip().startswith('{')]
    return {'points': points, 'speeds_kmh': [speeds[0], speeds[-1]], 'command': ' '.join(argv[1:5]) + ' ...',
            'rows': len(rows), 'wall_s': wall, 'cpu_s': float(cpu_s), 'peak_rss_mb': int(peak_kb) / 1024.0}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--points', type=int, default=64)
    parser.add_argument('--long', type=float, default=0.0, help='seconds of the long sim run (0: skip)')
    args = parser.parse_args(argv)
    result = {'sweep': sweep_peak_rss(args.points)}
    if args.long > 0:
        from bench.bench_live import live_run
        result['long_run'] = live_run(args.long, probe=False, jitter_reference=False,
                                      progress=lambda t: print(t, file=sys.stderr, flush=True))
    print(json.dumps(result, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
