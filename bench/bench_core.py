"""Core (ROS-free) benchmarks (issue 5): the cost of one coupled time step next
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
   the README's convergence study) when those differ. One core.

    PYTHONPATH=. python bench/bench_core.py [--quick] [--out bench/results_core.json]

Prints a table and writes JSON (``run()`` returns the same dict for bench/run.py).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.linalg.lapack import dpbtrs

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from catenary_ros.core.config import load_model_config  # noqa: E402
from catenary_ros.core.simulation import Simulation  # noqa: E402

SEED = ROOT / "config" / "seed_ktx.yaml"
SPEED_KMH = 300.0
CONVERGED = {"element_length_m": 1.0, "time_step_s": 0.002}


def step_cost(element_length_m: float, time_step_s: float, speed_kmh: float = SPEED_KMH,
              blocks: int = 7, steps_per_block: int = 300, fast: bool = True) -> dict:
    """Median CPU time per step (continuous mode, steady state) and per bare dpbtrs."""
    cfg = load_model_config(SEED).with_overrides(element_length_m=element_length_m, time_step_s=time_step_s)
    sim = Simulation(cfg, speed_kmh=speed_kmh, continuous=True, fast=fast)
    line = cfg.line
    warm_until = (line.n_spans // 2 + 2) * line.span_length_m  # one span past the first recycling
    while sim.position_m.max() < warm_until:
        sim.step()
    rhs = np.random.default_rng(0).standard_normal(sim.model.n_free) * 1e-3
    step_t, solve_t = [], []
    for _ in range(blocks):
        t = time.process_time()
        for _ in range(steps_per_block):
            sim.step()
        step_t.append((time.process_time() - t) / steps_per_block)
        t = time.process_time()
        for _ in range(steps_per_block):
            dpbtrs(sim._factor, rhs)
        solve_t.append((time.process_time() - t) / steps_per_block)
    step_us, solve_us = 1e6 * float(np.median(step_t)), 1e6 * float(np.median(solve_t))
    ratio = float(np.median(np.array(step_t) / np.array(solve_t)))
    return {"element_length_m": element_length_m, "time_step_s": time_step_s, "unknowns": sim.model.n_free,
            "step_us": step_us, "lapack_bound_us": solve_us, "ratio": ratio,
            "active_set_failures": sim.active_set_failures}


def batch_rtf(speed_kmh: float = SPEED_KMH, **overrides) -> dict:
    """One full pass (construction included): simulated seconds per CPU second."""
    cfg = load_model_config(SEED)
    if overrides:
        cfg = cfg.with_overrides(**overrides)
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    sim = Simulation(cfg, speed_kmh=speed_kmh, end="line")
    setup = time.process_time() - t_cpu
    steps = 0
    while not sim.finished:
        sim.step()
        steps += 1
    cpu = time.process_time() - t_cpu
    wall = time.perf_counter() - t_wall
    return {"speed_kmh": speed_kmh, "element_length_m": cfg.simulation.element_length_m,
            "time_step_s": sim.dt, "unknowns": sim.model.n_free, "steps": steps, "simulated_s": sim.time_s,
            "setup_cpu_s": setup, "cpu_s": cpu, "wall_s": wall, "batch_rtf": sim.time_s / cpu,
            "step_us_first_pass": 1e6 * (cpu - setup) / steps}


def machine() -> dict:
    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0],
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}


def run(quick: bool = False) -> dict:
    cfg = load_model_config(SEED)
    dt, default_h = cfg.simulation.time_step_s, cfg.simulation.element_length_m
    lengths = (1.0, 0.5) if quick else (1.0, 0.5, 0.25)
    steps = [step_cost(h, dt, blocks=3 if quick else 7) for h in lengths]
    default = next((s for s in steps if s["element_length_m"] == default_h), None) or \
        step_cost(default_h, dt, blocks=3 if quick else 7)
    batch = batch_rtf()
    result = {"machine": machine(), "step_cost": steps,
              "step_us": default["step_us"], "lapack_bound_us": default["lapack_bound_us"],
              "step_ratio": default["ratio"], "batch": batch, "batch_rtf": batch["batch_rtf"]}
    if (default_h, dt) != (CONVERGED["element_length_m"], CONVERGED["time_step_s"]):
        result["batch_converged"] = batch_rtf(**CONVERGED)
        result["step_cost_converged"] = step_cost(blocks=3 if quick else 7, **CONVERGED)
    return result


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
                  f'{b["step_us_first_pass"]:.0f} us per step on the first pass)')
    m = result["machine"]
    print(f'machine: {m["cpu"]}, {m["cpus"]} CPUs, load {m["load_avg_1min"]:.2f}; '
          f'python {m["python"]}, numpy {m["numpy"]}, scipy {m["scipy"]}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 and 0.5 m only, fewer blocks")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results_core.json"))
    args = ap.parse_args(argv)
    result = run(args.quick)
    print_table(result)
    with open(args.out, "w") as f:
        json.dump(result, f, indent=2)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
