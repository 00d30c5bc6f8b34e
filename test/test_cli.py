"""The `catenary` command line, run as `python -m catenary_ros ...` in a subprocess (from the source tree)."""
from __future__ import annotations

import copy
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from bench._common import small_seed_line

REPO_ROOT = Path(__file__).resolve().parents[1]
SEED = REPO_ROOT / 'config' / 'seed_ktx.yaml'
REQUIRED_KEYS = {'speed_kmh', 'pantograph', 'fm_n', 'sigma_n', 'stat_max_n', 'stat_min_n', 'max_n', 'min_n',
                 'max_support_uplift_m', 'contact_loss_pct', 'uplift_mean_m', 'uplift_sigma_m'}


def catenary(*args, cwd=None, timeout=120) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get('PYTHONPATH')] if p])
    return subprocess.run([sys.executable, '-m', 'catenary_ros', *map(str, args)], cwd=cwd or REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def seed_dict() -> dict:
    return yaml.safe_load(SEED.read_text())


def write_config(path: Path, d: dict) -> Path:
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


@pytest.fixture
def small_config(tmp_path) -> Path:
    """The seed line cut to 3 spans with 1 m elements (bench/_common.py): a run takes about a second."""
    return small_seed_line(tmp_path)


def assert_one_line_error(result, *fragments):
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert 'Traceback' not in result.stderr, result.stderr
    lines = [line for line in result.stderr.splitlines() if not line.startswith('warning:')]
    assert len(lines) == 1, result.stderr
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])


def test_help_lists_all_commands():
    result = catenary('--help')
    assert result.returncode == 0, result.stderr
    for command in ('run', 'validate', 'stiffness', 'wave-speed', 'tables', 'info', 'recover', 'report'):
        assert command in result.stdout


def test_run_json_one_object_per_pantograph_and_speed(tmp_path):
    d = seed_dict()
    d['line']['n_spans'] = 3
    d['simulation']['element_length_m'] = 1.0
    d['analysis']['window_spans'] = [3, 3]
    d['train'] = {'pantographs': [{'name': 'front', 'offset_m': 0.0}, {'name': 'rear', 'offset_m': 30.0}]}
    config = write_config(tmp_path / 'two.yaml', d)
    result = catenary('run', '--config', config, '--speed', 120, 160, '--json')
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert [(r['speed_kmh'], r['pantograph']) for r in rows] == [
        (120.0, 'front'), (120.0, 'rear'), (160.0, 'front'), (160.0, 'rear')]
    for r in rows:
        assert REQUIRED_KEYS <= set(r), REQUIRED_KEYS - set(r)
        assert isinstance(r['fm_n'], float) and r['fm_n'] > 0 and r['n_samples'] > 0
    assert rows[0]['fm_n'] != rows[2]['fm_n']


def test_run_table_and_plots(small_config, tmp_path):
    out = tmp_path / 'plots'
    result = catenary('run', '--config', small_config, '--speed', 150, '--plot', out)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    header = next(line for line in lines if line.startswith('speed'))
    assert 'Fm[N]' in header and 'sigma[N]' in header
    row = lines[lines.index(header) + 1].split()
    assert row[0] == '150' and row[1] == 'pantograph' and float(row[2]) > 0
    for name in ('contact_force_150kmh.png', 'uplift_150kmh.png'):
        data = (out / name).read_bytes()
        assert data.startswith(b'\x89PNG') and len(data) > 10_000, name
    assert sorted(p.name for p in out.iterdir()) == ['contact_force_150kmh.png', 'uplift_150kmh.png']
    assert _png_height(out / 'contact_force_150kmh.png') == 4 * 110
    assert not any(line.startswith('# ') for line in lines[1:])      # no line features: no comment lines


def _png_height(path: Path) -> int:
    return int.from_bytes(path.read_bytes()[20:24], 'big')


