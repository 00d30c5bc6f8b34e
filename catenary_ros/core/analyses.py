"""The seed's analyses on top of the model: static deflection under a point
load, the stiffness (elasticity) of the contact wire along a span, the
response to a constant moving load, the wave-speed relation of a tensioned
beam (eqs. 1-2), and batch runs of the coupled simulation at several speeds.

Static analyses use the catenary's stiffness matrix K about its gravity
equilibrium (the same K the time stepper uses) with the droppers
tension-only: a dropper whose total force (static preload + elastic change)
would be compressive is taken out and its preload released, and the solve is
repeated until the set of slack droppers no longer changes.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu, spsolve

from .beam import tensioned_beam_wave_number, tensioned_beam_wave_speed
from .catenary import CatenaryModel
from .config import ModelConfig
from .droppers import DropperForceStatistics
from .guard import StateGuard
from .simulation import Simulation, make_simulation

#: stiffnesses this close are one extreme (a span's mirror points differ only by rounding)
TIE_TOLERANCE = 1e-9
#: a slack-set iteration that has not settled after this many solves is reported, not looped on
MAX_SLACK_ITERATIONS = 50

#: keys of one batch-run result, in output order
RESULT_KEYS = ("speed_kmh", "pantograph", "fm_n", "sigma_n", "stat_max_n", "stat_min_n", "max_n", "min_n",
               "max_support_uplift_m", "contact_loss_pct", "uplift_mean_m", "uplift_sigma_m",
               "n_samples", "steps", "wall_s")


# --------------------------------------------------------------------------
# Static deflection
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class StaticDeflection:
    """Static displacement (from the gravity equilibrium) under an upward point
    load on the contact wire."""
    load_x_m: float
    force_n: float
    x_m: np.ndarray                 # node positions
    messenger_w_m: np.ndarray       # messenger displacement at every node, upward
    contact_w_m: np.ndarray         # contact-wire displacement at every node, upward
    uplift_at_load_m: float         # contact-wire displacement under the load
    dropper_force_n: np.ndarray     # total dropper forces (0 where slack)
    slack_dropper_x_m: np.ndarray   # positions of the droppers that went slack
    iterations: int                 # solves needed until the slack set settled


class StaticSolver:
    """K of one catenary, factorised once, for many point-load solves."""

    def __init__(self, cfg: ModelConfig, model: CatenaryModel | None = None):
        self.model = model or CatenaryModel(cfg)
        m = self.model
        self.slack_enabled = cfg.droppers.slack_in_compression
        self._k = m.K.tocsc()
        self._lu = splu(self._k)
        self._md, self._cd = m.dropper_messenger_dof, m.dropper_contact_dof
        self._kd = m.static.dropper_stiffness_n_m
        self._t0 = m.static.dropper_tension_n

    def _solve(self, load: np.ndarray, slack: np.ndarray) -> np.ndarray:
        if not slack.any():
            return self._lu.solve(load)
        # A slack dropper carries nothing: remove its spring from K and its
        # preload from the wires (push the messenger up, the contact wire down).
        j = np.flatnonzero(slack)
        n = self._k.shape[0]
        rows = np.concatenate([np.arange(len(j)), np.arange(len(j))])
        d = sp.csr_matrix((np.concatenate([np.ones(len(j)), -np.ones(len(j))]),
                           (rows, np.concatenate([self._md[j], self._cd[j]]))), shape=(len(j), n))
        k_mod = (self._k - d.T @ sp.diags(self._kd[j]) @ d).tocsc()
        return spsolve(k_mod, load + d.T @ self._t0[j])

    def solve(self, x: float, force_n: float) -> StaticDeflection:
        m = self.model
        if not (0.0 <= x <= m.cfg.line.length_m):
            raise ValueError(f"load position {x:g} m is outside the line (0 to {m.cfg.line.length_m:g} m)")
        load = m.contact_load_vector(x, force_n)
        slack = np.zeros(len(self._kd), dtype=bool)
        for iteration in range(1, MAX_SLACK_ITERATIONS + 1):
            u = self._solve(load, slack)
            # total force a dropper would carry if taut (also for the slack ones: re-tension test)
            force = self._t0 + self._kd * (u[self._md] - u[self._cd])
            new_slack = force < 0.0 if self.slack_enabled else slack
            if np.array_equal(new_slack, slack):
                break
            slack = new_slack
        else:
            raise RuntimeError(f"slack droppers did not settle after {MAX_SLACK_ITERATIONS} solves "
                               f"(load {force_n:g} N at {x:g} m)")
        messenger, contact = m.node_displacements(u)
        e = m.element_of(x)
        dofs = m.contact_dofs(e)
        n = m.shape_at(e, x)
        ok = dofs >= 0
        return StaticDeflection(
            load_x_m=float(x), force_n=float(force_n), x_m=m.x.copy(), messenger_w_m=messenger, contact_w_m=contact,
            uplift_at_load_m=float(n[ok] @ u[dofs[ok]]), dropper_force_n=np.where(slack, 0.0, force),
            slack_dropper_x_m=m.dropper_x[slack], iterations=iteration)


def static_deflection(cfg: ModelConfig, x: float, force_n: float,
                      solver: StaticSolver | None = None) -> StaticDeflection:
    """Static displacement of the catenary under an upward point force
    ``force_n`` on the contact wire at ``x`` (tension-only droppers)."""
    return (solver or StaticSolver(cfg)).solve(x, force_n)


# --------------------------------------------------------------------------
# Stiffness along a span
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SpanStiffness:
    span_index: int                 # 0-based
    force_n: float                  # probe force
    x_m: np.ndarray                 # probe positions along the line
    position_in_span_m: np.ndarray
    uplift_m: np.ndarray
    stiffness_n_m: np.ndarray       # force / uplift
    elasticity_mm_n: np.ndarray     # uplift / force, mm per N
    slack_droppers: np.ndarray      # number of slack droppers at each probe

    @property
    def uniformity(self) -> float:
        """U = (e_max - e_min) / (e_max + e_min) of the elasticity (0 = uniform)."""
        e = self.elasticity_mm_n
        return float((e.max() - e.min()) / (e.max() + e.min()))

    def _first_position(self, mask: np.ndarray) -> float:
        return float(self.position_in_span_m[np.flatnonzero(mask)[0]])

    def summary(self) -> dict:
        """Extremes and where they are; of positions tied within rounding (a span's symmetric pairs) the first."""
        k, e = self.stiffness_n_m, self.elasticity_mm_n
        return {"span_index": self.span_index, "force_n": self.force_n,
                "x0_m": float(self.x_m[0]), "x1_m": float(self.x_m[-1]), "n_points": int(len(self.x_m)),
                "stiffness_min_n_m": float(k.min()), "stiffness_max_n_m": float(k.max()),
                "stiffness_min_at_m": self._first_position(k <= k.min() * (1.0 + TIE_TOLERANCE)),
                "stiffness_max_at_m": self._first_position(k >= k.max() * (1.0 - TIE_TOLERANCE)),
                "elasticity_min_mm_n": float(e.min()), "elasticity_max_mm_n": float(e.max()),
                "elasticity_mean_mm_n": float(e.mean()), "uniformity": self.uniformity}


def stiffness_along_span(cfg: ModelConfig, span_index: int | None = None, n_points: int | None = None,
                         force_n: float | None = None, solver: StaticSolver | None = None) -> SpanStiffness:
    """Static stiffness of the contact wire (force / uplift under a point
    load) along one span. ``span_index`` is 0-based (default: the middle span
    (n_spans - 1) // 2); ``n_points`` evenly spaced probes including both
    supports (default: every mesh node of the span); ``force_n`` defaults to
    the config's ``analysis.stiffness_probe_force_n``."""
    line = cfg.line
    if span_index is None:
        span_index = (line.n_spans - 1) // 2
    if not (0 <= span_index < line.n_spans):
        raise ValueError(f"span index {span_index} is not within 0..{line.n_spans - 1}")
    force = float(cfg.analysis.stiffness_probe_force_n if force_n is None else force_n)
    if not force > 0.0:
        raise ValueError(f"probe force must be > 0 N, got {force:g}")
    solver = solver or StaticSolver(cfg)
    x0 = span_index * line.span_length_m
    if n_points is None:
        m = solver.model
        x = m.x[(m.x >= x0 - 1e-9) & (m.x <= x0 + line.span_length_m + 1e-9)]
    else:
        if n_points < 2:
            raise ValueError(f"n_points must be >= 2, got {n_points}")
        x = x0 + np.linspace(0.0, line.span_length_m, n_points)
    results = [solver.solve(float(xi), force) for xi in x]
    uplift = np.array([r.uplift_at_load_m for r in results])
    with np.errstate(divide="ignore"):  # at a fixed line end the uplift is 0: infinite stiffness
        stiffness = force / uplift
    return SpanStiffness(span_index=span_index, force_n=force, x_m=np.asarray(x, dtype=float),
                         position_in_span_m=np.asarray(x, dtype=float) - x0, uplift_m=uplift,
                         stiffness_n_m=stiffness, elasticity_mm_n=1000.0 * uplift / force,
                         slack_droppers=np.array([len(r.slack_dropper_x_m) for r in results]))


# --------------------------------------------------------------------------
# Constant moving load
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class MovingLoadResponse:
    speed_kmh: float
    force_n: float
    time_s: np.ndarray
    x_m: np.ndarray                 # load position
    uplift_m: np.ndarray            # contact-wire displacement under the load
    support_x_m: np.ndarray         # the support nearest the load
    support_uplift_m: np.ndarray    # contact-wire displacement at that support


def moving_load_response(cfg: ModelConfig, speed_kmh: float, force_n: float, *,
                         time_step_s: float | None = None) -> MovingLoadResponse:
    """Contact-wire response to a constant upward force moving at train speed
    over the whole line (the pantographs replaced by the force)."""
    sim = make_simulation(cfg, speed_kmh=speed_kmh, time_step_s=time_step_s, end="line", prescribed_force_n=force_n)
    while not sim.finished:
        sim.step()
    h = sim.history(0)
    return MovingLoadResponse(speed_kmh=float(speed_kmh), force_n=float(force_n), time_s=h["time"], x_m=h["x"],
                              uplift_m=h["uplift"], support_x_m=h["support_x"],
                              support_uplift_m=h["support_uplift"])


# --------------------------------------------------------------------------
# Wave speed (seed eqs. 1-2)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class WaveSpeedTable:
    frequency_hz: np.ndarray
    string_speed_mps: np.ndarray    # sqrt(T/m), the same at every frequency
    beam_speed_mps: np.ndarray      # tensioned beam, eq. 2
    string_wave_number_1_m: np.ndarray
    beam_wave_number_1_m: np.ndarray  # eq. 1

    def rows(self) -> list[dict]:
        return [{"frequency_hz": float(f), "string_speed_mps": float(cs), "beam_speed_mps": float(cb),
                 "beam_to_string": float(cb / cs), "string_wave_number_1_m": float(ks),
                 "beam_wave_number_1_m": float(kb)}
                for f, cs, cb, ks, kb in zip(self.frequency_hz, self.string_speed_mps, self.beam_speed_mps,
                                             self.string_wave_number_1_m, self.beam_wave_number_1_m)]


def wave_speed_relation(tension_n: float, ei_n_m2: float, mass_per_length_kg_m: float,
                        frequencies_hz: Iterable[float]) -> WaveSpeedTable:
    """Phase speed and wave number of a tensioned string and of a tensioned
    beam against frequency (the seed's eqs. 1-2, Fig. 5)."""
    if not (tension_n > 0 and mass_per_length_kg_m > 0 and ei_n_m2 >= 0):
        raise ValueError("need tension > 0, mass per length > 0 and EI >= 0")
    f = np.asarray(list(frequencies_hz), dtype=float)
    if np.any(f < 0):
        raise ValueError("frequencies must be >= 0 Hz")
    omega = 2.0 * math.pi * f
    string = tensioned_beam_wave_speed(tension_n, 0.0, mass_per_length_kg_m, omega)
    return WaveSpeedTable(
        frequency_hz=f, string_speed_mps=np.broadcast_to(string, f.shape).astype(float),
        beam_speed_mps=tensioned_beam_wave_speed(tension_n, ei_n_m2, mass_per_length_kg_m, omega),
        string_wave_number_1_m=tensioned_beam_wave_number(tension_n, 0.0, mass_per_length_kg_m, omega),
        beam_wave_number_1_m=tensioned_beam_wave_number(tension_n, ei_n_m2, mass_per_length_kg_m, omega))


# --------------------------------------------------------------------------
# Coupled runs at several speeds
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeedRun:
    speed_kmh: float
    rows: list                      # one result dict per pantograph (RESULT_KEYS)
    histories: dict                 # pantograph name -> Simulation.history() arrays
    window_m: tuple
    support_x_m: tuple
    warnings: tuple
    droppers: tuple = ()            # per dropper in the window (analysis.dropper_statistics; droppers.py rows)
    roof: tuple = ()                # per pantograph with a base_motion: its z_b over the window (roof_rows())


class PassRunner:
    """Runs passes (``run``), keeping the last pass's Simulation for the next pass of the same model, mesh and
    step: the next speed is set_speed() + reset() on it instead of a new Simulation. What is kept belongs to
    the model, not to the speed (the assembled matrices and their factor, the contact elements and slack sets
    built so far, a modal basis), and reset() returns every state to t = 0, so a pass gives the same rows,
    bit for bit, as on a new Simulation (test_core_analyses.py); a sweep saves the construction (0.06-0.3 s
    a pass) and the contact elements' solves. Only one Simulation is kept, so memory stays that of one pass."""

    def __init__(self):
        self._key: tuple | None = None
        self._sim: Simulation | None = None

    def simulation(self, cfg: ModelConfig, speed_kmh: float, time_step_s: float | None = None,
                   element_length_m: float | None = None) -> Simulation:
        """A Simulation of ``cfg`` at t = 0 and ``speed_kmh`` (the kept one when it is of the same model)."""
        key = (cfg, time_step_s, element_length_m)
        if self._sim is not None and key == self._key:
            self._sim.set_speed(speed_kmh)
            self._sim.reset()
        else:
            self._sim = None  # (the old one's memory is free before the new one is built)
            self._sim = make_simulation(cfg, speed_kmh=speed_kmh, time_step_s=time_step_s, end="window",
                                   element_length_m=element_length_m)
            self._key = key
        return self._sim

    def run(self, cfg: ModelConfig, speed_kmh: float, *, time_step_s: float | None = None,
            element_length_m: float | None = None) -> SpeedRun:
        """One coupled pass at ``speed_kmh`` until every pantograph has passed the
        analysed window; EN 50318 statistics per pantograph."""
        warnings = tuple(cfg.validate_speed(speed_kmh))
        start = time.perf_counter()
        sim = self.simulation(cfg, speed_kmh, time_step_s, element_length_m)
        guard = StateGuard(cfg.guard)
        droppers = None
        if cfg.analysis.dropper_statistics:
            droppers = DropperForceStatistics(sim.model.dropper_x, sim.window_m,
                                              static_n=sim.model.static.dropper_tension_n)
        catenary = sim.catenary
        breach = None
        while breach is None and not sim.finished:
            breach = guard.check(sim.step())
            if droppers is not None:
                droppers.add(sim.dropper_forces(), catenary.slack_set)
        wall = time.perf_counter() - start
        if breach is not None:       # an impossible state: the pass has no statistics, only what went wrong
            rows = [{**dict.fromkeys(RESULT_KEYS), "speed_kmh": float(speed_kmh), "pantograph": name,
                     "steps": int(sim.step_index), "wall_s": wall, "error": f"state guard: {breach}"}
                    for name in sim.pantograph_names]
            return SpeedRun(speed_kmh=float(speed_kmh), rows=rows, histories={}, window_m=tuple(sim.window_m),
                            support_x_m=tuple(cfg.line.support_positions_m), warnings=warnings)
        rows, histories = [], {}
        for k, (name, stats) in enumerate(zip(sim.pantograph_names, sim.statistics())):
            if stats is None:
                raise ValueError(f"pantograph {name!r} has too few samples in the analysed window "
                                 f"{sim.window_m[0]:g}-{sim.window_m[1]:g} m at {speed_kmh:g} km/h")
            row = {"speed_kmh": float(speed_kmh), "pantograph": name, **stats.to_dict(),
                   "steps": int(sim.step_index), "wall_s": wall}
            rows.append({key: row[key] for key in RESULT_KEYS})
            histories[name] = sim.history(k)
        return SpeedRun(speed_kmh=float(speed_kmh), rows=rows, histories=histories, window_m=tuple(sim.window_m),
                        support_x_m=tuple(cfg.line.support_positions_m), warnings=warnings,
                        droppers=tuple(droppers.rows()) if droppers is not None else (),
                        roof=tuple(roof_rows(cfg, histories, speed_kmh, sim.window_m)))


def roof_rows(cfg: ModelConfig, histories: dict, speed_kmh: float, window_m) -> list[dict]:
    """Per pantograph with a prescribed base_motion: {"pantograph", "motion", "rms_m", "peak_m", "n_samples"} of
    its z_b over the pass's samples in ``window_m`` (none without one)."""
    if not any(p.base_motion is not None for p in cfg.pantographs):
        return []
    from .line_features import describe_base_motion, prescribed_roof_motion, roof_summary
    motions = {p.name: p.base_motion for p in cfg.pantographs}
    return [{"pantograph": name, "motion": describe_base_motion(motions[name]), **roof_summary(z, x, window_m)}
            for name, (x, z) in prescribed_roof_motion(cfg, histories, speed_kmh).items()]


def run_speed(cfg: ModelConfig, speed_kmh: float, *, time_step_s: float | None = None,
              element_length_m: float | None = None) -> SpeedRun:
    """One coupled pass at ``speed_kmh`` on a new Simulation (PassRunner.run)."""
    return PassRunner().run(cfg, speed_kmh, time_step_s=time_step_s, element_length_m=element_length_m)


def run_speeds(cfg: ModelConfig, speeds_kmh: Sequence[float], *, time_step_s: float | None = None,
               element_length_m: float | None = None) -> list[dict]:
    """Result dicts (RESULT_KEYS) per pantograph and speed, speeds in the given order (one PassRunner)."""
    runner = PassRunner()
    return [row for v in speeds_kmh
            for row in runner.run(cfg, v, time_step_s=time_step_s, element_length_m=element_length_m).rows]
