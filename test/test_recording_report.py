"""`catenary report`: EN 50318 statistics and plots from a recording, per pantograph."""
import argparse
import json
import math
import os

import numpy as np
import pytest

pytest.importorskip('rclpy')
statistics = pytest.importorskip('catenary_ros.core.statistics')

from catenary_ros.recording import commands  # noqa: E402
from catenary_ros.recording.report import ReportError, build_report  # noqa: E402
from catenary_ros.recording.writer import McapRecorder  # noqa: E402
from recording_samples import qos, stamp  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEED = os.path.join(REPO, 'config', 'seed_ktx.yaml')
DT_NS = 2_000_000          # 500 Hz keeps the test fast; the 20 Hz filter does not mind
SPEED = 300 / 3.6
SPAN = 63.0


def _series(seed, n):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT_NS * 1e-9
    x = SPEED * t
    f = 140 + 35 * np.sin(2 * math.pi * x / SPAN) + 10 * np.sin(2 * math.pi * x / 9) \
        + rng.normal(0, 5, n)
    f[(x > 300) & (x < 300.5)] = 0.0                  # a short contact loss in the window
    u = 0.05 + 0.02 * np.sin(2 * math.pi * x / SPAN)
    sx = np.round(x / SPAN) * SPAN
    su = 0.03 + 0.001 * (sx / SPAN)
    return t, x, f, u, sx, su


def _roof_z(k):
    return 0.001 * math.sin(2 * math.pi * k / 400)


def _write(path, namespaces, n, attach=True, end_spike_n=None, roof_ns=None):
    """A recording of `n` steps of made-up series; with `roof_ns`, that pantograph's base_motion every 10 steps."""
    from geometry_msgs.msg import PointStamped, WrenchStamped
    from sensor_msgs.msg import JointState
    rec = McapRecorder(str(path))
    if roof_ns is not None:
        rec.register(roof_ns + '/pantograph/base_motion', JointState, qos())
    if attach:
        with open(SEED, 'rb') as f:
            rec.add_attachment('seed_ktx.yaml', 'application/yaml', f.read(), 0)
    rec.add_metadata('catenary_ros.config', {'name': 'seed_ktx'})
    rec.add_metadata('catenary_ros.parameters', {'speed_kmh': '300.0'})
    series = {}
    for i, ns in enumerate(namespaces):
        for topic, cls in (('/contact/force', WrenchStamped), ('/pantograph/panhead_height', PointStamped),
                           ('/catenary/uplift', PointStamped), ('/catenary/support_uplift', PointStamped)):
            rec.register(ns + topic, cls, qos())
        series[ns] = _series(i, n)
        if end_spike_n is not None:  # the pantograph meeting the end of the line, past the window
            series[ns][2][-20:] = end_spike_n
    for k in range(n):
        time_ns = k * DT_NS
        if roof_ns is not None and k % 10 == 0:
            rec.write(roof_ns + '/pantograph/base_motion', JointState(position=[_roof_z(k)], velocity=[0.0]), time_ns)
        for ns in namespaces:
            t, x, f, u, sx, su = series[ns]
            force = WrenchStamped()
            force.header.stamp = stamp(time_ns)
            force.wrench.force.z = float(f[k])
            rec.write(ns + '/contact/force', force, time_ns)
            for topic, px, pz in (('/pantograph/panhead_height', x[k], -0.01),
                                  ('/catenary/uplift', x[k], u[k]),
                                  ('/catenary/support_uplift', sx[k], su[k])):
                p = PointStamped()
                p.header.stamp = stamp(time_ns)
                p.point.x, p.point.z = float(px), float(pz)
                rec.write(ns + topic, p, time_ns)
    rec.close()
    return series


def _expected(series):
    from catenary_ros.core.config import load_model_config
    cfg = load_model_config(SEED)
    t, x, f, u, sx, su = series
    return statistics.contact_statistics(t, x, f, u, cfg.analysis.window_m, support_x_m=sx,
                                         support_uplift_m=su,
                                         cutoff_hz=cfg.analysis.filter_cutoff_hz).to_dict()


