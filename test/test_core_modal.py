"""The reduced (modal) method, catenary_ros/core/modal.py, against closed forms
and against the direct method (no ROS needed).

The seed line at the default 0.5 m mesh needs a ~30 s eigen-solve, so these
tests use short lines and the 1 m mesh; the seed-line comparison at the
default settings is in README.md ("Reduced (modal) method") with its command.
"""
from __future__ import annotations

import copy
import logging
from pathlib import Path

import numpy as np
import pytest
import yaml

from catenary_ros.core.banded import BandedSPD
from catenary_ros.core.catenary import CatenaryModel, single_wire_matrices
from catenary_ros.core.config import ConfigError, WireConfig, parse_model_config
from catenary_ros.core.direct import DirectCatenary
from catenary_ros.core.modal import ModalCatenary, basis_cache_path, modal_basis, modes_up_to
from catenary_ros.core.simulation import make_simulation

CONFIG = Path(__file__).resolve().parents[1] / "config"
SEED = yaml.safe_load((CONFIG / "seed_ktx.yaml").read_text())


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    """Bases go to a cache of this test session, not the user's."""
    monkeypatch.setenv("CATENARY_MODAL_CACHE", str(tmp_path_factory.getbasetemp() / "modal-cache"))


def line(n_spans=4, element_length_m=1.0, time_step_s=0.001, numerics=None, **analysis):
    d = copy.deepcopy(SEED)
    d["line"]["n_spans"] = n_spans
    d["simulation"].update(element_length_m=element_length_m, time_step_s=time_step_s)
    mid = n_spans // 2
    d["analysis"]["window_spans"] = [mid, mid + 1]
    d["analysis"].update(analysis)
    if numerics is not None:
        d["numerics"] = numerics
    return d


def test_modes_of_a_tensioned_pinned_beam_match_the_closed_form():
    length, tension, ei, mass = 63.0, 20000.0, 195.0, 1.35
    x = np.linspace(0.0, length, 121)
    k, m, _ = single_wire_matrices(WireConfig(mass, tension, ei), x)
    keep = np.setdiff1d(np.arange(2 * len(x)), [0, 2 * (len(x) - 1)])
    kk, mm = k[keep][:, keep], m[keep][:, keep]
    omega2, phi = modes_up_to(kk, mm, cutoff_hz=12.0)
    n = np.arange(1, len(omega2) + 1)
    beta = n * np.pi / length
    exact = beta ** 2 * np.sqrt(ei / mass) * np.sqrt(1.0 + tension / (ei * beta ** 2))
    assert len(omega2) == int(np.sum(exact / (2 * np.pi) <= 12.0))  # exactly the modes below the cutoff
    np.testing.assert_allclose(np.sqrt(omega2), exact, rtol=1e-3)
    np.testing.assert_allclose(phi.T @ (mm @ phi), np.eye(len(omega2)), atol=1e-9)  # mass-normalised


@pytest.fixture(scope="module")
def short_model():
    cfg = parse_model_config(line(n_spans=3), "short.yaml")
    return cfg, CatenaryModel(cfg)


def test_modal_static_deflection_with_residual_equals_the_direct_static_solve(short_model, tmp_path, monkeypatch):
    monkeypatch.setenv("CATENARY_MODAL_CACHE", str(tmp_path))
    cfg, model = short_model
    basis = modal_basis(model, 40.0)
    kf = BandedSPD(model.K)
    errors_with, errors_without = [], []
    for x in (20.3, 63.0, 70.1, 94.5, 120.7):
        e = model.element_of(x)
        n = model.shape_at(e, x)
        load = model.contact_load_vector(x)
        exact = kf.solve(load)
        dofs = model.contact_dofs(e)
        ok = dofs >= 0
        w_exact = float(n[ok] @ exact[dofs[ok]])
        phi_x = load @ basis.phi
        w_modal = float(phi_x @ (phi_x / basis.omega2))
        w_residual = float(n @ basis.r_blocks[e] @ n)
        errors_with.append(abs(w_modal + w_residual - w_exact) / w_exact)
        errors_without.append(w_residual * cfg.contact_stiffness_n_m)
        # and at the droppers (their elongations) and supports: modal + residual = K^-1
        md, cd = model.dropper_messenger_dof, model.dropper_contact_dof
        du_modal = (basis.phi[md] - basis.phi[cd]) @ (phi_x / basis.omega2)
        du_res = n @ basis.r_drop_c.reshape(-1, len(md))[2 * e:2 * e + 4]
        np.testing.assert_allclose(du_modal + du_res, exact[md] - exact[cd], atol=1e-12 * np.abs(exact).max())
    assert max(errors_with) < 1e-9
    # the truncated modes' static flexibility is small against the wire's, not against the contact spring's
    assert min(errors_without) > 0.05


