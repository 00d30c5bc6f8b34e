"""The seed's analyses (catenary_ros.core.analyses): static deflection with
tension-only droppers, stiffness along a span, constant moving load, wave
speed, and batch runs with one and two pantographs.

Closed-form checks of the model itself (string deflection, frequencies,
energy, pulse speed) are in the lead's core tests; these check the analyses
against the model's own time stepper and against each other.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from catenary_ros.core.analyses import (
    RESULT_KEYS,
    PassRunner,
    StaticSolver,
    moving_load_response,
    run_speed,
    run_speeds,
    static_deflection,
    stiffness_along_span,
    wave_speed_relation,
)
from catenary_ros.core.config import load_model_config, parse_model_config
from catenary_ros.core.simulation import make_simulation

CONFIG_DIR = Path(__file__).resolve().parents[1] / 'config'
SEED = CONFIG_DIR / 'seed_ktx.yaml'


@pytest.fixture(scope='module')
def seed_cfg():
    return load_model_config(SEED)


@pytest.fixture(scope='module')
def seed_solver(seed_cfg):
    return StaticSolver(seed_cfg)


def seed_dict() -> dict:
    return yaml.safe_load(SEED.read_text())


def small_line(n_spans: int = 4, element_length_m: float = 1.0, time_step_s: float = 0.001, **changes) -> dict:
    """The seed line shortened (cheap runs): window = the two middle spans."""
    d = seed_dict()
    d['line']['n_spans'] = n_spans
    d['simulation']['element_length_m'] = element_length_m
    d['simulation']['time_step_s'] = time_step_s
    mid = n_spans // 2
    d['analysis']['window_spans'] = [mid, mid + 1]
    for dotted, value in changes.items():
        section, key = dotted.split('__')
        d[section][key] = value
    return d


# ---------------------------------------------------------------- stiffness
def test_stiffness_is_periodic_across_middle_spans(seed_cfg, seed_solver):
    spans = [stiffness_along_span(seed_cfg, span_index=i, solver=seed_solver) for i in (3, 4, 5)]
    for other in spans[1:]:
        np.testing.assert_allclose(other.position_in_span_m, spans[0].position_in_span_m, atol=1e-9)
        np.testing.assert_allclose(other.stiffness_n_m, spans[0].stiffness_n_m, rtol=1e-3)
    # ... and an end span is not like them (the fixed line end): the comparison can fail
    end = stiffness_along_span(seed_cfg, span_index=0, solver=seed_solver)
    assert not np.allclose(end.stiffness_n_m[1:-1], spans[0].stiffness_n_m[1:-1], rtol=1e-3)


def test_stiffness_highest_at_supports_lowest_mid_span(seed_cfg, seed_solver):
    s = stiffness_along_span(seed_cfg, solver=seed_solver)
    span = seed_cfg.line.span_length_m
    assert s.span_index == (seed_cfg.line.n_spans - 1) // 2
    assert s.position_in_span_m[0] == pytest.approx(0.0) and s.position_in_span_m[-1] == pytest.approx(span)
    k = s.stiffness_n_m
    assert np.argmax(k) in (0, len(k) - 1), 'stiffest point is not at a support'
    at_min = s.position_in_span_m[np.argmin(k)]
    assert span / 3 < at_min < 2 * span / 3, f'softest point at {at_min:.1f} m, not in the middle third'
    assert k[0] > 2.0 * k.min()
    assert 0.0 < s.uniformity < 1.0
    e = s.elasticity_mm_n
    assert s.uniformity == pytest.approx((e.max() - e.min()) / (e.max() + e.min()))
    # elasticity is the inverse of stiffness, in mm/N
    np.testing.assert_allclose(e * k, 1000.0)


# ---------------------------------------------------------------- static deflection
def test_static_deflection_equals_simulation_static_start(seed_cfg):
    """The solver and the time stepper's own static start give the same field."""
    x, force = 283.5 + 3.0, 60.0  # mid-span of span 5, between droppers; small enough that no dropper goes slack
    static = static_deflection(seed_cfg, x, force)
    assert len(static.slack_dropper_x_m) == 0
    assert static.uplift_at_load_m > 0.0

    cfg = seed_cfg.with_overrides(start_position_m=x)
    loaded = make_simulation(cfg, prescribed_force_n=force).wire_profile()
    unloaded = make_simulation(cfg, prescribed_force_n=0.0).wire_profile()
    np.testing.assert_allclose(loaded.x_m, static.x_m)
    contact = loaded.contact_z_m - unloaded.contact_z_m
    messenger = loaded.messenger_z_m - unloaded.messenger_z_m
    scale = np.abs(static.contact_w_m).max()
    np.testing.assert_allclose(contact, static.contact_w_m, atol=1e-6 * scale)
    np.testing.assert_allclose(messenger, static.messenger_w_m, atol=1e-6 * scale)
    node = int(np.argmin(np.abs(static.x_m - x)))
    assert contact[node] == pytest.approx(static.uplift_at_load_m, rel=0.02)


