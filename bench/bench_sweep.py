"""A speed sweep on one process against the same sweep on every CPU (`catenary run --jobs`).

Design studies run many independent passes. `catenary run --speed v1 ... vN --jobs 0` runs them on one worker
process per CPU (catenary_ros/core/sweep.py). This runs the same N-speed sweep of the seed line (config
defaults) with `--jobs 1` and `--jobs 0`, alternated in pairs, each in a child process timed from start to exit
(interpreter start-up, the workers' start and imports included), and reports the wall time of each, the
speed-up (median of the pairs' ratios) and whether the two gave the same rows (everything but `wall_s`).

    python bench/bench_sweep.py [--points 8] [--pairs 2] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_memory import SEED, sweep_speeds  # noqa: E402
from node_runs import ros_environment  # noqa: E402
from catenary_ros.core.sweep import available_cpus  # noqa: E402


def timed_sweep(speeds: list[float], jobs: int, config: Path = SEED) -> tuple[float, list[dict]]:
    """Wall seconds of `catenary run --json --jobs JOBS --speed ...` and its rows."""
    argv = [sys.executable, '-m', 'catenary_ros', 'run', '--config', str(config), '--json', '--jobs', str(jobs),
            '--speed', *[f'{v:g}' for v in speeds]]
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=ros_environment(), capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f'catenary run --jobs {jobs} failed ({done.returncode}): {done.stderr[-2000:]}')
    return wall, [json.loads(line) for line in done.stdout.splitlines() if line.startswith('{')]


def parallel_speedup(points: int = 8, pairs: int = 2, progress=None) -> dict:
    speeds = sweep_speeds(points, 200.0, 300.0)
    serial, parallel, same = [], [], True
    for i in range(pairs):
        for jobs, walls in ((1, serial), (0, parallel)):
            wall, rows = timed_sweep(speeds, jobs)
            walls.append(wall)
            if jobs == 1:
                reference = rows
            else:
                same &= [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows] == \
                        [{k: v for k, v in r.items() if k != 'wall_s'} for r in reference]
            if progress:
                progress(f'  sweep {i + 1}/{pairs} --jobs {jobs}: {len(rows)} rows in {wall:.1f} s')
    return {'points': points, 'speeds_kmh': [speeds[0], speeds[-1]], 'cpus': available_cpus(), 'pairs': pairs,
            'wall_s_jobs_1': serial, 'wall_s_jobs_all': parallel,
            'speedup': statistics.median(s / p for s, p in zip(serial, parallel)), 'same_rows': same}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--points', type=int, default=8)
    parser.add_argument('--pairs', type=int, default=2)
    parser.add_argument('--json', metavar='FILE', help='also write the result here')
    args = parser.parse_args(argv)
    result = parallel_speedup(args.points, args.pairs, progress=lambda t: print(t, file=sys.stderr, flush=True))
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