def test_single_pantograph_report_equals_batch_statistics(tmp_path):
    n = int(420 / SPEED / (DT_NS * 1e-9))      # 0 .. 420 m covers the window 252..378 m
    path = tmp_path / 'run.mcap'
    series = _write(path, [''], n)
    report = build_report(path, out_dir=str(tmp_path / 'out'))
    (entry,) = report['pantographs']
    expected = _expected(series[''])
    assert entry['pantograph'] == 'pantograph'
    for key, value in expected.items():
        assert entry[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
    assert entry['contact_loss_pct'] > 0
    assert report['window_m'] == [252.0, 378.0] and report['speed_kmh'] == 300.0
    (png,) = report['plots']
    with open(png, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'
    saved = json.loads((tmp_path / 'out' / 'report.json').read_text())
    assert saved['pantographs'][0]['fm_n'] == pytest.approx(expected['fm_n'])
    md = (tmp_path / 'out' / 'report.md').read_text()
    assert '| Fm [N] |' in md and f'{expected["fm_n"]:.2f}' in md


def test_two_pantographs_side_by_side_and_cli_json(tmp_path, capsys):
    n = int(400 / SPEED / (DT_NS * 1e-9))
    path = tmp_path / 'two.mcap'
    series = _write(path, ['/leading', '/trailing'], n)
    parser = argparse.ArgumentParser()
    commands.register(parser.add_subparsers())
    args = parser.parse_args(['report', str(path), '--out', str(tmp_path / 'r'), '--json'])
    assert args.func(args) == 0
    report = json.loads(capsys.readouterr().out)
    names = [e['pantograph'] for e in report['pantographs']]
    assert names == ['leading', 'trailing']
    for entry, ns in zip(report['pantographs'], ['/leading', '/trailing']):
        assert entry['sigma_n'] == pytest.approx(_expected(series[ns])['sigma_n'], rel=1e-9)
    assert report['pantographs'][0]['fm_n'] != report['pantographs'][1]['fm_n']
    assert len(report['plots']) == 2
    header = (tmp_path / 'r' / 'report.md').read_text().splitlines()[5]
    assert header.startswith('| quantity | leading | trailing |')


def test_report_errors_are_one_line(tmp_path, capsys):
    short = tmp_path / 'short.mcap'
    _write(short, [''], int(100 / SPEED / (DT_NS * 1e-9)))     # never reaches the window
    with pytest.raises(ReportError, match='no pass covers the analysed window'):
        build_report(short, out_dir=str(tmp_path / 'o1'))
    bare = tmp_path / 'bare.mcap'
    _write(bare, [''], 50, attach=False)
    with pytest.raises(ReportError, match='--window'):
        build_report(bare, out_dir=str(tmp_path / 'o2'))
    other = tmp_path / 'other.mcap'
    from std_msgs.msg import Bool
    rec = McapRecorder(str(other))
    rec.register('/flag', Bool, None)
    rec.write('/flag', Bool(), 0)
    rec.close()
    parser = argparse.ArgumentParser()
    commands.register(parser.add_subparsers())
    args = parser.parse_args(['report', str(other)])
    assert args.func(args) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'contact/force' in err and str(other) in err


def test_plot_scaled_to_the_window_titled_with_line_and_speed_and_linked(tmp_path, capsys):
    pytest.importorskip('matplotlib')
    n = int(420 / SPEED / (DT_NS * 1e-9))
    path = tmp_path / 'run.mcap'
    series = _write(path, [''], n, end_spike_n=3000.0)
    parser = argparse.ArgumentParser()
    commands.register(parser.add_subparsers())
    args = parser.parse_args(['report', str(path), '--out', str(tmp_path / 'out')])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    png = tmp_path / 'out' / 'run_pantograph.png'
    assert f'plot: {png}' in out.splitlines()                         # the PNG's path is printed
    assert '![run_pantograph](run_pantograph.png)' in (tmp_path / 'out' / 'report.md').read_text()

    from catenary_ros.recording.report import analysis_settings, compute, load_recording, pantograph_passes, plot_pass
    rec = load_recording(str(path))
    settings = analysis_settings(rec)
    (data,) = pantograph_passes(rec)
    (entry,) = compute(rec, settings, [data])
    shown = plot_pass(data, entry, settings, str(tmp_path / 'again.png'), line='seed_ktx', speed_kmh=300.0)
    t, x, f, u, sx, su = series['']
    inside = (x >= 252.0) & (x <= 378.0)
    low, high = shown['force_ylim']
    assert f.max() == 3000.0 and high < 1.2 * f[inside].max()           # the end spike does not set the scale
    assert low <= f[inside].min() and high >= f[inside].max()           # the whole window is in view
    assert shown['title'].startswith('seed_ktx at 300 km/h, pantograph: Fm ')
    assert 'analysed window 252-378 m' in shown['legend'][0]


# --------------------------------------------------------------------------- the line features
REPORT_KEYS = {'file', 'config', 'speed_kmh', 'window_m', 'window_source', 'filter_cutoff_hz', 'pantographs',
               'plots', 'out_dir'}
PASS_KEYS = {'pantograph', 'pass', 'position_range_m', *statistics.ContactStatistics.__dataclass_fields__}
PLOT_DPI = 110


def _png_height(path) -> int:
    with open(path, 'rb') as f:
        head = f.read(24)
    assert head[:8] == b'\x89PNG\r\n\x1a\n'
    return int.from_bytes(head[20:24], 'big')


def _small_line(tmp_path, **sections):
    """The seed line cut to 3 spans (bench/_common.py) with model sections added; its ModelConfig."""
    import yaml

    from bench._common import small_seed_line
    from catenary_ros.core.config import load_model_config
    path = small_seed_line(tmp_path)
    data = yaml.safe_load(path.read_text())
    for key, value in sections.items():
        section, _, name = key.partition('__')
        if name:
            data[section][name] = value
        else:
            data[section] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_model_config(path)


def test_without_line_features_the_report_has_what_it_had(tmp_path):
    path = tmp_path / 'run.mcap'
    _write(path, [''], int(420 / SPEED / (DT_NS * 1e-9)))
    report = build_report(path, out_dir=str(tmp_path / 'out'))
    assert set(report) == REPORT_KEYS
    assert set(report['pantographs'][0]) == PASS_KEYS
    (png,) = report['plots']
    assert _png_height(png) == round(6.5 * PLOT_DPI)                # two panels: force and uplift
    md = (tmp_path / 'out' / 'report.md').read_text()
    assert '## ' not in md
    assert set(json.loads((tmp_path / 'out' / 'report.json').read_text())) == REPORT_KEYS - {'out_dir'}


def test_recorded_dropper_forces_are_summarised_per_dropper_in_the_window(tmp_path):
    """As the node records them (the droppers within a span of the pantograph, every 20 steps): per dropper in
    the window, the extremes, the samples at 0 N and the static force, from the recorded samples."""
    from catenary_ros.core.catenary import CatenaryModel
    from recording_samples import record_simulated_pass
    cfg = _small_line(tmp_path, analysis__dropper_statistics=True)
    recorded = record_simulated_pass(tmp_path / 'run.mcap', cfg, speed_kmh=300.0, dropper_every=20)
    report = build_report(tmp_path / 'run.mcap', out_dir=str(tmp_path / 'out'))
    (block,) = report['dropper_forces']
    assert block['topic'] == '/catenary/dropper_forces' and block['pass'] == 0
    model = CatenaryModel(cfg)
    x0, x1 = cfg.analysis.window_m
    inside = np.flatnonzero((model.dropper_x >= x0) & (model.dropper_x <= x1))
    assert [r['dropper'] for r in block['rows']] == inside.tolist()
    for row in block['rows']:
        j = row['dropper']
        samples = np.array([forces[list(near).index(j)] for _, near, forces in recorded['dropper_samples']
                            if j in near])
        assert row['x_m'] == model.dropper_x[j]
        assert row['max_n'] == samples.max() and row['min_n'] == samples.min()
        assert row['range_n'] == samples.max() - samples.min()
        assert row['slack_steps'] == int(np.sum(samples == 0.0)) and row['steps'] == len(samples)
        assert row['static_n'] == model.static.dropper_tension_n[j]
    assert any(r['slack_steps'] for r in block['rows'])               # at 300 km/h some go slack
    md = (tmp_path / 'out' / 'report.md').read_text()
    assert '## Dropper forces: /catenary/dropper_forces' in md
    first = block['rows'][0]
    assert (f'| {first["dropper"]} | {first["x_m"]:.2f} | {first["max_n"]:.1f} | {first["min_n"]:.1f} |'
            in md)
    pass_png, dropper_png = report['plots']
    assert dropper_png.endswith('run_catenary_dropper_forces.png') and _png_height(dropper_png) > 0
    assert '![run_catenary_dropper_forces](run_catenary_dropper_forces.png)' in md


def test_every_dropper_recorded_every_step_gives_the_batch_pass_rows(tmp_path):
    """One summary (core/droppers.py): a recording holding every dropper's force at every step reports the rows
    `catenary run` gives for the same pass, number for number."""
    from catenary_ros.core.analyses import PassRunner
    from recording_samples import record_simulated_pass
    cfg = _small_line(tmp_path, analysis__dropper_statistics=True)
    record_simulated_pass(tmp_path / 'run.mcap', cfg, speed_kmh=300.0, dropper_every=1,
                          dropper_radius_m=cfg.line.length_m)
    report = build_report(tmp_path / 'run.mcap', out_dir=str(tmp_path / 'out'), plots=False)
    batch = PassRunner().run(cfg, 300.0)
    assert report['dropper_forces'][0]['rows'] == list(batch.droppers)
    assert batch.droppers[0]['steps'] == batch.rows[0]['steps']


def test_irregularities_are_described_and_drawn_from_the_recorded_model(tmp_path):
    """A measured profile 4 mm above the design everywhere: the report names it, the contact wire's deviation is
    4 mm RMS and peak (closed form), and the pass's figure has the deviation panel. The profile is a file beside
    the model file, so the report takes its values from the recording's config metadata."""
    from recording_samples import record_simulated_pass
    (tmp_path / 'profile.csv').write_text('position_m, deviation_m\n0, 0.004\n500, 0.004\n')
    cfg = _small_line(tmp_path, irregularities={'measured_profile': {'file': 'profile.csv'}})
    record_simulated_pass(tmp_path / 'run.mcap', cfg, speed_kmh=250.0)
    report = build_report(tmp_path / 'run.mcap', out_dir=str(tmp_path / 'out'))
    irregular = report['irregularities']
    assert irregular['parts'] == [{'kind': 'measured_profile', 'file': str(tmp_path / 'profile.csv'), 'points': 2}]
    assert irregular['window_m'] == list(cfg.analysis.window_m)
    assert irregular['rms_m'] == pytest.approx(0.004, abs=1e-12)
    assert irregular['peak_m'] == pytest.approx(0.004, abs=1e-12)
    (png,) = report['plots']
    assert _png_height(png) == round((6.5 + 2.3) * PLOT_DPI)         # force, deviation, uplift
    md = (tmp_path / 'out' / 'report.md').read_text()
    assert '## Contact-wire irregularities' in md and 'contact wire 4 mm RMS, peak 4 mm' in md
    assert set(report) == REPORT_KEYS | {'irregularities'}


def test_roof_motion_recorded_and_prescribed_over_the_window(tmp_path):
    """A recorded pantograph/base_motion (a 3 mm, 2 Hz sine that stops at 1.0 s; stale 0.1 s later, as the node
    takes it) and the model's prescribed sines: z_b over the pass, RMS and peak over the window."""
    from recording_samples import record_simulated_pass
    amplitude, frequency = 0.003, 2.0

    def roof(t):
        if t > 1.0:
            return None
        w = 2 * math.pi * frequency
        return amplitude * math.sin(w * t), amplitude * w * math.cos(w * t)

    cfg = _small_line(tmp_path, pantograph__base_motion={'sines': [{'amplitude_m': 0.002, 'frequency_hz': 1.5}]})
    recorded = record_simulated_pass(tmp_path / 'run.mcap', cfg, speed_kmh=300.0, roof=roof, roof_every=5,
                                     parameters={'actuator_timeout_s': 0.1})
    report = build_report(tmp_path / 'run.mcap', out_dir=str(tmp_path / 'out'))
    (entry,) = report['pantographs']
    got, prescribed = entry['base_motion']
    # by hand: each sample holds the last message before it, until the message is 0.1 s old
    from catenary_ros.recording.loader import load_recording
    rec = load_recording(str(tmp_path / 'run.mcap'))
    t_ns = rec.topics['/contact/force'].log_time_ns
    x = rec.topics['/pantograph/panhead_height'].fields['point'][:, 0]
    sent_ns = np.array([t for t, _ in recorded['roof_samples']])
    sent_z = np.array([z for _, z in recorded['roof_samples']])
    last = np.searchsorted(sent_ns, t_ns, side='right') - 1
    fresh = (last >= 0) & (t_ns - sent_ns[np.maximum(last, 0)] <= 100_000_000)
    inside = fresh & (x >= cfg.analysis.window_m[0]) & (x <= cfg.analysis.window_m[1])
    z = sent_z[last[inside]]
    assert got == {'source': 'recorded', 'topic': '/pantograph/base_motion', 'n_samples': int(inside.sum()),
                   'rms_m': pytest.approx(math.sqrt(np.mean(z * z)), rel=1e-12),
                   'peak_m': pytest.approx(np.abs(z).max(), rel=1e-12)}
    assert 0.95 * amplitude < got['peak_m'] <= amplitude
    window = (x >= cfg.analysis.window_m[0]) & (x <= cfg.analysis.window_m[1])
    assert got['n_samples'] < window.sum()                              # stale from 1.1 s: inside the window
    # the model's sines at each sample's time (closed form), over the whole window
    zp = 0.002 * np.sin(2 * math.pi * 1.5 * t_ns[window] * 1e-9)
    assert prescribed['source'] == 'prescribed' and prescribed['motion'] == 'sines 2 mm at 1.5 Hz'
    assert prescribed['n_samples'] == int(window.sum())
    assert prescribed['rms_m'] == pytest.approx(math.sqrt(np.mean(zp * zp)), rel=1e-12)
    assert prescribed['peak_m'] == pytest.approx(np.abs(zp).max(), rel=1e-12)
    (png,) = report['plots']
    assert _png_height(png) == round((6.5 + 2.3) * PLOT_DPI)         # force, uplift, roof
    md = (tmp_path / 'out' / 'report.md').read_text()
    assert '| pantograph | recorded: /pantograph/base_motion | ' in md
    assert f'| {1000 * prescribed["rms_m"]:.2f} | {1000 * prescribed["peak_m"]:.2f} |' in md


def test_a_recorded_roof_motion_belongs_to_its_pantograph(tmp_path):
    """With several pantographs the roof input is /<name>/pantograph/base_motion: the trailing one's is reported
    for it (each sample holding the last message), the leading one has none."""
    n = int(400 / SPEED / (DT_NS * 1e-9))
    path = tmp_path / 'two.mcap'
    series = _write(path, ['/leading', '/trailing'], n, roof_ns='/trailing')
    report = build_report(path, out_dir=str(tmp_path / 'out'), plots=False)
    leading, trailing = report['pantographs']
    assert 'base_motion' not in leading
    (roof,) = trailing['base_motion']
    x = series['/trailing'][1]
    held = np.array([_roof_z(k - k % 10) for k in range(n)])
    inside = (x >= 252.0) & (x <= 378.0)
    assert roof == {'source': 'recorded', 'topic': '/trailing/pantograph/base_motion', 'n_samples': int(inside.sum()),
                    'rms_m': pytest.approx(math.sqrt(np.mean(held[inside] ** 2)), rel=1e-12),
                    'peak_m': pytest.approx(np.abs(held[inside]).max(), rel=1e-12)}
    assert '| trailing | recorded: /trailing/pantograph/base_motion |' in (tmp_path / 'out' / 'report.md').read_text()
