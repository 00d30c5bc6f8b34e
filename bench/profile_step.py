"""Where one direct step's time goes (profile before optimising): CPU per step of each part of
``Simulation.step`` on the fast path, in its steady state, beside one bare ``dpbtrs`` (the bound of
bench_core.py).

The parts are the methods the fast path calls (simulation.py, direct.py, constraints.py), timed by wrapping each one
on the instance with a perf_counter accumulator; a part's time includes the parts it calls (indented in the table).
The wrappers cost time of their own: blocks of steps with and without them, and of bare dpbtrs, are alternated on
the same simulation, and the table gives both step costs (medians of the blocks; the parts are means over the
wrapped blocks). Not a test: the numbers depend on the machine.

    source scripts/env.sh; python -m bench.profile_step [--element-length 0.5] [--time-step 0.001] [--steps 3000]
                                                         [--json FILE]
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter

import numpy as np

from bench._common import machine, write_json
from bench.bench_core import SPEED_KMH, bare_solve, cpu_per_call, steady_simulation

#: (part, depth): the fast path's calls in the order a step makes them; depth 1 parts are inside _advance, depth 2
#: ones inside catenary.advance; a dotted label is a method of a part of the Simulation (sim.catenary, its solver,
#: sim._pantographs)
PARTS = (("_pantographs.set_actuator", 0), ("_advance", 0), ("catenary.predict", 1),
         ("_pantographs.predict_fast", 1), ("catenary.contact_points", 1), ("catenary.constraint_terms", 1),
         ("catenary.solver.solve", 1), ("catenary.advance", 1), ("catenary._M_accumulate", 2),
         ("catenary.response.loads", 2), ("_result", 0), ("_record.feed", 0), ("_recycle_span_if_due", 0))


class PartTimers:
    """perf_counter accumulators around the fast path's parts of one Simulation, switched on and off."""

    def __init__(self, sim, parts=PARTS):
        self.totals: Counter = Counter()
        self._originals = []
        for label, _ in parts:
            *path, name = label.split(".")
            owner = sim
            for attribute in path:
                owner = getattr(owner, attribute)
            self._originals.append((owner, name, owner.__dict__.get(name), self._timed(getattr(owner, name), label)))

    def _timed(self, inner, label: str):
        totals, clock = self.totals, time.perf_counter

        def timed(*args, **kwargs):
            t = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                totals[label] += clock() - t
        return timed

    def on(self) -> None:
        for owner, name, _, timed in self._originals:
            setattr(owner, name, timed)

    def off(self) -> None:
        for owner, name, original, _ in self._originals:
            if original is None:  # a method: the class's again
                delattr(owner, name)
            else:  # an attribute of the instance (a callable made at construction)
                setattr(owner, name, original)


def profile(element_length_m: float, time_step_s: float, steps: int = 3000, speed_kmh: float = SPEED_KMH,
            blocks: int = 5) -> dict:
    """Blocks of steps with and without the timers, and of bare dpbtrs, alternated (medians of the blocks)."""
    sim = steady_simulation(element_length_m, time_step_s, speed_kmh)
    solve = bare_solve(sim)
    timers = PartTimers(sim)
    per_block = max(1, steps // blocks)
    plain, wrapped, bound = [], [], []
    for _ in range(blocks):
        plain.append(cpu_per_call(sim.step, per_block))
        bound.append(cpu_per_call(solve, per_block))
        timers.on()
        wrapped.append(cpu_per_call(sim.step, per_block))
        timers.off()
    n = blocks * per_block
    plain_us, wrapped_us, bound_us = (1e6 * float(np.median(t)) for t in (plain, wrapped, bound))
    parts = [{"part": label, "depth": depth, "us": 1e6 * timers.totals[label] / n} for label, depth in PARTS]
    return {"element_length_m": element_length_m, "time_step_s": time_step_s, "speed_kmh": speed_kmh,
            "unknowns": sim.model.n_free, "steps": n, "step_us": plain_us, "step_us_wrapped": wrapped_us,
            "lapack_bound_us": bound_us, "ratio": float(np.median(np.array(plain) / np.array(bound))),
            "parts": parts, "machine": machine()}


def print_table(r: dict) -> None:
    print(f'direct step at {r["element_length_m"]:g} m, {1e3 * r["time_step_s"]:g} ms, {r["speed_kmh"]:g} km/h '
          f'({r["unknowns"]} unknowns), steady state, {r["steps"]} steps; CPU us per step')
    print(f'{"part":<34} {"us":>7} {"% of step":>9}')
    for p in r["parts"]:
        name = "  " * p["depth"] + p["part"]
        print(f'{name:<34} {p["us"]:>7.1f} {100 * p["us"] / r["step_us_wrapped"]:>8.0f}%')
    print(f'{"step, parts wrapped":<34} {r["step_us_wrapped"]:>7.1f}')
    print(f'{"step, unwrapped":<34} {r["step_us"]:>7.1f}   (wrappers: {r["step_us_wrapped"] - r["step_us"]:.1f})')
    print(f'{"bare dpbtrs (bound)":<34} {r["lapack_bound_us"]:>7.1f}   (step / bound {r["ratio"]:.2f})')
    m = r["machine"]
    print(f'machine: {m["cpu_model"]}, {m["cpus"]} CPUs, load {m["load_average"][0]:.2f}; numpy {m["numpy"]}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--element-length", type=float, default=0.5)
    ap.add_argument("--time-step", type=float, default=0.001)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    result = profile(args.element_length, args.time_step, args.steps)
    print_table(result)
    if args.json:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
