"""EN 50318 reference ranges (config/en50318_ranges.yaml) and the row-by-row
comparison (catenary_ros.core.validation). The real model is run against the
table in test_cli.py (`catenary validate`)."""
from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from catenary_ros.core.config import ConfigError
from catenary_ros.core.statistics import ContactStatistics
from catenary_ros.core.validation import all_pass, compare, load_ranges, parse_ranges

RANGES = Path(__file__).resolve().parents[1] / 'config' / 'en50318_ranges.yaml'
EN50318_KEYS = ('fm_n', 'sigma_n', 'stat_max_n', 'stat_min_n', 'max_n', 'min_n', 'max_support_uplift_m',
                'contact_loss_pct')


@pytest.fixture(scope='module')
def ranges():
    return load_ranges(RANGES)


def inside(ranges, speed) -> ContactStatistics:
    """Statistics in the middle of every range at `speed` (model units)."""
    values = {q.key: 0.5 * sum(q.ranges[speed]) / q.scale for q in ranges.quantities}
    return ContactStatistics(uplift_mean_m=0.05, uplift_sigma_m=0.01, n_samples=1000, **values)


def test_table_is_complete_and_sourced(ranges):
    assert 'EN 50318' in ranges.source and 'IEEE' in ranges.source
    assert ranges.speeds_kmh == (250.0, 300.0)
    assert tuple(q.key for q in ranges.quantities) == EN50318_KEYS
    for q in ranges.quantities:
        for speed in ranges.speeds_kmh:
            low, high = q.ranges[speed]
            assert low <= high
    uplift = next(q for q in ranges.quantities if q.key == 'max_support_uplift_m')
    assert uplift.unit == 'mm' and uplift.scale == 1000.0


def test_statistics_inside_every_range_pass(ranges):
    rows = compare({v: inside(ranges, v) for v in ranges.speeds_kmh}, ranges)
    assert len(rows) == len(ranges.speeds_kmh) * len(ranges.quantities)
    assert all(r.passed for r in rows) and all_pass(rows)
    assert {r.speed_kmh for r in rows} == {250.0, 300.0}
    support = next(r for r in rows if r.key == 'max_support_uplift_m' and r.speed_kmh == 250.0)
    assert support.unit == 'mm' and support.low <= support.value <= support.high  # metres shown in mm


def test_one_value_outside_fails_only_its_row(ranges):
    good = inside(ranges, 300.0)
    low, high = next(q for q in ranges.quantities if q.key == 'sigma_n').ranges[300.0]
    bad = dataclasses.replace(good, sigma_n=high + 0.01)
    rows = compare({300.0: bad}, ranges, pantograph='trailing')
    failed = [r for r in rows if not r.passed]
    assert [r.key for r in failed] == ['sigma_n']
    assert failed[0].to_dict()['pass'] is False and failed[0].pantograph == 'trailing'
    assert not all_pass(rows)
    # any contact loss fails the 0 - 0 row; a dict of statistics works as well as the dataclass
    loss = compare({250.0: {**inside(ranges, 250.0).to_dict(), 'contact_loss_pct': 0.07}}, ranges)
    assert [r.key for r in loss if not r.passed] == ['contact_loss_pct']


def test_missing_value_fails_and_unknown_speed_is_an_error(ranges):
    stats = dataclasses.replace(inside(ranges, 250.0), max_support_uplift_m=math.nan)
    rows = compare({250.0: stats}, ranges)
    row = next(r for r in rows if r.key == 'max_support_uplift_m')
    assert not row.passed and row.to_dict()['value'] is None
    with pytest.raises(ValueError, match='200'):
        compare({200.0: inside(ranges, 250.0)}, ranges)
    assert not all_pass([])


@pytest.mark.parametrize('change, key', [
    (lambda d: d.pop('source'), 'source'),
    (lambda d: d['quantities'][1]['ranges'].update({250: [31, 26]}), 'quantities[1].ranges.250'),
    (lambda d: d['quantities'][0]['ranges'].pop(300), 'quantities[0].ranges'),
    (lambda d: d['quantities'][2].update({'colour': 'red'}), 'quantities[2].colour'),
    (lambda d: d['quantities'][3].update({'key': 'fm'}), 'quantities[3].key'),
    (lambda d: d.update({'speeds_kmh': []}), 'speeds_kmh'),
])
def test_bad_table_names_the_key(change, key):
    data = copy.deepcopy(yaml.safe_load(RANGES.read_text()))
    change(data)
    with pytest.raises(ConfigError) as err:
        parse_ranges(data, 'ranges.yaml')
    assert str(err.value).startswith(f'ranges.yaml: {key}'), str(err.value)


def test_unreadable_table_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_ranges(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('source: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_ranges(bad)
