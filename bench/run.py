"""All benchmarks with one command: a table and a results file (bench-results/results.json unless --json says).

    source scripts/env.sh                 # after scripts/setup_env.sh: the venv, AMENT_PREFIX_PATH, local-only DDS
    python -m bench.run                   # full: ~50 min (a 5-min live run, 4 1-min live runs, a 30-min memory run)
    python -m bench.run --quick           # < 1 min: no loop stage

Stages, in this order (each one alone on the machine; the results file is rewritten after each, so an interrupted
run keeps what it measured):
  core        bench_core.run(): step cost vs the LAPACK banded-solve bound, batch real-time factor; the same for
              the reduced (modal) method beside the direct one
  loop        what serving a 2 ms tick and a 1 kHz command stream costs through rclpy's executor and through
              the sim node's StepLoop, alternated on an empty node (bench_loop_overhead.py)
  throughput  sim at real_time_factor 0 with and without recording, alternated: steps/s, recording overhead
  live        sim at 1 kHz, real time, all fast topics every step, recording, continuous, with a command probe:
              achieved factor, tick/step lateness, deadline misses, command-to-effect latency, plus a bare
              1 kHz sleep loop beside it as the machine's own jitter reference (bench_live.py)
  live_recording  the same live loop (no probe) without and with recording, alternated: achieved factor and
              tick lateness of each (recording costs the live loop little)
  sweep       peak RSS of a 64-point speed sweep (`catenary run --speed ...`, bench_memory.py); full only
  sweep_parallel  an 8-speed sweep with `catenary run --jobs 1` and `--jobs 0` (a worker per CPU), alternated:
              wall-time speed-up, same rows (bench_sweep.py); full only
  sweep_reuse the same 8 speeds in one process, a new Simulation per pass against one analyses.PassRunner
              (what a sweep does), alternated: CPU-time speed-up, same rows (bench_sweep.py --reuse); full only
  memory      RSS of sim from start-up to the end of a 30-min continuous run (quick: the live run's)
The headline keys at the top level of the JSON (null where a stage was skipped); the stages' own dicts below.
See README.md, "Benchmarks".
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from bench import node_runs  # noqa: F401  (makes DDS local for this process)
from bench._common import add_output_argument, machine, nested, rss_slope_mb_per_h, write_json

FULL = dict(loop_s=5.0, loop_pairs=3, live_s=300.0, memory_s=1800.0, throughput_s=20.0, throughput_pairs=3,
            sweep_points=64,
            live_recording_s=60.0, live_recording_pairs=2, sweep_parallel_points=8, sweep_parallel_pairs=2,
            sweep_reuse_points=8, sweep_reuse_pairs=2)
#: within a minute, with a margin for a slow host: no loop stage (its comparison needs seconds per run
#: to mean anything), short runs, the core stage's short plan (bench_core.run(quick=True))
QUICK = dict(loop_s=0.0, loop_pairs=0, live_s=10.0, memory_s=0.0, throughput_s=2.0, throughput_pairs=1, sweep_points=0,
             live_recording_s=2.0, live_recording_pairs=1, sweep_parallel_points=0, sweep_parallel_pairs=0,
             sweep_reuse_points=0, sweep_reuse_pairs=0)


def _log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def summary_keys(r: dict) -> dict:
    """The headline keys from the stages' results (None where not measured)."""
    core = r.get('core') or {}
    batch_rtf = core.get('batch_rtf')
    if batch_rtf is None:
        batch_rtf = nested(core, 'batch', 'batch_rtf')
    live = r.get('live')
    memory = r.get('memory')
    return {
        'step_us': core.get('step_us'),
        'lapack_bound_us': core.get('lapack_bound_us'),
        'step_ratio': core.get('step_ratio'),
        'batch_rtf': batch_rtf,
        'batch_rtf_converged': nested(core, 'batch_converged', 'batch_rtf'),
        'reduced_step_us': core.get('reduced_step_us'),
        'reduced_to_direct': core.get('reduced_to_direct'),
        'reduced_step_ratio': core.get('reduced_step_ratio'),
        'batch_rtf_reduced': core.get('batch_rtf_reduced'),
        'reduced_dropper_product_us': nested(core, 'reduced_step_cost', 'dropper_product_us'),
        'reduced_rtf_bound': nested(core, 'reduced_step_cost', 'rtf_bound_from_dropper_product'),
        'batch_rtf_reduced_stepping': core.get('batch_rtf_reduced_stepping'),
        'batch_converged_settings': None if nested(core, 'batch_converged') is None else
        f"element {nested(core, 'batch_converged', 'element_length_m')} m, "
        f"dt {nested(core, 'batch_converged', 'time_step_s')} s",
        'loop_tick_us_executor': nested(r.get('loop'), 'summary', 'ticks', 'executor_us_per_event'),
        'loop_tick_us_step_loop': nested(r.get('loop'), 'summary', 'ticks', 'step_loop_us_per_event'),
        'loop_commands_cpu_ratio': nested(r.get('loop'), 'summary', 'ticks_and_commands', 'ratio'),
        'live_rtf': nested(live, 'sim', 'real_time_factor_achieved_overall'),
        'live_sim_cpu_pct': nested(live, 'sim_cpu_pct'),
        'live_p50_late_ms': nested(live, 'sim', 'tick_lateness', 'p50_ms'),
        'live_p99_late_ms': nested(live, 'sim', 'tick_lateness', 'p99_ms'),
        'live_max_late_ms': nested(live, 'sim', 'tick_lateness', 'max_ms'),
        'live_step_p99_late_ms': nested(live, 'sim', 'step_lateness', 'p99_ms'),
        'live_deadline_misses': nested(live, 'sim', 'deadline_misses'),
        'machine_jitter_p99_ms': nested(live, 'machine_jitter_1khz', 'p99_ms'),
        'cmd_latency_p50_ms': nested(live, 'command_latency', 'latency', 'p50_ms'),
        'cmd_latency_p99_ms': nested(live, 'command_latency', 'latency', 'p99_ms'),
        'recording_overhead_pct': nested(r.get('throughput'), 'recording_overhead_pct'),
        'live_rtf_recording_off': nested(r.get('live_recording'), 'rtf_without'),
        'live_rtf_recording_on': nested(r.get('live_recording'), 'rtf_with'),
        'recording_live_rtf_cost_pct': nested(r.get('live_recording'), 'rtf_cost_pct'),
        'recording_bytes_per_sim_s': nested(live, 'recording_bytes_per_sim_s'),
        'rss_start_mb': nested(memory, 'rss_mb', 'start'),
        'rss_end_mb': nested(memory, 'rss_mb', 'end'),
        'rss_growth_mb': nested(memory, 'rss_mb', 'growth'),
        'rss_growth_after_warmup_mb': nested(memory, 'rss_mb', 'growth_after_warm'),
        'rss_slope_mb_per_h': rss_slope_mb_per_h(memory),
        'memory_run_s': nested(memory, 'wall_s'),
        'sweep_peak_rss_mb': nested(r.get('sweep'), 'peak_rss_mb'),
        'sweep_parallel_speedup': nested(r.get('sweep_parallel'), 'speedup'),
        'sweep_parallel_cpus': nested(r.get('sweep_parallel'), 'cpus'),
        'sweep_reuse_speedup': nested(r.get('sweep_reuse'), 'speedup'),
    }