def test_run_prints_and_plots_the_line_features(small_config, tmp_path):
    """A model with irregularities, roof sines and dropper statistics: a line naming the irregularities above the
    table, the roof's RMS and peak and the dropper table under the pass's row, and their figures."""
    from catenary_ros.core.config import load_model_config
    from catenary_ros.core.line_features import describe_irregularities, irregularity_summary
    d = yaml.safe_load(small_config.read_text())
    d['analysis']['dropper_statistics'] = True
    d['irregularities'] = {'random_profile': {'seed': 5, 'bands': [{'wavelengths_m': [20.0, 60.0], 'rms_m': 0.003}]}}
    span_s = 63.0 / (250 / 3.6)
    d['pantograph']['base_motion'] = {'sines': [{'amplitude_m': 0.002, 'frequency_hz': 4 / span_s}]}
    config = write_config(tmp_path / 'features.yaml', d)
    out = tmp_path / 'plots'
    result = catenary('run', '--config', config, '--speed', 250, '--plot', out)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    cfg = load_model_config(config)
    summary = irregularity_summary(cfg, cfg.analysis.window_m)
    assert lines[1] == f'# irregularities: {describe_irregularities(summary)}'
    assert lines[2].startswith('speed') and lines[3].split()[:2] == ['250', 'pantograph']
    roof = lines[4]
    assert roof.startswith('# roof motion under pantograph at 250 km/h (sines 2 mm at ')
    rms = float(roof.split('z_b ')[1].split(' mm RMS')[0])
    assert rms == pytest.approx(2.0 / 2 ** 0.5, rel=0.005)          # whole periods over the span: A / sqrt(2)
    assert lines[6].split()[-1] == 'static[N]'
    droppers = [line.split() for line in lines[7:]]
    assert len(droppers) == 9 and all(float(cells[-1]) > 0 for cells in droppers)
    assert sorted(p.name for p in out.iterdir()) == ['contact_force_250kmh.png', 'dropper_forces_250kmh.png',
                                                     'roof_motion_250kmh.png', 'uplift_250kmh.png']
    assert _png_height(out / 'contact_force_250kmh.png') == 6 * 110             # the deviation under the force


def ranges_file(path: Path, speed: float, fm_range) -> Path:
    table = {'source': 'test table', 'speeds_kmh': [speed], 'quantities': [
        {'key': 'fm_n', 'quantity': 'mean contact force', 'unit': 'N', 'ranges': {speed: list(fm_range)}},
        {'key': 'max_support_uplift_m', 'quantity': 'support uplift', 'unit': 'mm', 'scale': 1000.0,
         'ranges': {speed: [0.0, 1000.0]}}]}
    path.write_text(yaml.safe_dump(table))
    return path


def test_validate_exit_status_follows_the_rows(small_config, tmp_path):
    """The real model against a table it meets (exit 0) and one it cannot meet (exit 1)."""
    ok = catenary('validate', '--config', small_config, '--ranges', ranges_file(tmp_path / 'ok.yaml', 150.0, (1, 1000)))
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert 'FAIL' not in ok.stdout and '2 of 2 rows pass' in ok.stdout

    bad = catenary('validate', '--config', small_config, '--ranges', ranges_file(tmp_path / 'bad.yaml', 150.0, (0, 1)),
                   '--json')
    assert bad.returncode == 1, bad.stdout + bad.stderr
    rows = [json.loads(line) for line in bad.stdout.splitlines()]
    assert {(r['key'], r['pass']) for r in rows} == {('fm_n', False), ('max_support_uplift_m', True)}
    fm = next(r for r in rows if r['key'] == 'fm_n')
    assert fm['value'] > 1 and (fm['low'], fm['high']) == (0, 1)


def test_validate_refuses_a_speed_outside_the_table():
    result = catenary('validate', '--speed', 200)
    assert_one_line_error(result, '--speed', '200')