def test_static_deflection_drops_slack_droppers(seed_cfg, seed_solver):
    """A large load at a dropper pushes it into compression: it goes slack and
    the wire deflects more than the all-taut (linear) model says."""
    x = 4 * 63.0 + 31.5  # the middle dropper of span 5
    force = 400.0
    result = seed_solver.solve(x, force)
    assert any(abs(xd - x) < 1e-6 for xd in result.slack_dropper_x_m)
    assert result.iterations >= 2

    m = seed_solver.model
    t0, kd = m.static.dropper_tension_n, m.static.dropper_stiffness_n_m
    idx = {int(n): j for j, n in enumerate(m.dropper_nodes)}
    stretch = np.array([result.messenger_w_m[n] - result.contact_w_m[n] for n in m.dropper_nodes])
    would_carry = t0 + kd * stretch
    slack = np.zeros(len(t0), dtype=bool)
    for xd in result.slack_dropper_x_m:
        slack[idx[int(np.argmin(np.abs(m.x - xd)))]] = True
    assert np.all(would_carry[~slack] >= 0.0), 'a taut dropper is in compression'
    assert np.all(would_carry[slack] <= 0.0), 'a slack dropper would pull if reattached'
    np.testing.assert_allclose(result.dropper_force_n[slack], 0.0)

    taut_cfg = dataclasses.replace(seed_cfg, droppers=dataclasses.replace(seed_cfg.droppers,
                                                                          slack_in_compression=False))
    linear = static_deflection(taut_cfg, x, force)
    assert len(linear.slack_dropper_x_m) == 0
    assert result.uplift_at_load_m > 1.02 * linear.uplift_at_load_m
    # below the slack threshold both agree, and the response is linear in the force
    small = seed_solver.solve(x, 20.0)
    assert len(small.slack_dropper_x_m) == 0
    assert small.uplift_at_load_m == pytest.approx(linear.uplift_at_load_m * 20.0 / force, rel=1e-9)


def test_static_deflection_refuses_a_load_off_the_line(seed_cfg, seed_solver):
    with pytest.raises(ValueError, match='outside the line'):
        seed_solver.solve(-1.0, 100.0)


# ---------------------------------------------------------------- moving load
def test_moving_load_at_low_speed_approaches_static_deflection():
    # 4 short-cut spans, coarse step: at these speeds the response is slow
    cfg = parse_model_config(small_line(time_step_s=0.02), 'small.yaml')
    solver = StaticSolver(cfg)
    force = 100.0
    errors = {}
    for speed in (10.0, 40.0):
        r = moving_load_response(cfg, speed, force)
        assert r.speed_kmh == speed and len(r.time_s) == len(r.x_m) == len(r.uplift_m)
        assert np.all(np.diff(r.x_m) > 0)
        middle = (r.x_m > 63.0) & (r.x_m < 189.0)
        xs, dyn = r.x_m[middle][::5], r.uplift_m[middle][::5]
        static = np.array([solver.solve(float(x), force).uplift_at_load_m for x in xs])
        errors[speed] = np.max(np.abs(dyn - static)) / np.max(static)
    assert errors[10.0] < 0.02, errors
    assert errors[10.0] < errors[40.0], f'the response does not approach the static one as speed drops: {errors}'


