"""Core (ROS-free) benchmarks: the cost of one coupled time step next
to its LAPACK lower bound, and the batch real-time factor of a full pass.

1. Step cost, on the seed line at 300 km/h, for element lengths 1, 0.5 and
   0.25 m at the config's time step: microseconds of CPU per Simulation.step()
   (catenary + pantograph + contact + slack droppers + bookkeeping, the
   StepResult included) in continuous mode once it is in its steady state
   (warmed up past the first span recycling: every contact element and slack
   set of the span cycle already built, as in a long live run). Next to it the
   bound: one bare ``scipy.linalg.lapack.dpbtrs`` of the same factored
   effective matrix, and the ratio of the two. Step blocks and bare-solve
   blocks are interleaved; the ratio is the median over adjacent pairs, so
   machine load (this is a shared VM: process_time also counts time the
   vCPU is held up) moves both sides of each pair alike. CPU time
   (time.process_time), not wall time; step_us and lapack_bound_us are medians.
2. Batch real-time factor: simulated seconds per CPU second of a full pass of
   the seed line at 300 km/h (end='line'), construction included, at the
   config's default settings and at element 1.0 m / dt 2 ms (converged, see
   the README's convergence study) when those differ. One core. A pass at
   1 m / 2 ms is ~0.6 s of CPU, so one slow second of the host moves it by a
   third: the full run makes three passes (each on a new Simulation) and
   reports the median one, with every pass's factor in ``passes_rtf``.
3. The reduced (modal) method (catenary_ros/core/modal.py, ``numerics:
   {method: modal}``) at its converged settings (modes up to 150 Hz, the
   default 0.5 m / 1 ms): ``reduced_step_us`` (median CPU us per step over
   blocks of a single pass, spans 2-8, each block next to a block of direct
   steps of the same run and a bare dpbtrs block: ``reduced_to_direct`` and
   ``reduced_step_ratio`` are medians over those adjacent triples) and
   ``batch_rtf_reduced`` (a full pass at 300 km/h, construction included, the
   modal basis read from its on-disk cache; ``batch_rtf_reduced_stepping``
   without the construction). Beside it, ``dropper_product_us``: the bare
   product of the modes with every dropper that each reduced step makes for
   the slack test (nd x modes, one BLAS dgemv), the floor of a reduced step at
   this mode count; ``rtf_bound_from_dropper_product`` = dt / that floor, the
   real-time factor no implementation of this step could exceed even if
   everything else in it were free. A cold cache costs the eigen-solve once
   (``reduced_basis_compute_s``); --quick skips the reduced stage when the
   basis is not cached yet.

    python -m bench.bench_core [--quick] [--out FILE]     (default: bench-results/results_core.json)

Prints a table and writes JSON (``run()`` returns the same dict for bench/run.py).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from scipy.linalg.lapack import dpbtrs

from bench._common import SEED, add_output_argument, machine, write_json
from catenary_ros.core import modal
from catenary_ros.core.config import load_model_config
from catenary_ros.core.simulation import Simulation, make_simulation

SPEED_KMH = 300.0
CONVERGED = {"element_length_m": 1.0, "time_step_s": 0.002}


def cpu_per_call(fn, calls: int) -> float:
    """CPU seconds per call of fn() over `calls` calls."""
    t = time.process_time()
    for _ in range(calls):
        fn()
    return (time.process_time() - t) / calls


def bare_solve(sim: Simulation):
    """The bound: one bare dpbtrs of ``sim``'s factored effective matrix, on a fixed right-hand side (a callable)."""
    rhs = np.random.default_rng(0).standard_normal(sim.model.n_free) * 1e-3
    return lambda: dpbtrs(sim.catenary._factor, rhs)