@pytest.mark.parametrize('change, key', [
    (lambda d: d['line'].update({'colour': 'red'}), 'line.colour'),
    (lambda d: d['pantograph']['masses'][1].update({'mass_kg': -6.0}), 'pantograph.masses[1].mass_kg'),
    (lambda d: d['line']['dropper_positions_m'].__setitem__(-1, 70.0), 'line.dropper_positions_m[8]'),
    (lambda d: d['simulation'].update({'speed_kmh': 450.0}), 'simulation.speed_kmh'),
    (lambda d: d['contact_wire'].pop('tension_n'), 'contact_wire.tension_n'),
])
def test_bad_config_is_refused_naming_the_key(tmp_path, change, key):
    d = copy.deepcopy(seed_dict())
    change(d)
    config = write_config(tmp_path / 'bad.yaml', d)
    assert_one_line_error(catenary('run', '--config', config, '--speed', 100), str(config), key)


def test_bad_arguments_exit_2_in_one_line():
    assert_one_line_error(catenary('run', '--speed', 'fast'), '--speed')
    assert_one_line_error(catenary('run', '--speed', 450), '--speed', 'wave speed')
    assert_one_line_error(catenary('run', '--speed', -10), '--speed')
    assert_one_line_error(catenary('run', '--config', 'no/such/file.yaml'), 'no/such/file.yaml')
    assert_one_line_error(catenary('stiffness', '--span', 11), '--span')
    assert_one_line_error(catenary('frobnicate'), 'frobnicate')


@pytest.mark.parametrize('flag, value, allowed', [
    ('--element-length', '-1', '0.01 m to the span length 63 m'),
    ('--element-length', '100', '0.01 m to the span length 63 m'),
    ('--element-length', '0', '0.01 m to the span length 63 m'),
    ('--element-length', 'nan', '0.01 m to the span length 63 m'),
    ('--time-step', '0', '1e-06 s to below 0.025 s'),
    ('--time-step', '-0.001', '1e-06 s to below 0.025 s'),
    ('--time-step', '0.05', '1e-06 s to below 0.025 s'),
    ('--time-step', 'inf', '1e-06 s to below 0.025 s'),
])
def test_mesh_and_step_overrides_are_checked_like_the_file(small_config, flag, value, allowed):
    """Not `x or default` (0 replaced by the file's value), not numpy's text blamed on the file, not a run with
    plausible wrong numbers: one line naming the flag, the value and the allowed range, before any pass."""
    result = catenary('run', '--config', small_config, '--speed', 200, flag, value)
    assert_one_line_error(result, flag, f'got {float(value)!r}', allowed, str(small_config))
    assert result.stdout == ''


def test_mesh_and_step_set_in_the_file_or_by_set_are_checked_the_same(small_config):
    for key, value, allowed in (('simulation.element_length_m', 100, '0.01 m to the span length 63 m'),
                                ('simulation.time_step_s', 0, '1e-06 s to below 0.025 s')):
        assert_one_line_error(catenary('run', '--config', small_config, '--set', f'{key}={value}'),
                              str(small_config), key, f'got {value!r}', allowed, f'with --set {key}={value}')


def test_speed_above_70_percent_of_wave_speed_warns(small_config):
    # the seed's contact wire: sqrt(20000 / 1.33) = 122.6 m/s = 441 km/h; 350 km/h is 79 %
    result = catenary('run', '--config', small_config, '--speed', 350, '--json')
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if line.startswith('warning:')]
    assert len(warnings) == 1 and '70 %' in warnings[0] and '350' in warnings[0], result.stderr
    assert json.loads(result.stdout.splitlines()[0])['speed_kmh'] == 350.0
    quiet = catenary('stiffness', '--config', small_config, '--points', 3, '--json')
    assert quiet.returncode == 0 and 'warning' not in quiet.stderr, quiet.stderr


def test_stiffness_command(small_config):
    result = catenary('stiffness', '--config', small_config, '--span', 2, '--points', 8, '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data['span'] == 2 and data['x0_m'] == 63.0 and data['x1_m'] == 126.0
    assert len(data['stiffness_n_m']) == data['n_points'] == len(data['x_m']) == 8
    assert data['stiffness_max_n_m'] == max(data['stiffness_n_m']) > data['stiffness_min_n_m'] > 0
    assert 0 < data['uniformity'] < 1
    text = catenary('stiffness', '--config', small_config, '--span', 2, '--points', 8)
    assert text.returncode == 0 and 'uniformity U' in text.stdout
    assert f"{data['uniformity']:.3f}" in text.stdout


def test_wave_speed_command():
    result = catenary('wave-speed', '--freq', 0, 100, '--json')
    assert result.returncode == 0, result.stderr
    rows = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r['frequency_hz'] for r in rows] == [0.0, 100.0]
    assert rows[0]['beam_to_string'] == pytest.approx(1.0) and rows[1]['beam_to_string'] > 1.0


