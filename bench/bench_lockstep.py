"""Benchmark: how fast a lockstep loop runs with the example controller in its own process.

One single pass of the seed line at 300 km/h per control period (physics steps between two waits for the
controller's answer), sim as fast as possible (real_time_factor 0), fast topics published every step. Reports
physics steps per second, the real-time factor that gives, control steps per second, the mean and max wait for
an answer, and the timeouts (which must be 0). A free-running run without a controller gives the ceiling.

    source scripts/env.sh; python -m bench.bench_lockstep [--periods 1 5 10]
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

from bench._common import SEED, add_output_argument, write_json
from bench.node_runs import number, single_pass


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--config', default=str(SEED))
    parser.add_argument('--speed', type=float, default=300.0)
    parser.add_argument('--periods', type=int, nargs='+', default=[1, 5, 10])
    add_output_argument(parser, 'results_lockstep.json')
    args = parser.parse_args(argv)

    base = dict(config_file=args.config, speed_kmh=float(args.speed), real_time_factor=0.0)
    cases = [('free-running, no controller', dict(base), None)]
    cases += [(f'lockstep, period {n}', dict(base, lockstep=True, control_period_steps=n), {})
              for n in args.periods]
    rows = []
    for name, sim_params, ctl in cases:
        print(f'running {name} ...', file=sys.stderr, flush=True)
        step = single_pass(sim_params, ctl)['stepping']
        rtf = number(step['real_time_factor_achieved_overall'])
        dt = number(step['time_step_s'])
        row = {'case': name, 'control_period_steps': sim_params.get('control_period_steps'),
               'steps': number(step['steps']), 'real_time_factor': rtf, 'steps_per_s': rtf / dt,
               'control_steps_per_s': rtf / dt / sim_params['control_period_steps'] if ctl is not None else None}
        if ctl is not None:
            waits = number(step['lockstep_waits'])
            row.update({'waits': waits, 'timeouts': number(step['lockstep_timeouts']),
                        'mean_wait_ms': 1000.0 * number(step['lockstep_total_wait_s']) / waits if waits else None,
                        'max_wait_ms': 1000.0 * number(step['lockstep_max_wait_s'])})
        rows.append(row)

    print(f'{args.speed:g} km/h, {Path(args.config).name}, controller in its own process, fast topics every step')
    print(f'{"case":<30} {"steps/s":>8} {"RTF":>6} {"ctl/s":>7} {"wait ms":>8} {"max ms":>7} {"timeouts":>8}')
    for r in rows:
        ctl_rate = f'{r["control_steps_per_s"]:7.0f}' if r['control_steps_per_s'] else f'{"-":>7}'
        wait = f'{r["mean_wait_ms"]:8.3f} {r["max_wait_ms"]:7.1f} {r["timeouts"]:8.0f}' if 'waits' in r else \
            f'{"-":>8} {"-":>7} {"-":>8}'
        print(f'{r["case"]:<30} {r["steps_per_s"]:8.0f} {r["real_time_factor"]:6.3f} {ctl_rate} {wait}')
    out = {'benchmark': 'bench_lockstep', 'config': Path(args.config).name, 'speed_kmh': args.speed,
           'machine': {'python': platform.python_version(), 'cpus': os.cpu_count(),
                       'load_average_at_end': os.getloadavg()},
           'cases': rows}
    write_json(args.json, out)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