def steady_simulation(element_length_m: float, time_step_s: float, speed_kmh: float = SPEED_KMH,
                      fast: bool = True) -> Simulation:
    """The seed line in continuous mode, stepped one span past its first recycling: every contact element and
    slack set of the span cycle built, as in a long live run."""
    cfg = load_model_config(SEED).with_overrides(element_length_m=element_length_m, time_step_s=time_step_s)
    sim = make_simulation(cfg, speed_kmh=speed_kmh, continuous=True, fast=fast)
    line = cfg.line
    warm_until = (line.n_spans // 2 + 2) * line.span_length_m
    while sim.position_m.max() < warm_until:
        sim.step()
    return sim


def step_cost(element_length_m: float, time_step_s: float, speed_kmh: float = SPEED_KMH,
              blocks: int = 7, steps_per_block: int = 300, fast: bool = True) -> dict:
    """Median CPU time per step (continuous mode, steady state) and per bare dpbtrs."""
    sim = steady_simulation(element_length_m, time_step_s, speed_kmh, fast)
    solve = bare_solve(sim)
    step_t, solve_t = [], []
    for _ in range(blocks):
        step_t.append(cpu_per_call(sim.step, steps_per_block))
        solve_t.append(cpu_per_call(solve, steps_per_block))
    step_us, solve_us = 1e6 * float(np.median(step_t)), 1e6 * float(np.median(solve_t))
    ratio = float(np.median(np.array(step_t) / np.array(solve_t)))
    return {"element_length_m": element_length_m, "time_step_s": time_step_s, "unknowns": sim.model.n_free,
            "step_us": step_us, "lapack_bound_us": solve_us, "ratio": ratio,
            "active_set_failures": sim.active_set_failures}


def timed_pass(cfg, speed_kmh: float) -> tuple[Simulation, dict]:
    """One full pass (construction included) on a new Simulation: its CPU and wall times and real-time factors."""
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    sim = make_simulation(cfg, speed_kmh=speed_kmh, end="line")
    setup = time.process_time() - t_cpu
    steps = 0
    while not sim.finished:
        sim.step()
        steps += 1
    cpu = time.process_time() - t_cpu
    wall = time.perf_counter() - t_wall
    return sim, {"speed_kmh": speed_kmh, "element_length_m": cfg.simulation.element_length_m,
                 "time_step_s": sim.dt, "unknowns": sim.model.n_free, "steps": steps, "simulated_s": sim.time_s,
                 "setup_cpu_s": setup, "cpu_s": cpu, "wall_s": wall, "batch_rtf": sim.time_s / cpu,
                 "batch_rtf_stepping": sim.time_s / (cpu - setup), "step_us_first_pass": 1e6 * (cpu - setup) / steps}


def batch_rtf(speed_kmh: float = SPEED_KMH, **overrides) -> dict:
    """timed_pass() of the seed line (simulated seconds per CPU second), with `overrides` of its settings."""
    cfg = load_model_config(SEED)
    return timed_pass(cfg.with_overrides(**overrides) if overrides else cfg, speed_kmh)[1]


def _modal_cfg():
    return load_model_config(SEED).with_numerics(method="modal")


def reduced_basis(quick: bool) -> dict | None:
    """Make sure the modal basis is cached (its eigen-solve timed if it was not); None: not cached and quick."""
    cfg = _modal_cfg()
    model = modal.CatenaryModel(cfg)
    path = modal.basis_cache_path(model, cfg.numerics.modal_cutoff_hz)
    cached = path is not None and path.is_file()
    if not cached and quick:
        return None
    t = time.process_time()
    basis = modal.modal_basis(model, cfg.numerics.modal_cutoff_hz)
    return {"cutoff_hz": cfg.numerics.modal_cutoff_hz, "n_modes": basis.n_modes, "unknowns": model.n_free,
            "was_cached": cached, "reduced_basis_compute_s": None if cached else time.process_time() - t,
            "cache": str(path)}


def reduced_step_cost(blocks: int = 7, steps_per_block: int = 300, speed_kmh: float = SPEED_KMH) -> dict:
    """Median CPU us per modal step, per direct step and per bare dpbtrs, blocks interleaved (one pass each)."""
    direct = make_simulation(load_model_config(SEED), speed_kmh=speed_kmh, end="line")
    reduced = make_simulation(_modal_cfg(), speed_kmh=speed_kmh, end="line")
    span = direct.cfg.line.span_length_m
    for sim in (direct, reduced):
        while sim.position_m.max() < 2 * span:
            sim.step()
    solve = bare_solve(direct)
    red_t, dir_t, solve_t, prod_t = [], [], [], []
    for _ in range(blocks):
        if reduced.position_m.max() > 8 * span - steps_per_block * reduced.dt * reduced.speed_mps:
            break
        red_t.append(cpu_per_call(reduced.step, steps_per_block))
        dir_t.append(cpu_per_call(direct.step, steps_per_block))
        solve_t.append(cpu_per_call(solve, steps_per_block))
        # the reduced step's floor: its one product of the modes with every dropper (the slack test), bare
        prod_t.append(cpu_per_call(lambda: reduced.catenary._D.dot(reduced.catenary._q), steps_per_block))
    red, dirs, sol, prod = np.array(red_t), np.array(dir_t), np.array(solve_t), np.array(prod_t)
    product_us = 1e6 * float(np.median(prod))
    return {"reduced_step_us": 1e6 * float(np.median(red)), "direct_step_us": 1e6 * float(np.median(dirs)),
            "lapack_bound_us": 1e6 * float(np.median(sol)),
            "dropper_product_us": product_us, "dropper_product_shape": list(reduced.catenary._D.shape),
            "rtf_bound_from_dropper_product": 1e6 * reduced.dt / product_us,
            "reduced_to_direct": float(np.median(red / dirs)), "reduced_step_ratio": float(np.median(red / sol)),
            "blocks": len(red), "n_modes": reduced.basis.n_modes, "cutoff_hz": reduced.cutoff_hz,
            "active_set_failures": reduced.active_set_failures}


def median_pass(run_pass, passes: int) -> dict:
    """The pass of median CPU time of `passes` calls of run_pass(), with every pass's factor in passes_rtf."""
    runs = sorted((run_pass() for _ in range(passes)), key=lambda r: r["cpu_s"])
    return {**runs[len(runs) // 2], "passes_rtf": [r["batch_rtf"] for r in runs]}


def batch_rtf_reduced(speed_kmh: float = SPEED_KMH) -> dict:
    """batch_rtf() of the modal method (basis from the cache)."""
    sim, result = timed_pass(_modal_cfg(), speed_kmh)
    return {**result, "method": "modal", "cutoff_hz": sim.catenary.cutoff_hz, "n_modes": sim.catenary.basis.n_modes}


def run(quick: bool = False) -> dict:
    cfg = load_model_config(SEED)
    dt, default_h = cfg.simulation.time_step_s, cfg.simulation.element_length_m
    # quick: the default mesh only (its 1 m row is the converged one below, at 2 ms), to stay within a minute
    lengths = (default_h,) if quick else (1.0, 0.5, 0.25)
    steps = [step_cost(h, dt, blocks=3 if quick else 7) for h in lengths]
    default = next((s for s in steps if s["element_length_m"] == default_h), None) or \
        step_cost(default_h, dt, blocks=3 if quick else 7)
    passes = 1 if quick else 3
    batch = median_pass(batch_rtf, passes)
    result = {"machine": machine(), "step_cost": steps,
              "step_us": default["step_us"], "lapack_bound_us": default["lapack_bound_us"],
              "step_ratio": default["ratio"], "batch": batch, "batch_rtf": batch["batch_rtf"]}
    if (default_h, dt) != (CONVERGED["element_length_m"], CONVERGED["time_step_s"]):
        result["batch_converged"] = median_pass(lambda: batch_rtf(**CONVERGED), passes)
        result["step_cost_converged"] = step_cost(blocks=3 if quick else 7, **CONVERGED)
    basis = reduced_basis(quick)
    result["reduced_basis"] = basis
    if basis is not None:
        steps_r = reduced_step_cost(blocks=3 if quick else 7)
        batch_r = batch_rtf_reduced()
        # the direct pass again, right after the reduced one: the two RTFs side by side under the same load
        # (quick: the direct pass above, seconds before)
        direct_again = batch if quick else batch_rtf()
        result.update(reduced_step_cost=steps_r, batch_reduced=batch_r, batch_direct_beside_reduced=direct_again,
                      reduced_step_us=steps_r["reduced_step_us"], reduced_to_direct=steps_r["reduced_to_direct"],
                      reduced_step_ratio=steps_r["reduced_step_ratio"], batch_rtf_reduced=batch_r["batch_rtf"],
                      batch_rtf_reduced_stepping=batch_r["batch_rtf_stepping"],
                      reduced_basis_compute_s=basis["reduced_basis_compute_s"])
    return result


def _passes(batch: dict) -> str:
    rtfs = batch.get("passes_rtf", ())
    return f'; median of {len(rtfs)} passes: {", ".join(f"{v:.1f}" for v in rtfs)}' if len(rtfs) > 1 else ''


def print_table(result: dict) -> None:
    rows = list(result["step_cost"])
    if "step_cost_converged" in result:
        rows.append(result["step_cost_converged"])
    print(f'{"element m":>9} {"dt ms":>6} {"unknowns":>8} {"step us":>8} {"dpbtrs us":>9} {"ratio":>6}')
    for s in rows:
        print(f'{s["element_length_m"]:>9g} {1e3 * s["time_step_s"]:>6g} {s["unknowns"]:>8d} '
              f'{s["step_us"]:>8.1f} {s["lapack_bound_us"]:>9.1f} {s["ratio"]:>6.2f}')
    for key in ("batch", "batch_converged"):
        if key in result:
            b = result[key]
            print(f'batch, full pass at {b["speed_kmh"]:g} km/h, element {b["element_length_m"]:g} m, '
                  f'dt {1e3 * b["time_step_s"]:g} ms: real-time factor {b["batch_rtf"]:.1f} '
                  f'({b["simulated_s"]:.2f} s simulated in {b["cpu_s"]:.2f} s CPU, setup {b["setup_cpu_s"]:.2f} s; '
                  f'{b["step_us_first_pass"]:.0f} us per step on the first pass){_passes(b)}')
    if result.get("batch_reduced"):
        r, b, d = result["reduced_step_cost"], result["batch_reduced"], result["batch_direct_beside_reduced"]
        print(f'reduced (modal, {b["n_modes"]} modes <= {b["cutoff_hz"]:g} Hz, 0.5 m, 1 ms): '
              f'step {r["reduced_step_us"]:.1f} us '
              f'beside direct {r["direct_step_us"]:.1f} us (ratio {r["reduced_to_direct"]:.2f}) and dpbtrs '
              f'{r["lapack_bound_us"]:.1f} us (ratio {r["reduced_step_ratio"]:.2f}); its dropper product alone '
              f'{r["dropper_product_us"]:.1f} us (RTF bound {r["rtf_bound_from_dropper_product"]:.0f}); '
              'full pass: real-time factor '
              f'{b["batch_rtf"]:.1f} (setup {b["setup_cpu_s"]:.2f} s; stepping only {b["batch_rtf_stepping"]:.1f}) '
              f'beside direct {d["batch_rtf"]:.1f}')
    elif "reduced_basis" in result:
        print("reduced (modal): skipped, its basis is not cached yet "
              "(run `python -m bench.bench_core` once without --quick)")
    m = result["machine"]
    print(f'machine: {m["cpu_model"]}, {m["cpus"]} CPUs, load {m["load_average"][0]:.2f}; '
          f'python {m["python"]}, numpy {m["numpy"]}, scipy {m["scipy"]}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="the default mesh and the converged 1 m / 2 ms only, fewer blocks, one pass")
    add_output_argument(ap, "results_core.json", flag="--out")
    args = ap.parse_args(argv)
    result = run(args.quick)
    print_table(result)
    print(f"written {write_json(args.out, result)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