# ---------------------------------------------------------------- --jobs: a sweep on several processes
def rows_of(result) -> list[dict]:
    assert result.returncode == 0, result.stderr
    return [json.loads(line) for line in result.stdout.splitlines()]


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in rows]


def test_jobs_give_the_same_rows_in_the_order_of_the_speeds(small_config):
    speeds = (250, 150, 300, 200)
    one = rows_of(catenary('run', '--config', small_config, '--speed', *speeds, '--json'))
    two = rows_of(catenary('run', '--config', small_config, '--speed', *speeds, '--json', '--jobs', 2))
    assert [r['speed_kmh'] for r in two] == [float(v) for v in speeds]
    assert without_wall_time(two) == without_wall_time(one)  # the same numbers, bit for bit
    assert len({r['fm_n'] for r in two}) == len(speeds)


def test_a_modal_basis_being_computed_is_announced_once_also_by_the_workers(small_config, tmp_path, monkeypatch):
    """The eigen-solve of a modal basis (~35 s at the seed line's default mesh) is not silent: the CLI says it is
    computing it, on stderr, from this process and from --jobs workers; a run that reads it from the cache does not."""
    monkeypatch.setenv('CATENARY_MODAL_CACHE', str(tmp_path / 'cache'))
    d = yaml.safe_load(small_config.read_text())
    d['numerics'] = {'method': 'modal', 'modal_cutoff_hz': 60.0}
    modal = write_config(tmp_path / 'modal.yaml', d)

    def computing(result) -> list[str]:
        assert result.returncode == 0, result.stderr
        assert rows_of(result)
        return [line for line in result.stderr.splitlines() if line.startswith('computing the modal basis')]

    first = catenary('run', '--config', modal, '--speed', 250, '--json')
    lines = computing(first)
    assert len(lines) == 1 and 'up to 60 Hz' in lines[0] and str(tmp_path / 'cache') in lines[0], first.stderr
    assert 'modes up to 60 Hz in' in first.stderr
    assert computing(catenary('run', '--config', modal, '--speed', 250, '--json')) == []
    sweep = catenary('run', '--config', modal, '--speed', 250, '--json', '--jobs', 2,
                     '--set', 'numerics.modal_cutoff_hz=50,70')
    assert sorted(line.split(' of ')[0] for line in computing(sweep)) == [
        'computing the modal basis up to 50 Hz', 'computing the modal basis up to 70 Hz']


def test_validate_with_jobs_gives_the_same_rows(small_config, tmp_path):
    ranges = ranges_file(tmp_path / 'ok.yaml', 150.0, (1, 1000))
    one = rows_of(catenary('validate', '--config', small_config, '--ranges', ranges, '--json'))
    two = rows_of(catenary('validate', '--config', small_config, '--ranges', ranges, '--json', '-j', 0))
    assert two == one and len(one) == 2


def test_a_pass_that_fails_in_a_worker_is_the_same_one_line_error(small_config, tmp_path):
    """Aerodynamic downforce that only at 300 km/h pulls the pantograph off the wire: the other passes run."""
    d = yaml.safe_load(small_config.read_text())
    d['pantograph']['masses'][1]['aero_uplift'] = {'quadratic_n_s2_m2': -0.02}
    config = write_config(tmp_path / 'downforce.yaml', d)
    for jobs in (1, 2):
        result = catenary('run', '--config', config, '--speed', 100, 300, 100, '--json', '--jobs', jobs)
        assert_one_line_error(result, str(config), 'does not reach the wire')
        assert [json.loads(line)['speed_kmh'] for line in result.stdout.splitlines()] == [100.0], jobs