def run(sim, n_steps=None):
    steps = 0
    while not sim.finished and (n_steps is None or steps < n_steps):
        sim.step()
        steps += 1
    return sim.history(0)


def test_modal_with_every_mode_is_the_direct_method():
    """Kept modes: all of them (cutoff above the highest frequency). The modal
    Newmark recurrences are then the direct method's three-level scheme in
    other coordinates: the same history to round-off, slack droppers included."""
    d = line(n_spans=3, element_length_m=1.0, time_step_s=0.001)
    direct = make_simulation(parse_model_config(d, "short.yaml"), speed_kmh=300.0)
    d["numerics"] = {"method": "modal", "modal_cutoff_hz": 1000.0}
    modal = make_simulation(parse_model_config(d, "short.yaml"), speed_kmh=300.0)
    assert isinstance(modal.catenary, ModalCatenary) and modal.catenary.basis.n_modes == modal.model.n_free
    hd, hm = run(direct), run(modal)
    assert len(hd["force"]) == len(hm["force"]) > 500
    scale = np.abs(hd["force"]).max()
    np.testing.assert_allclose(hm["force"], hd["force"], atol=1e-7 * scale)
    np.testing.assert_allclose(hm["uplift"], hd["uplift"], atol=1e-9)
    np.testing.assert_allclose(hm["support_uplift"], hd["support_uplift"], atol=1e-9)
    np.testing.assert_allclose(modal.dropper_forces(), direct.dropper_forces(), atol=1e-6)
    assert np.array_equal(modal.slack_droppers, direct.slack_droppers)


def test_truncated_modal_statistics_agree_with_the_direct_method():
    """A 5-span seed line, 1 m / 1 ms, 300 km/h, modes up to 150 Hz (the
    default cutoff): the filtered statistics within the reduced method's tolerances."""
    d = line(n_spans=5, element_length_m=1.0, time_step_s=0.001)
    direct = make_simulation(parse_model_config(d, "short.yaml"), speed_kmh=300.0, end="window")
    d["numerics"] = {"method": "modal"}
    modal = make_simulation(parse_model_config(d, "short.yaml"), speed_kmh=300.0, end="window")
    assert modal.catenary.cutoff_hz == 150.0 and modal.catenary.basis.n_modes < modal.model.n_free
    run(direct), run(modal)
    sd, sm = direct.statistics()[0], modal.statistics()[0]
    assert sm.fm_n == pytest.approx(sd.fm_n, rel=0.005)
    assert sm.sigma_n == pytest.approx(sd.sigma_n, rel=0.03)
    assert sm.max_n == pytest.approx(sd.max_n, rel=0.05)
    # (the minimum of this short line is ~3 N, where a relative tolerance means nothing: 5 % of Fm instead)
    assert sm.min_n == pytest.approx(sd.min_n, abs=0.05 * sd.fm_n)
    assert sm.max_support_uplift_m == pytest.approx(sd.max_support_uplift_m, rel=0.05)
    assert modal.active_set_failures == 0


def test_modal_simulation_interface_reset_and_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CATENARY_MODAL_CACHE", str(tmp_path))
    cfg = parse_model_config(line(n_spans=3, numerics={"method": "modal", "modal_cutoff_hz": 50.0}), "short.yaml")
    sim = make_simulation(cfg, speed_kmh=250.0)
    assert list(tmp_path.glob("modal-*.npz"))  # stored ...
    again = make_simulation(cfg, speed_kmh=250.0)
    np.testing.assert_array_equal(again.catenary.basis.phi, sim.catenary.basis.phi)  # ... and read back
    first = run(sim, 400)["force"].copy()
    profile = sim.wire_profile()
    assert profile.contact_z_m.shape == sim.model.x.shape
    assert sim.position_m[0] == pytest.approx(400 * sim.dt * 250.0 / 3.6)
    sim.reset()
    np.testing.assert_array_equal(run(sim, 400)["force"], first)
    with pytest.raises(ValueError, match="continuous"):
        make_simulation(cfg, continuous=True)


def test_computing_a_basis_is_logged_and_reading_it_back_is_not(short_model, tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("CATENARY_MODAL_CACHE", str(tmp_path))
    _, model = short_model
    with caplog.at_level(logging.INFO, logger="catenary_ros.core"):
        basis = modal_basis(model, 45.0)
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2, messages
    assert messages[0].startswith(f"computing the modal basis up to 45 Hz of {model.n_free} unknowns")
    assert str(basis_cache_path(model, 45.0)) in messages[0] and basis_cache_path(model, 45.0).is_file()
    assert messages[1].startswith(f"modal basis: {basis.n_modes} modes up to 45 Hz in ")
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="catenary_ros.core"):
        modal_basis(model, 45.0)
    assert caplog.records == []
    monkeypatch.setenv("CATENARY_MODAL_CACHE", "off")
    with caplog.at_level(logging.INFO, logger="catenary_ros.core"):
        modal_basis(model, 45.0)
    assert "the cache is off" in caplog.records[0].getMessage()


