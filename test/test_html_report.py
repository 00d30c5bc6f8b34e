"""`catenary report PATH --html FILE`: one self-contained page of a study directory, a batch run's output or an MCAP
recording. Checked as HTML (no browser): nothing is fetched from anywhere, every figure is an embedded PNG, the
table holds the rows with the EN 50318 colours, each figure names the command and the model file."""
from __future__ import annotations

import base64
import html
import json
import os
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

from bench._common import small_seed_line

pytest.importorskip('matplotlib')

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG = b'\x89PNG\r\n\x1a\n'


def catenary(*args, timeout=600) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get('PYTHONPATH')] if p])
    return subprocess.run([sys.executable, '-m', 'catenary_ros', *map(str, args)], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def small_config(tmp_path) -> Path:
    return small_seed_line(tmp_path)


class Page(HTMLParser):
    """What a browser would load and show: tags with their attributes, table cells, figure captions."""

    def __init__(self, text: str):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.sections: list[str] = []
        self.cells: list[list[tuple[str, str]]] = []   # table rows: (class, text)
        self.captions: list[str] = []
        self._cell = self._caption = None
        self.feed(text)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append((tag, attrs))
        if tag == 'h2':
            self.sections.append(attrs.get('id'))
        if tag == 'tr':
            self.cells.append([])
        if tag in ('td', 'th'):
            self._cell = [attrs.get('class') or '', '']
        if tag == 'figcaption':
            self._caption = ''

    def handle_endtag(self, tag):
        if tag in ('td', 'th') and self._cell is not None:
            self.cells[-1].append(tuple(self._cell))
            self._cell = None
        if tag == 'figcaption':
            self.captions.append(self._caption)
            self._caption = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data
        if self._caption is not None:
            self._caption += data

    def images(self) -> list[bytes]:
        return [base64.b64decode(a['src'].split(',', 1)[1]) for t, a in self.tags if t == 'img']


def assert_self_contained(text: str, page: Page) -> None:
    for tag, attrs in page.tags:
        assert tag not in ('script', 'link', 'iframe', 'object', 'embed'), tag
        for name in ('src', 'href'):
            if name in attrs:
                assert attrs[name].startswith('data:image/png;base64,'), (tag, attrs[name][:40])
    assert not re.search(r'url\(|@import|https?://', text)
    images = page.images()
    assert images and all(image.startswith(PNG) for image in images)


def test_a_study_page_has_the_table_and_every_figure(small_config, tmp_path):
    from catenary_ros.core.validation import load_ranges
    out = tmp_path / 'study'
    study = catenary('run', '--config', small_config, '--speed', 250, 300, '--json', '--out', out,
                     '--set', 'contact_wire.tension_n=18000,22000',
                     '--set', 'pantograph.masses[2].stiffness_n_m=7000,9430')
    assert study.returncode == 0, study.stderr
    rows = [json.loads(line) for line in study.stdout.splitlines()]
    result = catenary('report', out, '--html', tmp_path / 'page.html')
    assert result.returncode == 0, result.stderr
    text = (tmp_path / 'page.html').read_text()
    page = Page(text)
    assert_self_contained(text, page)
    assert page.sections == ['statistics', 'traces', 'speed', 'design', 'stiffness']
    # the traces of the first variant at each speed, then speed, design axes (heat maps) and stiffness
    assert len(page.images()) == 2 + 3
    assert "class='missing'" not in text
    # the table: a row per stored row, in the study's order, coloured by the ranges at 250 and 300 km/h
    header, *body = page.cells  # (the page's one table)
    assert header[0][1] == 'speed [km/h]'
    assert len(body) == len(rows) == 8
    ranges = {q.key: q for q in load_ranges(REPO_ROOT / 'config' / 'en50318_ranges.yaml').quantities}
    for cells, row in zip(body, rows):
        assert float(cells[0][1]) == row['speed_kmh']
        assert [int(cells[1][1]), int(cells[2][1])] == [row['set']['contact_wire.tension_n'],
                                                      row['set']['pantograph.masses[2].stiffness_n_m']]
        fm_class, fm_text = cells[4]
        assert fm_text == f"{row['fm_n']:.2f}"
        low, high = ranges['fm_n'].ranges[row['speed_kmh']]
        assert fm_class == ('pass' if low <= row['fm_n'] <= high else 'fail')
        sigma_class = cells[5][0]
        low, high = ranges['sigma_n'].ranges[row['speed_kmh']]
        assert sigma_class == ('pass' if low <= row['sigma_n'] <= high else 'fail')
    assert {c for cells in body for c, _ in cells} >= {'pass', 'fail'}
    # each figure says where it came from
    assert len(page.captions) == len(page.images())
    for caption in page.captions:
        assert 'catenary run --config' in caption and '--set contact_wire.tension_n=18000,22000' in caption
        assert str(small_config) in caption and 'sha256' in caption


def test_a_batch_run_output_page_shows_what_the_rows_have(small_config, tmp_path):
    result = catenary('run', '--config', small_config, '--speed', 200, 250, '--json',
                      '--set', 'contact_wire.tension_n=18000,22000')
    assert result.returncode == 0, result.stderr
    (tmp_path / 'rows.jsonl').write_text(result.stdout)
    report = catenary('report', tmp_path / 'rows.jsonl', '--html', tmp_path / 'page.html')
    assert report.returncode == 0, report.stderr
    text = (tmp_path / 'page.html').read_text()
    page = Page(text)
    assert_self_contained(text, page)
    assert len(page.images()) == 2  # statistics against speed, contact loss and sigma over the tension
    assert 'no traces in this input' in text and 'no model config in this input' in text
    assert len(page.cells) == 1 + 4


def test_a_recording_page(tmp_path):
    pytest.importorskip('rclpy')
    sys.path.insert(0, str(Path(__file__).parent))
    from test_recording_report import DT_NS, SPEED, _write
    path = tmp_path / 'run.mcap'
    _write(path, [''], int(420 / SPEED / (DT_NS * 1e-9)))
    result = catenary('report', path, '--html', tmp_path / 'page.html')
    assert result.returncode == 0, result.stderr
    text = (tmp_path / 'page.html').read_text()
    page = Page(text)
    assert_self_contained(text, page)
    assert len(page.images()) == 2  # force and uplift of the pass, the seed line's stiffness (one speed only)
    assert 'fewer than two speeds' in text and 'seed_ktx.yaml attached to the recording' in text


def test_an_unreadable_input_is_one_line(tmp_path):
    (tmp_path / 'notes.txt').write_text('not rows\n')
    for path in (tmp_path / 'notes.txt', tmp_path / 'missing', tmp_path):
        result = catenary('report', path, '--html', tmp_path / 'page.html')
        assert result.returncode == 1 and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert str(path) in result.stderr and 'Traceback' not in result.stderr


# --------------------------------------------------------------------------- the line features
SPEED_KMH = 250.0
ROOF_AMPLITUDE_M = 0.002


def _png_size(image: bytes) -> tuple[int, int]:
    return int.from_bytes(image[16:20], 'big'), int.from_bytes(image[20:24], 'big')


def feature_config(path: Path, dropper_statistics=True, irregular=True, roof=True) -> Path:
    """small_seed_line with the line features: dropper statistics, a random profile with dropper length errors,
    and roof sines of whole periods over the analysed span at SPEED_KMH (so their RMS is A / sqrt(2))."""
    import yaml
    data = yaml.safe_load(path.read_text())
    data['analysis']['dropper_statistics'] = dropper_statistics
    if irregular:
        data['irregularities'] = {
            'random_profile': {'seed': 5, 'psd': {'a': 1e-6, 'k0_rad_m': 0.1, 'wavelengths_m': [13.5, 189.0]}},
            'dropper_length_error': {'std_m': 0.002, 'seed': 2}}
    if roof:
        span_s = data['line']['span_length_m'] / (SPEED_KMH / 3.6)
        data['pantograph']['base_motion'] = {'sines': [{'amplitude_m': ROOF_AMPLITUDE_M,
                                                        'frequency_hz': 5 / span_s}]}
    out = path.with_name('features.yaml')
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def run_cli(capsys, *args) -> list[str]:
    from catenary_ros.cli import main
    assert main([str(a) for a in args]) == 0
    return capsys.readouterr().out.splitlines()


def test_a_study_page_shows_the_line_features_of_its_passes(small_config, tmp_path, capsys):
    from catenary_ros.core.config import load_model_config
    from catenary_ros.core.line_features import describe_irregularities, irregularity_summary
    from catenary_ros.html_report import write_report
    config = feature_config(small_config)
    cfg = load_model_config(config)
    out = tmp_path / 'study'
    command = ('run', '--config', config, '--speed', SPEED_KMH, 300, '--json', '--out', out)
    lines = [json.loads(line) for line in run_cli(capsys, *command)]
    rows = [r for r in lines if 'dropper' not in r]
    droppers = [r for r in lines if 'dropper' in r]
    assert len(rows) == 2 and len(droppers) == 2 * 9                    # 9 droppers in the analysed span
    assert all(r['static_n'] > 0 for r in droppers) and any(r['slack_steps'] for r in droppers)
    # a resumed study prints the same dropper lines, read back from the store
    again = [json.loads(line) for line in run_cli(capsys, *command)]
    assert [r for r in again if 'dropper' in r] == droppers
    write_report(out, tmp_path / 'page.html')
    text = (tmp_path / 'page.html').read_text()
    page = Page(text)
    assert_self_contained(text, page)
    assert page.sections == ['statistics', 'traces', 'irregularities', 'roof', 'droppers', 'speed', 'design',
                             'stiffness']
    summary = irregularity_summary(cfg, cfg.analysis.window_m)
    assert html.escape(describe_irregularities(summary)) in text
    # roof: whole periods over the span: RMS A / sqrt(2), peak A (to the 1 ms sampling)
    (roof,) = [cells for cells in page.cells if len(cells) == 6 and cells[0][1] == f'{SPEED_KMH:g} km/h']
    assert roof[2][1].startswith('prescribed: sines 2 mm at ')
    assert float(roof[3][1]) == pytest.approx(1000 * ROOF_AMPLITUDE_M / 2 ** 0.5, rel=0.005)
    assert float(roof[4][1]) == pytest.approx(1000 * ROOF_AMPLITUDE_M, rel=0.005)
    # droppers: a row per pass (its extremes), then per dropper what `catenary run` printed
    tables = [cells for cells in page.cells if len(cells) == 8 and cells[0][0] == 'text']
    per_dropper = [cells for cells in tables if cells[0][1].isdigit()]
    assert len(per_dropper) == len(droppers)
    for cells, row in zip(per_dropper, droppers):
        assert [c for _, c in cells] == [str(row['dropper']), f"{row['x_m']:.2f}", f"{row['max_n']:.1f}",
                                         f"{row['min_n']:.1f}", f"{row['range_n']:.1f}", f"{row['static_n']:.1f}",
                                         str(row['slack_steps']), str(row['steps'])]
    # the traces have the deviation and the roof panels: 2 more than force and uplift
    widths_heights = [_png_size(image) for image in page.images()]
    assert widths_heights[0][1] == round(80 * (5.2 + 2 * 2.0))


def test_a_study_without_line_features_shows_none(small_config, tmp_path, capsys):
    from catenary_ros.html_report import write_report
    config = feature_config(small_config, dropper_statistics=False, irregular=False, roof=False)
    out = tmp_path / 'study'
    run_cli(capsys, 'run', '--config', config, '--speed', SPEED_KMH, '--json', '--out', out)
    assert not (out / 'features').exists()
    write_report(out, tmp_path / 'page.html')
    page = Page((tmp_path / 'page.html').read_text())
    assert page.sections == ['statistics', 'traces', 'speed', 'design', 'stiffness']
    assert _png_size(page.images()[0])[1] == round(80 * 5.2)


def test_a_batch_run_output_page_shows_its_dropper_lines(small_config, tmp_path, capsys):
    from catenary_ros.html_report import write_report
    config = feature_config(small_config, irregular=False, roof=False)
    lines = run_cli(capsys, 'run', '--config', config, '--speed', SPEED_KMH, 300, '--json')
    (tmp_path / 'rows.jsonl').write_text('\n'.join(lines) + '\n')
    write_report(tmp_path / 'rows.jsonl', tmp_path / 'page.html')
    page = Page((tmp_path / 'page.html').read_text())
    assert page.sections == ['statistics', 'traces', 'droppers', 'speed', 'design', 'stiffness']
    statistics = page.cells[:3]                         # the header and a row per pass, not per dropper
    assert [cells[0][1] for cells in statistics[1:]] == [f'{SPEED_KMH:g}', '300']
    assert len(page.images()) == 1 + 2                  # against speed, a dropper figure per pass


def test_a_recording_page_shows_the_recorded_line_features(tmp_path):
    pytest.importorskip('rclpy')
    sys.path.insert(0, str(Path(__file__).parent))
    import math

    from bench._common import small_seed_line
    from catenary_ros.core.config import load_model_config
    from catenary_ros.html_report import write_report
    from recording_samples import record_simulated_pass
    cfg = load_model_config(feature_config(small_seed_line(tmp_path), roof=False))
    w = 4 * math.pi
    record_simulated_pass(tmp_path / 'run.mcap', cfg, speed_kmh=300.0, dropper_every=20,
                          roof=lambda t: (0.003 * math.sin(w * t), 0.003 * w * math.cos(w * t)))
    write_report(tmp_path / 'run.mcap', tmp_path / 'page.html')
    text = (tmp_path / 'page.html').read_text()
    page = Page(text)
    assert_self_contained(text, page)
    assert page.sections == ['statistics', 'traces', 'irregularities', 'roof', 'droppers', 'speed', 'design',
                             'stiffness']
    assert 'recorded: /pantograph/base_motion' in text
    assert len(page.images()) == 3            # the pass (with deviation and roof), its droppers, the stiffness