def test_bad_job_counts_are_refused():
    assert_one_line_error(catenary('run', '--jobs', -1), '--jobs', '-1')
    assert_one_line_error(catenary('validate', '--jobs', 'many'), '--jobs', 'many')


def processes_in_group(pgid: int) -> list[int]:
    found = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                if os.getpgid(int(entry)) == pgid:
                    found.append(int(entry))
            except ProcessLookupError:
                pass
    return found


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='reads /proc')
def test_ctrl_c_ends_a_parallel_sweep_and_its_workers(small_config):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get('PYTHONPATH')] if p])
    sweep = subprocess.Popen([sys.executable, '-m', 'catenary_ros', 'run', '--config', str(small_config),
                              '--speed', *['200'] * 40, '--json', '--jobs', '2'], cwd=REPO_ROOT, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert json.loads(sweep.stdout.readline())['speed_kmh'] == 200.0  # the pool is at work
        os.killpg(sweep.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole group
        out, err = sweep.communicate(timeout=30)
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
    assert sweep.returncode == 130, (sweep.returncode, err)
    assert err.strip() == 'interrupted', err  # no traceback from the workers
    assert len(out.splitlines()) < 39
    deadline = time.monotonic() + 10.0
    while processes_in_group(sweep.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert processes_in_group(sweep.pid) == []


# ---------------------------------------------------------------- --set: parameter studies
def test_set_runs_every_combination_as_if_the_file_were_edited(small_config, tmp_path):
    study = rows_of(catenary('run', '--config', small_config, '--speed', 200, 250, '--json', '--jobs', 2,
                             '--set', 'contact_wire.tension_n=18000,22000',
                             '--set', 'pantograph.masses[2].stiffness_n_m=9430,12000'))
    assert [(r['set']['contact_wire.tension_n'], r['set']['pantograph.masses[2].stiffness_n_m'], r['speed_kmh'])
            for r in study] == [(t, k, v) for t in (18000, 22000) for k in (9430, 12000) for v in (200.0, 250.0)]
    d = yaml.safe_load(small_config.read_text())
    d['contact_wire']['tension_n'] = 22000
    d['pantograph']['masses'][2]['stiffness_n_m'] = 12000
    edited = rows_of(catenary('run', '--config', write_config(tmp_path / 'edited.yaml', d), '--speed', 200, 250,
                              '--json'))
    assert without_wall_time(edited) == [{k: v for k, v in r.items() if k not in ('wall_s', 'set')}
                                         for r in study[-2:]]
    # a tauter contact wire: less uplift and a steadier force (the wave speed rises)
    for v in (200.0, 250.0):
        slack, taut = (next(r for r in study if r['speed_kmh'] == v and r['set']['contact_wire.tension_n'] == t
                            and r['set']['pantograph.masses[2].stiffness_n_m'] == 9430) for t in (18000, 22000))
        assert taut['uplift_mean_m'] < slack['uplift_mean_m'] and taut['sigma_n'] < slack['sigma_n']


def test_set_table_marks_each_variant(small_config):
    result = catenary('run', '--config', small_config, '--speed', 200, '--set', 'contact_wire.tension_n=18000,22000')
    assert result.returncode == 0, result.stderr
    marks = [line for line in result.stdout.splitlines() if line.startswith('# set ')]
    assert marks == ['# set contact_wire.tension_n=18000', '# set contact_wire.tension_n=22000']


def test_set_refuses_bad_keys_and_values_in_one_line(small_config):
    assert_one_line_error(catenary('run', '--config', small_config, '--set', 'contact_wire.tension_n=20000,-5'),
                          str(small_config), 'contact_wire.tension_n', 'with --set contact_wire.tension_n=-5')
    assert_one_line_error(catenary('run', '--config', small_config, '--set', 'contact_wire.colour=red'),
                          'contact_wire.colour', 'unknown key')
    assert_one_line_error(catenary('run', '--config', small_config, '--set', 'contact wire=1'), '--set')
    assert_one_line_error(catenary('run', '--config', small_config, '--set', 'contact_wire.tension_n'), '--set')


def test_set_plots_go_to_a_directory_per_variant(small_config, tmp_path):
    out = tmp_path / 'plots'
    result = catenary('run', '--config', small_config, '--speed', 150, 200, '--plot', out,
                      '--set', 'contact_wire.tension_n=18000,22000')
    assert result.returncode == 0, result.stderr
    for variant in ('contact_wire.tension_n=18000', 'contact_wire.tension_n=22000'):
        for v in (150, 200):
            assert (out / variant / f'contact_force_{v}kmh.png').read_bytes().startswith(b'\x89PNG'), variant
    # and the statistics against speed, a line per variant (like the seed's Figs. 18-20)
    for name in ('summary_mean_force.png', 'summary_sigma.png', 'summary_contact_loss.png'):
        assert (out / name).read_bytes().startswith(b'\x89PNG'), name


@pytest.mark.skipif(importlib.util.find_spec('matplotlib') is not None,
                    reason='for a Python without matplotlib (CI runs it in the compat job)')
def test_plot_without_matplotlib_is_a_one_line_error_before_any_pass(small_config, tmp_path):
    result = catenary('run', '--config', small_config, '--speed', 150, '--plot', tmp_path / 'plots')
    assert_one_line_error(result, '--plot', 'matplotlib')
    assert result.stdout == ''


def _column_ends(line: str) -> list[int]:
    """Where each whitespace-separated cell of a table line ends."""
    ends, inside = [], False
    for i, ch in enumerate(line + ' '):
        if ch != ' ' and not inside:
            inside = True
        elif ch == ' ' and inside:
            inside = False
            ends.append(i)
    return ends


def test_run_table_cells_stay_under_their_headers_past_100_n():
    from catenary_ros import cli
    header = cli._run_header()
    base = {'speed_kmh': 300.0, 'pantograph': 'pantograph', 'fm_n': 83.65, 'sigma_n': 21.97, 'stat_max_n': 149.6,
            'stat_min_n': 17.7, 'max_n': 143.5, 'min_n': 38.5, 'max_support_uplift_m': 0.0186,
            'contact_loss_pct': 0.0, 'uplift_mean_m': 0.0361, 'uplift_sigma_m': 0.017, 'steps': 9000, 'wall_s': 1.2}
    wide = {**base, 'speed_kmh': 350.0, 'fm_n': 1194.26, 'sigma_n': 166.99, 'stat_max_n': 1695.2,
            'stat_min_n': -1306.7, 'max_n': 1380.1, 'min_n': -71.3, 'max_support_uplift_m': 0.1146,
            'contact_loss_pct': 11.85, 'steps': 1_234_567, 'wall_s': 123.4}
    missing = {**base, 'fm_n': None, 'sigma_n': float('nan')}
    # The pantograph column is left-aligned: its start is what lines up; the numbers end under their headers.
    expected = _column_ends(header)
    for row in (base, wide, missing):
        line = cli._run_line(row)
        ends = _column_ends(line)
        assert len(ends) == len(expected), line
        assert [e for k, e in enumerate(ends) if k != 1] == [e for k, e in enumerate(expected) if k != 1], \
            f'\n{header}\n{line}'
        assert line.index(row['pantograph']) == header.index('pantograph')


def test_a_plain_run_shows_its_progress_on_stderr_but_not_with_json(small_config, monkeypatch):
    monkeypatch.setenv('CATENARY_PROGRESS_DELAY_S', '0')     # (a study shorter than 3 s shows no bar)
    table = catenary('run', '--config', small_config, '--speed', 200, 250, 300)
    assert table.returncode == 0, table.stderr
    assert '] 3/3 passes, ' in table.stderr.splitlines()[-1], table.stderr
    assert 'passes' not in table.stdout and len(table.stdout.splitlines()) == 5      # the title, header, 3 rows
    quiet = catenary('run', '--config', small_config, '--speed', 200, 250, 300, '--json')
    assert 'passes' not in quiet.stderr, quiet.stderr
    assert len(quiet.stdout.splitlines()) == 3