def test_modal_passes_reuse_the_simulation_and_give_the_same_rows():
    from test_core_analyses import assert_passes_reuse_their_simulation
    cfg = parse_model_config(line(numerics={"method": "modal", "modal_cutoff_hz": 60.0}), "modal.yaml")
    assert_passes_reuse_their_simulation(cfg, [300.0, 200.0, 330.0])


@pytest.mark.parametrize("numerics, key, message", [
    ({"method": "reduced"}, "numerics.method", "must be one of direct, modal"),
    ({"method": "modal", "modal_cutoff_hz": -5}, "numerics.modal_cutoff_hz", "must be >"),
    ({"method": "modal", "modal_cutoff_hz": 15.0}, "numerics.modal_cutoff_hz", "above the 20 Hz"),
    ({"method": "modal", "modal_cutof_hz": 80.0}, "numerics.modal_cutof_hz", "unknown key"),
])
def test_bad_numerics_name_the_key(numerics, key, message):
    with pytest.raises(ConfigError) as err:
        parse_model_config(line(numerics=numerics), "bad.yaml")
    assert f"bad.yaml: {key}: " in str(err.value) and message in str(err.value)


def test_modal_needs_newmark():
    d = line(numerics={"method": "modal"})
    d["simulation"]["integrator"] = {"scheme": "hht"}
    with pytest.raises(ConfigError, match="bad.yaml: numerics.method: .*newmark"):
        parse_model_config(d, "bad.yaml")


def test_default_is_direct():
    cfg = parse_model_config(line(), "ok.yaml")
    assert cfg.numerics.method == "direct"
    assert isinstance(make_simulation(cfg).catenary, DirectCatenary)


def test_a_cutoff_that_misses_the_waves_ahead_of_the_pantograph_warns():
    # Doppler: a wave of frequency f running ahead at phase speed c(f) is met at f (1 - v / c(f)). Without bending
    # stiffness c is sqrt(T/m) at every frequency, so that is the closed form; with it c grows with f.
    string = WireConfig(mass_per_length_kg_m=1.33, tension_n=20000.0, bending_stiffness_n_m2=0.0)
    beam = WireConfig(mass_per_length_kg_m=1.33, tension_n=20000.0, bending_stiffness_n_m2=322.2)
    assert string.phase_speed_mps(150.0) == pytest.approx(string.wave_speed_mps, rel=1e-12)
    assert beam.wave_speed_mps < beam.phase_speed_mps(30.0) < beam.phase_speed_mps(150.0)
    d = line(numerics={"method": "modal", "modal_cutoff_hz": 100.0})
    d["contact_wire"]["bending_stiffness_n_m2"] = 0.0
    no_ei = parse_model_config(d, "string.yaml")
    assert no_ei.modal_frame_cutoff_hz(300.0) == pytest.approx(100.0 * (1.0 - 300.0 / 3.6 / string.wave_speed_mps))

    def modal_warnings(cfg, speed):
        return [w for w in cfg.validate_speed(speed) if w.startswith("numerics.modal_cutoff_hz")]

    seed = parse_model_config(copy.deepcopy(SEED), "seed.yaml")
    at_100 = seed.with_numerics(method="modal", modal_cutoff_hz=100.0)
    # held up to 61, 51, 41, 31 Hz at 200-350 km/h; the seed line's passes agreed from 50 Hz (README)
    assert [bool(modal_warnings(at_100, v)) for v in (200.0, 250.0, 300.0, 350.0)] == [False, False, True, True]
    assert "100 Hz" in modal_warnings(at_100, 300.0)[0] and "41 Hz" in modal_warnings(at_100, 300.0)[0]
    assert not any(modal_warnings(seed.with_numerics(method="modal"), v) for v in (200.0, 300.0, 350.0))
    assert not modal_warnings(seed.with_numerics(modal_cutoff_hz=30.0), 350.0)  # the direct method has no cutoff
    # the config's own speed is checked when the file is read
    d = copy.deepcopy(SEED)
    d["numerics"] = {"method": "modal", "modal_cutoff_hz": 60.0}
    assert any(w.startswith("numerics.modal_cutoff_hz: 60 Hz") for w in parse_model_config(d, "m.yaml").warnings)
