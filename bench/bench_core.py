"""Core (ROS-free) benchmarks: cost of a coupled step next to its LAPACK lower
bound, and the batch real-time factor of a full pass.

Ratios are measured side by side in one process (step blocks and bare
``dpbtrs`` blocks interleaved) so that a noisy, shared machine moves both.
CPU time (time.process_time) is used, not wall time.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.linalg.lapack import dpbtrs

from catenary_ros.core.config import load_model_config
from catenary_ros.core.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
SEED = ROOT / "config" / "seed_ktx.yaml"


def step_cost(element_length_m: float, time_step_s: float, speed_kmh: float = 300.0,
              blocks: int = 5, steps_per_block: int = 300) -> dict:
    cfg = load_model_config(SEED).with_overrides(element_length_m=element_length_m, time_step_s=time_step_s)
    sim = Simulation(cfg, speed_kmh=speed_kmh, continuous=True)
    for _ in range(2000):  # past the start transient: waves over the whole line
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
    return {"element_length_m": element_length_m, "time_step_s": time_step_s, "unknowns": sim.model.n_free,
            "step_us": step_us, "lapack_bound_us": solve_us, "ratio": step_us / solve_us}


def batch_rtf(speed_kmh: float = 300.0) -> dict:
    cfg = load_model_config(SEED)
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    sim = Simulation(cfg, speed_kmh=speed_kmh, end="line")
    while not sim.finished:
        sim.step()
    cpu = time.process_time() - t_cpu
    wall = time.perf_counter() - t_wall
    return {"speed_kmh": speed_kmh, "simulated_s": sim.time_s, "cpu_s": cpu, "wall_s": wall,
            "batch_rtf": sim.time_s / cpu, "time_step_s": sim.dt,
            "element_length_m": cfg.simulation.element_length_m}


def run(quick: bool = False) -> dict:
    cfg = load_model_config(SEED)
    dt = cfg.simulation.time_step_s
    lengths = (1.0, 0.5) if quick else (1.0, 0.5, 0.25)
    steps = [step_cost(h, dt, blocks=3 if quick else 7) for h in lengths]
    default = next(s for s in steps if s["element_length_m"] == cfg.simulation.element_length_m)
    return {"step_cost": steps, "step_us": default["step_us"], "lapack_bound_us": default["lapack_bound_us"],
            "step_ratio": default["ratio"], "batch": batch_rtf(), "batch_rtf": None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    result = run(args.quick)
    result["batch_rtf"] = result["batch"]["batch_rtf"]
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
