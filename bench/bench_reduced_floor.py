"""What a smaller modal basis buys (the reduced method's target of a batch factor of 50; docs/performance.md,
"Not met: a reduced method at RTF >= 50").

Full passes of the seed line at the converged 1 m / 2 ms and 300 km/h (construction included, the basis from its
on-disk cache after the first round), with the direct method and with the modal one at several cutoffs, in
alternated rounds; per method the median of the rounds' CPU times. Beside the cost, each modal pass's sigma and
actual minimum of the contact force against the direct pass, and the frequency its cutoff holds in the
pantograph's frame (ModelConfig.modal_frame_cutoff_hz): the table shows how far below the cutoff that the
validation needs a basis has to go for a given factor, and what the step costs when the basis is small. Not a
test: the numbers depend on the machine.

    source scripts/env.sh; python -m bench.bench_reduced_floor [--cutoffs 21 30 60 100 150] [--rounds 3]
                                                               [--speed 300] [--json FILE]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from bench._common import SEED, machine, write_json
from bench.bench_core import CONVERGED, cpu_per_call, load_model_config, make_simulation, timed_pass
from bench.profile_step import PartTimers

DIRECT = "direct"
#: (part, depth) of a modal step (catenary_ros/core/modal.py); depth 1 parts are inside Simulation._advance
MODAL_PARTS = (("_pantographs.set_actuator", 0), ("_advance", 0), ("catenary.predict", 1),
               ("_pantographs.predict_fast", 1), ("_advance_position", 1), ("catenary.contact_points", 1),
               ("catenary.constraint_terms", 1), ("catenary.solver.solve", 1), ("catenary.advance", 1),
               ("_result", 0))


def configs(cutoffs: list[float]) -> dict:
    base = load_model_config(SEED).with_overrides(**CONVERGED)
    out = {DIRECT: base}
    for c in cutoffs:
        out[f"modal {c:g} Hz"] = base.with_numerics(method="modal", modal_cutoff_hz=c)
    return out


def modal_parts(cfg, speed_kmh: float, blocks: int = 5, steps_per_block: int = 300) -> dict:
    """CPU us per step of each part of a modal step (profile_step.PartTimers), from the third span on, blocks with
    and without the timers alternated (the step costs are medians of the blocks, the parts means)."""
    sim = make_simulation(cfg, speed_kmh=speed_kmh, end="line")
    while sim.position_m.max() < 2 * cfg.line.span_length_m:
        sim.step()
    timers = PartTimers(sim, MODAL_PARTS)
    plain, wrapped = [], []
    for _ in range(blocks):
        plain.append(cpu_per_call(sim.step, steps_per_block))
        timers.on()
        wrapped.append(cpu_per_call(sim.step, steps_per_block))
        timers.off()
    n = blocks * steps_per_block
    return {"step_us": 1e6 * float(np.median(plain)), "step_us_wrapped": 1e6 * float(np.median(wrapped)),
            "parts_us": {label: 1e6 * timers.totals[label] / n for label, _ in MODAL_PARTS}}


def measure(cutoffs: list[float], rounds: int, speed_kmh: float) -> dict:
    cfgs = configs(cutoffs)
    passes: dict[str, list[dict]] = {name: [] for name in cfgs}
    for _ in range(rounds):
        for name, cfg in cfgs.items():
            sim, timing = timed_pass(cfg, speed_kmh)
            stats = sim.statistics()[0]
            passes[name].append({**timing, "sigma_n": stats.sigma_n, "min_n": stats.min_n,
                                 "n_modes": sim.catenary.basis.n_modes if name != DIRECT else None})
    reference = passes[DIRECT][0]
    rows = []
    for name, cfg in cfgs.items():
        runs = passes[name]
        cpu = float(np.median([r["cpu_s"] for r in runs]))
        setup = float(np.median([r["setup_cpu_s"] for r in runs]))
        first = runs[0]
        modal = name != DIRECT
        rows.append({
            "method": name, "cutoff_hz": cfg.numerics.modal_cutoff_hz if modal else None,
            "frame_cutoff_hz": cfg.modal_frame_cutoff_hz(speed_kmh) if modal else None,
            "unknowns_or_modes": first["n_modes"] if modal else first["unknowns"], "steps": first["steps"],
            "setup_cpu_s": setup, "step_us": 1e6 * (cpu - setup) / first["steps"],
            "batch_rtf": first["simulated_s"] / cpu, "batch_rtf_stepping": first["simulated_s"] / (cpu - setup),
            "sigma_n": first["sigma_n"], "min_n": first["min_n"],
            "sigma_vs_direct_pct": 100.0 * (first["sigma_n"] / reference["sigma_n"] - 1.0),
            "min_vs_direct_pct": 100.0 * (first["min_n"] / reference["min_n"] - 1.0),
            "passes_cpu_s": [r["cpu_s"] for r in runs],
            "steady_parts": modal_parts(cfg, speed_kmh) if modal else None})
    return {"speed_kmh": speed_kmh, **CONVERGED, "rounds": rounds, "machine": machine(), "rows": rows}


def print_table(result: dict) -> None:
    print(f'seed line, {result["speed_kmh"]:g} km/h, {result["element_length_m"]:g} m / '
          f'{1e3 * result["time_step_s"]:g} ms, full passes (medians of {result["rounds"]} rounds)')
    print(f'{"method":16s} {"modes":>6s} {"frame Hz":>8s} {"us/step":>8s} {"RTF":>6s} {"stepping":>8s} '
          f'{"sigma %":>8s} {"min %":>8s}')
    for r in result["rows"]:
        frame = f'{r["frame_cutoff_hz"]:.0f}' if r["frame_cutoff_hz"] is not None else "-"
        print(f'{r["method"]:16s} {r["unknowns_or_modes"]:6d} {frame:>8s} {r["step_us"]:8.1f} {r["batch_rtf"]:6.1f} '
              f'{r["batch_rtf_stepping"]:8.1f} {r["sigma_vs_direct_pct"]:+8.1f} {r["min_vs_direct_pct"]:+8.1f}')
    print('(direct row: its unknowns; sigma % and min %: the pass against the direct one)')
    modal = [r for r in result["rows"] if r["steady_parts"]]
    if modal:
        print("where a modal step's time goes from the third span on, CPU us per step (parts wrapped):")
        print(f'{"part":32s}' + "".join(f'{r["method"][6:]:>10s}' for r in modal))
        for label, depth in MODAL_PARTS:
            print(f'{"  " * depth + label:32s}'
                  + "".join(f'{r["steady_parts"]["parts_us"][label]:10.1f}' for r in modal))
        for key, title in (("step_us_wrapped", "step, parts wrapped"), ("step_us", "step, unwrapped")):
            print(f'{title:32s}' + "".join(f'{r["steady_parts"][key]:10.1f}' for r in modal))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cutoffs", type=float, nargs="+", default=[21.0, 30.0, 60.0, 100.0, 150.0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--speed", type=float, default=300.0)
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    result = measure(args.cutoffs, args.rounds, args.speed)
    print_table(result)
    if args.json:
        write_json(args.json, result)
        print(f"written {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
