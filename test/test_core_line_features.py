"""What the reports say about the line features (core/line_features.py, core/droppers.py): the contact wire's
deviation from its design height, its RMS and peak, the roof motion along a pass, and the dropper summary of
recorded samples (a subset of the droppers per sample) against the summary of every step."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from catenary_ros.core.base_motion import SineBaseMotion
from catenary_ros.core.catenary import CatenaryModel
from catenary_ros.core.config import load_model_config, parse_model_config
from catenary_ros.core.droppers import DropperForceStatistics, extremes
from catenary_ros.core.line_features import (
    base_motion_along,
    contact_wire_deviation,
    describe_irregularities,
    irregularity_summary,
    roof_summary,
)

CONFIG = Path(__file__).resolve().parents[1] / "config"


def test_no_irregularities_no_deviation():
    cfg = load_model_config(CONFIG / "seed_ktx.yaml")
    assert contact_wire_deviation(cfg) is None and irregularity_summary(cfg, cfg.analysis.window_m) is None


def test_the_deviation_is_the_held_one_at_droppers_and_supports(tmp_path):
    """A measured sine of 3 mm and 63 m wavelength plus dropper length errors: at every support and dropper the
    deviation is the irregularities' held_deviation (what the form-finding holds); its RMS and peak over the
    window are those of the 0.1 m grid there."""
    data = yaml.safe_load((CONFIG / "seed_ktx.yaml").read_text())
    x = np.arange(0.0, 630.0 + 0.5, 0.5).tolist()
    lines = ["position_m, deviation_m"] + [f"{a!r}, {0.003 * math.sin(2 * math.pi * a / 63.0)!r}" for a in x]
    (tmp_path / "sine.csv").write_text("\n".join(lines) + "\n")
    data["irregularities"] = {"measured_profile": {"file": "sine.csv"},
                              "dropper_length_error": {"std_m": 0.001, "seed": 7}}
    cfg = parse_model_config(data, str(tmp_path / "model.yaml"))
    deviation = contact_wire_deviation(cfg)
    model = CatenaryModel(cfg)
    held_s, held_d = cfg.irregularities.held_deviation(model.support_x, model.dropper_x, cfg.line.length_m)
    expected = dict(zip(np.concatenate([model.support_x, model.dropper_x]).tolist(),
                        np.concatenate([held_s, held_d]).tolist()))
    assert len(deviation.held_x_m) == len(expected)
    for position, value in zip(deviation.held_x_m.tolist(), deviation.held_m.tolist()):
        assert value == pytest.approx(expected[position], abs=1e-12)
    # on the grid too (it passes through every support; droppers on the grid where their position is)
    on_grid = np.isin(np.round(deviation.x_m, 6), np.round(deviation.held_x_m, 6))
    grid_values = dict(zip(np.round(deviation.x_m[on_grid], 6).tolist(), deviation.deviation_m[on_grid].tolist()))
    for position, value in zip(np.round(deviation.held_x_m, 6).tolist(), deviation.held_m.tolist()):
        if position in grid_values:
            assert grid_values[position] == pytest.approx(value, abs=1e-12)
    summary = irregularity_summary(cfg, cfg.analysis.window_m, deviation)
    window = (deviation.x_m >= 252.0) & (deviation.x_m <= 378.0)
    assert summary["rms_m"] == pytest.approx(math.sqrt(np.mean(deviation.deviation_m[window] ** 2)), rel=1e-12)
    assert summary["peak_m"] == pytest.approx(np.abs(deviation.deviation_m[window]).max(), rel=1e-12)
    assert 0.5 * 0.003 < summary["rms_m"] < 1.5 * 0.003 / math.sqrt(2)
    assert [p["kind"] for p in summary["parts"]] == ["measured_profile", "dropper_length_error"]
    assert summary["parts"][1] == {"kind": "dropper_length_error", "std_m": 0.001, "seed": 7}
    text = describe_irregularities(summary)
    assert text.startswith("measured profile ") and "dropper length errors (std 1 mm, seed 7)" in text
    assert text.endswith("over 252-378 m")


def test_a_random_profile_names_its_psd_and_expected_rms():
    cfg = load_model_config(CONFIG / "seed_ktx_irregular.yaml")
    (random, _) = irregularity_summary(cfg, cfg.analysis.window_m)["parts"]
    assert random["kind"] == "random_profile" and random["psd"] == {"a": 1e-6, "k0_rad_m": 0.1,
                                                                  "wavelengths_m": [13.5, 630.0]}
    k1, k2 = 2 * math.pi / 630.0, 2 * math.pi / 13.5
    expected = math.sqrt(1e-6 / 0.1 * (math.atan(k2 / 0.1) - math.atan(k1 / 0.1)))
    assert random["expected_rms_m"] == pytest.approx(expected)


def test_roof_motion_along_a_pass_and_its_rms_over_the_window():
    motion = SineBaseMotion((0.002,), (5.0,), (0.3,))
    t = np.arange(0, 2001) * 1e-3
    x = 80.0 * t
    z = base_motion_along(motion, t, x, 80.0)
    assert np.allclose(z, 0.002 * np.sin(2 * math.pi * 5.0 * t + 0.3), rtol=0, atol=1e-15)
    # 40 m..120 m: 0.5 .. 1.5 s, five whole periods: RMS A / sqrt(2)
    summary = roof_summary(z, x, (40.0, 120.0))
    assert summary["n_samples"] == 1001
    assert summary["rms_m"] == pytest.approx(0.002 / math.sqrt(2), rel=2e-3)
    assert summary["peak_m"] == pytest.approx(0.002, rel=1e-3)
    nan_before = np.where(t < 1.0, np.nan, z)   # a recorded input starting at 1 s: counted from there
    assert roof_summary(nan_before, x, (40.0, 120.0))["n_samples"] == 501
    assert roof_summary(z, x, (500.0, 600.0)) == {"rms_m": None, "peak_m": None, "n_samples": 0}


def test_dropper_samples_of_some_droppers_give_the_summary_of_those_samples():
    """The recorded case (index: the droppers of one sample) against numpy over the same samples; given every
    dropper every time, it is the batch case, number for number."""
    rng = np.random.default_rng(3)
    x = np.arange(10) * 6.75
    forces = np.maximum(rng.normal(80.0, 60.0, (200, 10)), 0.0)
    everything = DropperForceStatistics(x, (10.0, 50.0), static_n=np.full(10, 80.0))
    subsets = DropperForceStatistics(x, (10.0, 50.0), static_n=np.full(10, 80.0))
    partial = DropperForceStatistics(x, (10.0, 50.0))
    seen = [[] for _ in range(10)]
    for k, f in enumerate(forces):
        everything.add(f, f == 0.0)
        subsets.add(f, f == 0.0, index=np.arange(10))
        near = np.arange(k % 7, k % 7 + 4)
        partial.add(f[near], f[near] == 0.0, index=near)
        for j in near:
            seen[j].append(f[j])
    assert everything.rows() == subsets.rows()
    rows = partial.rows()
    assert [r["dropper"] for r in rows] == [2, 3, 4, 5, 6, 7]
    for row in rows:
        values = np.array(seen[row["dropper"]])
        assert (row["max_n"], row["min_n"], row["steps"]) == (values.max(), values.min(), len(values))
        assert row["slack_steps"] == int(np.sum(values == 0.0)) and "static_n" not in row
    assert everything.rows()[0]["static_n"] == 80.0
    summary = extremes(rows)
    assert summary["max_n"] == max(r["max_n"] for r in rows) and summary["droppers"] == 6
    assert summary["slack_droppers"] == sum(1 for r in rows if r["slack_steps"])