# ---------------------------------------------------------------- wave speed
def test_wave_speed_relation_string_vs_beam():
    t, ei, m = 20000.0, 322.2, 1.33
    table = wave_speed_relation(t, ei, m, [0.0, 10.0, 100.0, 500.0])
    c = math.sqrt(t / m)
    np.testing.assert_allclose(table.string_speed_mps, c)
    assert table.beam_speed_mps[0] == pytest.approx(c)
    assert np.all(np.diff(table.beam_speed_mps) > 0), 'the beam is not dispersive'
    # the pair (omega, k) of eq. 1 satisfies the tensioned-beam dispersion relation m w^2 = T k^2 + EI k^4
    w = 2 * math.pi * table.frequency_hz
    k = table.beam_wave_number_1_m
    np.testing.assert_allclose(m * w ** 2, t * k ** 2 + ei * k ** 4, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(table.beam_speed_mps[1:], w[1:] / k[1:], rtol=1e-9)
    no_bending = wave_speed_relation(t, 0.0, m, [100.0])
    assert no_bending.beam_speed_mps[0] == pytest.approx(c)
    with pytest.raises(ValueError):
        wave_speed_relation(-1.0, ei, m, [1.0])


# ---------------------------------------------------------------- batch runs
def two_pantographs(d: dict, spacing_m: float) -> dict:
    d = copy.deepcopy(d)
    d['train'] = {'pantographs': [{'name': 'leading', 'offset_m': 0.0},
                                  {'name': 'trailing', 'offset_m': spacing_m}]}
    return d


COMPARED = ('fm_n', 'sigma_n', 'max_n', 'min_n', 'uplift_mean_m', 'uplift_sigma_m')


def test_run_speeds_gives_one_row_per_pantograph_and_speed():
    cfg = parse_model_config(small_line(n_spans=3), 'small.yaml')
    rows = run_speeds(cfg, [120.0, 160.0])
    assert [(r['speed_kmh'], r['pantograph']) for r in rows] == [(120.0, 'pantograph'), (160.0, 'pantograph')]
    for r in rows:
        assert tuple(r) == RESULT_KEYS
        assert r['n_samples'] > 0 and r['steps'] > r['n_samples'] and r['wall_s'] > 0
        assert r['stat_max_n'] == pytest.approx(r['fm_n'] + 3 * r['sigma_n'])
        assert r['min_n'] <= r['fm_n'] <= r['max_n']
    assert rows[0]['fm_n'] != rows[1]['fm_n']
    with pytest.raises(ValueError):
        run_speeds(cfg, [1000.0])


def test_two_pantographs_farther_apart_than_the_line_run_like_one():
    """Each pantograph alone on the line: the same statistics as a single-pantograph run.

    The line must be back at rest when the trailing pantograph arrives; with the seed's Rayleigh damping
    (0.0125 1/s, 1e-4 s) the low modes ring for minutes, so this line is given strong mass damping.
    """
    d = small_line(damping__rayleigh_alpha_1_s=5.0)
    single = run_speed(parse_model_config(d, 'single.yaml'), 200.0).rows[0]
    line_length = d['line']['n_spans'] * d['line']['span_length_m']
    rows = run_speed(parse_model_config(two_pantographs(d, 1.2 * line_length), 'two.yaml'), 200.0).rows
    assert [r['pantograph'] for r in rows] == ['leading', 'trailing']
    for r in rows:
        for key in COMPARED:
            assert r[key] == pytest.approx(single[key], rel=0.01), (r['pantograph'], key, r[key], single[key])
        assert r['contact_loss_pct'] == pytest.approx(single['contact_loss_pct'], abs=0.1)


def test_two_pantographs_200m_apart_on_the_seed_line(seed_cfg):
    """Two pantographs 200 m apart at 300 km/h. The trailing pantograph rides on the waves the leading one
    leaves: its contact force varies more."""
    cfg = parse_model_config(two_pantographs(seed_dict(), 200.0), 'seed_two.yaml')
    rows = run_speed(cfg, 300.0).rows
    assert [r['pantograph'] for r in rows] == ['leading', 'trailing']
    lead, trail = rows
    for r in rows:
        assert tuple(r) == RESULT_KEYS and r['n_samples'] > 0
        assert 0.0 <= r['contact_loss_pct'] <= 100.0
    assert trail['sigma_n'] > 1.2 * lead['sigma_n']


def _without_wall(run):
    return [{k: v for k, v in r.items() if k != 'wall_s'} for r in run.rows]


def assert_passes_reuse_their_simulation(cfg, speeds):
    """A PassRunner's passes are those of new Simulations, bit for bit (rows and histories), and the passes of
    one model share one Simulation."""
    runner = PassRunner()
    kept = None
    for v in speeds:
        reused = runner.run(cfg, v)
        sim = runner.simulation(cfg, v)  # (a reset: the next run resets again)
        assert kept is None or sim is kept
        kept = sim
        fresh = run_speed(cfg, v)
        assert _without_wall(reused) == _without_wall(fresh), v
        for name, history in fresh.histories.items():
            for key, values in history.items():
                np.testing.assert_array_equal(reused.histories[name][key], values, err_msg=f'{v} {name} {key}')


def test_passes_of_one_model_reuse_the_simulation_and_give_the_same_rows():
    # 300 and 330 km/h on the short line have slack droppers and contact loss: the reset must clear them
    cfg = parse_model_config(small_line(), 'small.yaml')
    assert_passes_reuse_their_simulation(cfg, [300.0, 200.0, 330.0, 300.0])
    fresh = run_speed(cfg, 330.0)
    assert fresh.rows[0]['contact_loss_pct'] > 0.0


def test_passes_of_two_pantographs_reuse_the_simulation_and_give_the_same_rows():
    cfg = parse_model_config(two_pantographs(small_line(), 60.0), 'two.yaml')
    assert_passes_reuse_their_simulation(cfg, [250.0, 300.0])


def test_a_pass_after_a_failed_one_is_that_of_a_new_simulation():
    """Downforce that only at 300 km/h pulls the pantograph off the wire: that pass fails in the middle of the
    reset (its static start), and the next pass on the same Simulation is still the one of a new Simulation."""
    d = small_line(n_spans=3)
    d['pantograph']['masses'][1]['aero_uplift'] = {'quadratic_n_s2_m2': -0.02}
    cfg = parse_model_config(d, 'downforce.yaml')
    runner = PassRunner()
    first = runner.run(cfg, 100.0)
    with pytest.raises(ValueError, match='does not reach the wire'):
        runner.run(cfg, 300.0)
    again = runner.run(cfg, 100.0)
    assert _without_wall(again) == _without_wall(first) == _without_wall(run_speed(cfg, 100.0))


def test_a_pass_runner_builds_a_new_simulation_for_another_model_mesh_or_step():
    cfg = parse_model_config(small_line(n_spans=3), 'small.yaml')
    other = parse_model_config(small_line(n_spans=3, contact_wire__tension_n=23000.0), 'tauter.yaml')
    runner = PassRunner()
    first = runner.simulation(cfg, 200.0)
    assert runner.simulation(parse_model_config(small_line(n_spans=3), 'small.yaml'), 250.0) is first  # an equal one
    assert runner.simulation(other, 200.0) is not first
    assert runner.simulation(other, 200.0, time_step_s=0.002).dt == 0.002
    assert runner.simulation(other, 200.0, element_length_m=0.5).model.n_free > first.model.n_free
    assert runner.run(other, 200.0).rows[0]['sigma_n'] != runner.run(cfg, 200.0).rows[0]['sigma_n']


def test_sweep_worker_count():
    from catenary_ros.core.sweep import available_cpus, worker_count
    assert worker_count(1, 10) == 1
    assert worker_count(0, 1000) == available_cpus()
    assert worker_count(8, 3) == 3      # never more processes than speeds
    assert worker_count(0, 0) == 1
    with pytest.raises(ValueError, match='jobs'):
        worker_count(-1, 4)


def test_extremes_tied_within_rounding_are_placed_at_the_first_of_them():
    """A symmetric span has its minimum at two mirror points whose stiffnesses differ in the last bits; the
    published position must not flip between them with rounding noise."""
    from catenary_ros.core.analyses import SpanStiffness
    x = np.array([0.0, 25.0, 30.0, 55.0])
    for k in ([7000.0, 2325.6286, 2325.6286 * (1 - 1e-13), 7000.0 * (1 + 1e-13)],
              [7000.0 * (1 + 1e-13), 2325.6286 * (1 - 1e-13), 2325.6286, 7000.0]):
        k = np.array(k)
        s = SpanStiffness(4, 100.0, x, x, 100.0 / k, k, 1e3 / k, np.zeros(4, dtype=int)).summary()
        assert (s["stiffness_min_at_m"], s["stiffness_max_at_m"]) == (25.0, 0.0)
