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