def _fmt(value, spec='.3g') -> str:
    if value is None:
        return '-'
    return format(value, spec) if isinstance(value, (int, float)) else str(value)


def table(results: dict) -> str:
    k = results
    rows = [
        ('step cost, default mesh [us]', _fmt(k['step_us'], '.1f'), 'within 2x of LAPACK bound'),
        ('LAPACK dpbtrs bound [us]', _fmt(k['lapack_bound_us'], '.1f'), ''),
        ('step / bound', _fmt(k['step_ratio'], '.2f'), '<= 2'),
        ('batch real-time factor (config defaults)', _fmt(k['batch_rtf'], '.2f'), ''),
        (f'batch real-time factor ({k.get("batch_converged_settings") or "converged"})',
         _fmt(k.get('batch_rtf_converged'), '.2f'), '>= 10 (direct)'),
        ('reduced (modal) step [us] / to direct / to bound', ' / '.join(_fmt(k.get(x), f) for x, f in (
            ('reduced_step_us', '.1f'), ('reduced_to_direct', '.2f'), ('reduced_step_ratio', '.2f'))), ''),
        ('batch real-time factor, reduced (with setup / stepping)', ' / '.join(_fmt(k.get(x), '.2f') for x in (
            'batch_rtf_reduced', 'batch_rtf_reduced_stepping')), '>= 50 (reduced)'),
        ('reduced: its dropper product alone [us] / RTF bound from it', ' / '.join(_fmt(k.get(x), f) for x, f in (
            ('reduced_dropper_product_us', '.1f'), ('reduced_rtf_bound', '.0f'))), '(floor)'),
        ('loop: CPU per tick, executor / StepLoop [us]', ' / '.join(_fmt(k.get(x), '.0f') for x in (
            'loop_tick_us_executor', 'loop_tick_us_step_loop')), ''),
        ('loop: CPU with 1 kHz commands, StepLoop / executor', _fmt(k.get('loop_commands_cpu_ratio'), '.2f'), ''),
        ('live real-time factor', _fmt(k['live_rtf'], '.4f'), '1.00 +- 0.5 %'),
        ('live: CPU of the sim process [% of a core]', _fmt(k.get('live_sim_cpu_pct'), '.0f'), ''),
        ('live tick lateness p50 / p99 / max [ms]', ' / '.join(_fmt(k[x], '.2f') for x in (
            'live_p50_late_ms', 'live_p99_late_ms', 'live_max_late_ms')), 'p99 < 1'),
        ('live step lateness p99 [ms]', _fmt(k['live_step_p99_late_ms'], '.2f'), ''),
        ('live deadline misses', _fmt(k['live_deadline_misses'], 'd'), '0'),
        ('machine 1 kHz sleep-loop lateness p99 [ms]', _fmt(k['machine_jitter_p99_ms'], '.2f'), '(reference)'),
        ('command-to-effect p50 / p99 [ms]', f'{_fmt(k["cmd_latency_p50_ms"], ".2f")} / '
                                             f'{_fmt(k["cmd_latency_p99_ms"], ".2f")}', 'p99 < 3'),
        ('live RTF without / with recording', f'{_fmt(k["live_rtf_recording_off"], ".4f")} / '
                                              f'{_fmt(k["live_rtf_recording_on"], ".4f")}', '< 10 % slower'),
        ('recording: max steps/s lower by [%]', _fmt(k['recording_overhead_pct'], '.1f'), '(headroom)'),
        ('recording [KiB per simulated s]', _fmt(None if k['recording_bytes_per_sim_s'] is None else
                                                 k['recording_bytes_per_sim_s'] / 1024, '.0f'), ''),
        ('sim RSS start / end [MB]', f'{_fmt(k["rss_start_mb"], ".1f")} / {_fmt(k["rss_end_mb"], ".1f")}', ''),
        (f'sim RSS growth over {_fmt(k["memory_run_s"], ".0f")} s [MB]', _fmt(k['rss_growth_mb'], '.1f'),
         'no growth beyond noise'),
        ('  ... after warm-up [MB]', _fmt(k['rss_growth_after_warmup_mb'], '.1f'), ''),
        ('  ... trend after 2 min [MB/h]', _fmt(k['rss_slope_mb_per_h'], '.1f'), ''),
        ('64-point sweep peak RSS [MB]', _fmt(k['sweep_peak_rss_mb'], '.0f'), ''),
        (f'sweep wall-time speed-up, --jobs 0 ({_fmt(k.get("sweep_parallel_cpus"), "d")} CPUs) over --jobs 1',
         _fmt(k.get('sweep_parallel_speedup'), '.2f'), ''),
        ('sweep CPU-time speed-up, passes on one Simulation over a new one each',
         _fmt(k.get('sweep_reuse_speedup'), '.2f'), ''),
    ]
    width = max(len(r[0]) for r in rows)
    lines = [f'{"measurement":<{width}}  {"value":>22}  target', '-' * (width + 40)]
    lines += [f'{name:<{width}}  {value:>22}  {target}' for name, value, target in rows]
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--quick', action='store_true', help='short version (under a minute)')
    add_output_argument(parser, 'results.json')
    parser.add_argument('--skip', nargs='*', default=[],
                        choices=['core', 'loop', 'throughput', 'live', 'live_recording', 'sweep', 'sweep_parallel',
                                 'sweep_reuse', 'memory'],
                        help='stages to leave out (their keys are null, unless --reuse has them)')
    parser.add_argument('--reuse', metavar='JSON',
                        help='a previous results file: skipped stages are taken from it (marked in "reused")')
    args = parser.parse_args(argv)
    plan = QUICK if args.quick else FULL
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)

    started = time.perf_counter()
    results: dict = {'benchmark': 'python -m bench.run', 'mode': 'quick' if args.quick else 'full',
                     'started': time.strftime('%Y-%m-%dT%H:%M:%S%z'), 'machine': machine(), 'plan': plan,
                     'stages': {}}
    stages = results['stages']
    out_path = Path(args.json)

    def save() -> None:
        results.update(summary_keys(stages))
        results['machine']['load_average_now'] = list(os.getloadavg())
        write_json(out_path, results)

    previous = json.loads(Path(args.reuse).read_text()) if args.reuse else None

    def stage(name: str, fn) -> None:
        if name in args.skip:
            old = nested(previous, 'stages', name)
            if old is not None:
                stages[name] = old
                results.setdefault('reused', {})[name] = f'{args.reuse} (started {previous.get("started")})'
                save()
                _log(f'[{name}] reused from {args.reuse}')
            else:
                _log(f'[{name}] skipped')
            return
        _log(f'[{name}] ...')
        t0 = time.perf_counter()
        try:
            stages[name] = fn()
        except Exception as exc:       # one failed stage must not lose the others' numbers
            stages[name] = None
            results.setdefault('errors', {})[name] = f'{type(exc).__name__}: {exc}'
            _log(f'[{name}] FAILED: {exc}')
        results.setdefault('stage_wall_s', {})[name] = time.perf_counter() - t0
        save()
        _log(f'[{name}] done in {time.perf_counter() - t0:.0f} s')

    from bench import bench_core, bench_live, bench_loop_overhead, bench_memory, bench_sweep

    def core():
        r = bench_core.run(args.quick)
        if r.get('batch_rtf') is None and isinstance(r.get('batch'), dict):
            r['batch_rtf'] = r['batch'].get('batch_rtf')
        return r

    stage('core', core)
    if plan['loop_s']:
        stage('loop', lambda: bench_loop_overhead.run(plan['loop_s'], plan['loop_pairs']))
    stage('throughput', lambda: bench_live.throughput(plan['throughput_s'], plan['throughput_pairs'],
                                                      progress=_log))
    stage('live', lambda: bench_live.live_run(plan['live_s'], progress=_log))
    stage('live_recording', lambda: bench_live.recording_cost_live(plan['live_recording_s'],
                                                                   plan['live_recording_pairs'], progress=_log))
    if plan['sweep_points']:
        stage('sweep', lambda: bench_memory.sweep_peak_rss(plan['sweep_points']))
    if plan['sweep_parallel_points']:
        stage('sweep_parallel', lambda: bench_sweep.parallel_speedup(plan['sweep_parallel_points'],
                                                                     plan['sweep_parallel_pairs'], progress=_log))
    if plan['sweep_reuse_points']:
        stage('sweep_reuse', lambda: bench_sweep.reuse_speedup(plan['sweep_reuse_points'], plan['sweep_reuse_pairs'],
                                                               progress=_log))
    if plan['memory_s']:
        stage('memory', lambda: bench_live.live_run(plan['memory_s'], probe=False, jitter_reference=False,
                                                    rss_every_s=30.0, progress=_log))
    elif stages.get('live') is not None and 'memory' not in stages:
        stages['memory'] = {k: stages['live'][k] for k in ('wall_s', 'rss_mb')}   # quick: the live run's RSS
        save()
    results['finished'] = time.strftime('%Y-%m-%dT%H:%M:%S%z')
    results['wall_s'] = time.perf_counter() - started
    save()
    print(table(results))
    print(f'machine: {results["machine"]["cpu_model"]}, {results["machine"]["cpus"]} CPUs, Python '
          f'{results["machine"]["python"]}, numpy {results["machine"]["numpy"]}; load average at start '
          f'{results["machine"]["load_average"][0]:.2f}')
    print(f'took {results["wall_s"]:.0f} s; wrote {out_path}')
    return 1 if results.get('errors') else 0


if __name__ == '__main__':
    sys.exit(main())
