"""The summary plots against speed (catenary_ros/plots.py, like the seed's Figs. 18-20)."""
from __future__ import annotations

import numpy as np
import pytest

from catenary_ros.plots import SUMMARY_QUANTITIES, plot_speed_summary, summary_series


def row(speed, pantograph='pantograph', fm=100.0, sigma=20.0, loss=0.0):
    return {'speed_kmh': speed, 'pantograph': pantograph, 'fm_n': fm, 'sigma_n': sigma,
            'stat_max_n': fm + 3 * sigma, 'stat_min_n': fm - 3 * sigma, 'contact_loss_pct': loss}


def test_series_are_one_line_per_variant_sorted_by_speed():
    rows = [row(300, fm=150), row(200, fm=80), row(300, fm=160, loss=1.5), row(200, fm=85)]
    series = summary_series(rows, ['a=1', 'a=1', 'a=2', 'a=2'])
    speeds, fm = series['fm_n']['a=1']
    assert speeds.tolist() == [200.0, 300.0] and fm.tolist() == [80.0, 150.0]
    assert series['fm_n']['a=2'][1].tolist() == [85.0, 160.0]
    assert series['contact_loss_pct']['a=2'][1].tolist() == [0.0, 1.5]
    assert series['stat_min_n']['a=1'][1].tolist() == [20.0, 90.0]


def test_two_pantographs_get_a_line_each():
    rows = [row(200, 'front'), row(200, 'rear', fm=90), row(250, 'front'), row(250, 'rear', fm=95)]
    lines = summary_series(rows)['fm_n']
    assert sorted(lines) == ['front', 'rear']
    assert np.array_equal(lines['rear'][1], [90.0, 95.0])


def test_the_plots_are_written(tmp_path):
    pytest.importorskip('matplotlib')
    paths = plot_speed_summary([row(200), row(250, fm=120)], tmp_path, name='line')
    assert [p.name for p in paths] == [q[0] for q in SUMMARY_QUANTITIES]
    for p in paths:
        assert p.read_bytes().startswith(b'\x89PNG') and p.stat().st_size > 10_000


# --------------------------------------------------------------------------- the line features
def _speed_run(droppers=(), roof=()):
    from catenary_ros.core.analyses import SpeedRun
    t = np.arange(0, 3000) * 1e-3
    x = 60.0 * t
    history = {'time': t, 'x': x, 'force': 120 + 30 * np.sin(x), 'uplift': 0.05 + 0.01 * np.sin(x / 9)}
    return SpeedRun(speed_kmh=216.0, rows=[], histories={'pantograph': history}, window_m=(63.0, 126.0),
                    support_x_m=(0.0, 63.0, 126.0, 189.0), warnings=(), droppers=tuple(droppers), roof=tuple(roof))


def _height(path) -> int:
    return int.from_bytes(path.read_bytes()[20:24], 'big')


DROPPERS = [{'dropper': 9, 'x_m': 67.5, 'max_n': 150.0, 'min_n': 0.0, 'range_n': 150.0, 'slack_steps': 12,
             'steps': 3000, 'static_n': 90.0},
            {'dropper': 10, 'x_m': 74.25, 'max_n': 130.0, 'min_n': 40.0, 'range_n': 90.0, 'slack_steps': 0,
             'steps': 3000, 'static_n': 85.0}]


def test_a_run_without_line_features_gets_its_two_plots(tmp_path):
    pytest.importorskip('matplotlib')
    from catenary_ros.plots import plot_speed_run
    paths = plot_speed_run(_speed_run(), tmp_path)
    assert [p.name for p in paths] == ['contact_force_216kmh.png', 'uplift_216kmh.png']
    assert _height(paths[0]) == 4 * 110


def test_a_run_with_line_features_gets_the_deviation_roof_and_dropper_plots(tmp_path):
    pytest.importorskip('matplotlib')
    from catenary_ros.core.line_features import WireDeviation
    from catenary_ros.plots import plot_speed_run
    grid = np.linspace(0.0, 189.0, 1891)
    deviation = WireDeviation(grid, 0.003 * np.sin(grid / 10), np.array([0.0, 67.5, 189.0]),
                              np.array([0.0, 0.001, 0.0]))
    run = _speed_run(DROPPERS, [{'pantograph': 'pantograph', 'motion': 'sines', 'rms_m': 0.001, 'peak_m': 0.002,
                                 'n_samples': 10}])
    x = run.histories['pantograph']['x']
    paths = plot_speed_run(run, tmp_path, deviation=deviation, roof=[('pantograph', x, 0.002 * np.sin(x))])
    assert [p.name for p in paths] == ['contact_force_216kmh.png', 'uplift_216kmh.png', 'roof_motion_216kmh.png',
                                       'dropper_forces_216kmh.png']
    assert _height(paths[0]) == 6 * 110                                 # the deviation panel under the force
    assert all(p.read_bytes().startswith(b'\x89PNG') for p in paths)


def test_the_dropper_panel_marks_extremes_static_and_slack_counts():
    matplotlib = pytest.importorskip('matplotlib')
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from catenary_ros.plots import draw_dropper_forces
    fig, ax = plt.subplots()
    draw_dropper_forces(ax, DROPPERS)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert list(lines['max'].get_ydata()) == [150.0, 130.0] and list(lines['min'].get_ydata()) == [0.0, 40.0]
    assert list(lines['static'].get_ydata()) == [90.0, 85.0]
    assert list(lines['slack (count)'].get_xdata()) == [67.5]
    assert [text.get_text() for text in ax.texts] == ['12']
    plt.close(fig)
    fig, ax = plt.subplots()
    draw_dropper_forces(ax, [{**DROPPERS[1]}])                           # none slack: no slack marks
    assert 'slack (count)' not in {line.get_label() for line in ax.get_lines()} and not ax.texts
    plt.close(fig)
