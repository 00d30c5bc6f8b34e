"""Benchmark: the example active-pantograph controller in its own process against `sim`.

At 300 km/h on the seed line (defaults), one single pass each:
  passive          sim alone (no actuator force)
  active           controller process + sim free-running at --rtf (the latest command is held)
  active_lockstep  controller process + sim in lockstep, as fast as possible (deterministic reference)
Reports the EN 50318 statistics of the analysed window (the sim's own, from its /diagnostics), the change of
the contact force's standard deviation against the passive run (goal: at least 20 % lower, without contact
loss) and the real-time factor achieved. Prints a table and writes JSON.

    source scripts/env.sh; python -m bench.bench_controller [--rtf 1.0]
"""
from __future__ import annotations

import argparse
import platform
import sys
import tempfile
from pathlib import Path

from bench._common import SEED, add_output_argument, write_json
from bench.node_runs import number, single_pass

KEYS = ('fm_n', 'sigma_n', 'max_n', 'min_n', 'stat_max_n', 'stat_min_n', 'contact_loss_pct',
        'max_support_uplift_m')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--config', default=str(SEED))
    parser.add_argument('--speed', type=float, default=300.0, help='km/h')
    parser.add_argument('--rtf', type=float, default=1.0, help='real-time factor of the free-running case')
    parser.add_argument('--setpoint', type=float, default=150.0, help='controller set-point [N]')
    parser.add_argument('--skip-lockstep', action='store_true')
    add_output_argument(parser, 'results_controller.json')
    args = parser.parse_args(argv)

    sim = dict(config_file=args.config, speed_kmh=float(args.speed))
    ctl = dict(setpoint_n=float(args.setpoint))
    cases = [('passive', dict(sim, real_time_factor=args.rtf), None),
             ('active', dict(sim, real_time_factor=args.rtf), ctl)]
    if not args.skip_lockstep:
        cases.append(('active_lockstep', dict(sim, real_time_factor=0.0, lockstep=True), ctl))

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, sim_params, ctl_params in cases:
            print(f'running {name} ...', file=sys.stderr, flush=True)
            result = single_pass(sim_params, ctl_params, log_dir=Path(tmp))
            (stats,) = result['pantographs'].values()
            row = {'case': name, **{k: number(stats.get(f'stats_{k}')) for k in KEYS},
                   'real_time_factor_requested': sim_params['real_time_factor'],
                   'real_time_factor_achieved': number(result['stepping']['real_time_factor_achieved_overall']),
                   'late_ticks': number(result['stepping']['late_ticks']),
                   'commands_received': number(stats.get('commands_received'))}
            if 'lockstep_timeouts' in result['stepping']:
                row['lockstep_timeouts'] = number(result['stepping']['lockstep_timeouts'])
            rows.append(row)
    passive = rows[0]['sigma_n']
    for row in rows:
        row['sigma_change_pct'] = 100.0 * (row['sigma_n'] / passive - 1.0) if passive else None

    header = f'{"case":<16} {"Fm N":>7} {"sigma N":>8} {"d sigma":>8} {"Fmax N":>7} {"Fmin N":>7} ' \
             f'{"loss %":>7} {"RTF":>6}'
    print(f'{args.speed:g} km/h, {Path(args.config).name}')
    print(header)
    for r in rows:
        print(f'{r["case"]:<16} {r["fm_n"]:7.1f} {r["sigma_n"]:8.2f} {r["sigma_change_pct"]:+7.1f}% '
              f'{r["max_n"]:7.1f} {r["min_n"]:7.1f} {r["contact_loss_pct"]:7.2f} '
              f'{r["real_time_factor_achieved"]:6.3f}')
    active = rows[1]
    goal = active['sigma_change_pct'] <= -20.0 and active['contact_loss_pct'] == 0.0
    print(f'goal (sigma at least 20 % lower than passive, no contact loss), free-running: '
          f'{"met" if goal else "NOT met"}')
    out = {'benchmark': 'bench_controller', 'config': Path(args.config).name, 'speed_kmh': args.speed,
           'controller': ctl, 'machine': {'python': platform.python_version(), 'cpus': __import__('os').cpu_count()},
           'goal_met_free_running': goal, 'cases': rows}
    write_json(args.json, out)
    print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
