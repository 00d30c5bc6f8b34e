"""Design studies: the passes of ``catenary run`` (every --set combination at every speed) on this machine's pool
(``--jobs N``) or a Dask cluster (``--scheduler``, dask_engine.py), kept in a result store (``--out DIR``,
store.py) that a rerun resumes, with a progress bar on stderr (progress.py). ROS-free.

A pass the model refuses before it runs (a --set combination it does not accept, a speed at or above the wave
speed of one variant's contact wire) and a pass that fails while it runs are rows with their error: the study
goes on with the others.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator, Sequence

from ..core.sweep import PassFailure

__all__ = ["StudyPass", "PassOutcome", "plan", "run_study"]


@dataclass(frozen=True)
class StudyPass:
    index: int                # its place in the study (the store's ``pass`` column)
    variant: object           # core.variants.Variant (cfg None when the model refuses the combination)
    speed_kmh: float | None   # None: the refused variant's own speed is unknown
    error: str | None = None  # refused before running

    @property
    def cfg(self):
        return self.variant.cfg


@dataclass
class PassOutcome:
    study_pass: StudyPass
    rows: list                # RESULT_KEYS dicts, one per pantograph ([] for an error)
    error: str | None = None
    run: object = None        # the SpeedRun when the pass ran now (None: read from the store, or refused)
    stored: bool = False
    droppers: tuple = ()      # its dropper statistics (analysis.dropper_statistics; core/droppers.py rows)
    roof: tuple = ()          # its roof motion per pantograph with a base_motion (analyses.roof_rows)


def plan(variants: Sequence, speeds_kmh: Sequence[float] | None) -> list[StudyPass]:
    """Every (variant, speed) of a study, model by model (what the store numbers); a pass the model refuses
    carries its error."""
    passes = []
    for variant in variants:
        cfg = variant.cfg
        speeds = list(speeds_kmh) if speeds_kmh else [cfg.simulation.speed_kmh if cfg is not None else None]
        for speed in speeds:
            error = variant.error if cfg is None else cfg.speed_problems(speed)[0]
            passes.append(StudyPass(len(passes), variant, None if speed is None else float(speed), error))
    return passes


def run_study(passes: Sequence[StudyPass], *, jobs: int = 1, scheduler: str | None = None,
              time_step_s: float | None = None, element_length_m: float | None = None, store=None,
              progress=None, keep_runs: bool = True) -> Iterator[PassOutcome]:
    """The outcome of every pass, in the order of ``passes``: read from ``store`` when it has the pass, else run
    (on ``jobs`` local processes, or the Dask ``scheduler``) and written to it as it finishes. Without
    ``keep_runs`` an outcome has no SpeedRun (its histories are not held while earlier passes are awaited)."""
    done = store.done if store is not None else {}
    todo = [p for p in passes if p.index not in done and p.error is None]
    ready: dict[int, PassOutcome] = {}
    for p in passes:
        if p.index in done:
            stored = done[p.index]
            features = store.read_features(p.index)
            ready[p.index] = PassOutcome(p, stored.rows, stored.error, stored=True,
                                         droppers=tuple(features.get("droppers", ())),
                                         roof=tuple(features.get("roof", ())))
        elif p.error is not None:
            ready[p.index] = outcome = PassOutcome(p, [], p.error)
            if store is not None:
                store.write(p.index, p.variant.values, error=p.error, speed_kmh=p.speed_kmh)
            if progress is not None:
                progress.advance()
    order = iter(passes)
    waiting = next(order, None)

    def flush():
        nonlocal waiting
        while waiting is not None and waiting.index in ready:
            yield ready.pop(waiting.index)
            waiting = next(order, None)

    yield from flush()
    by_index = {p.index: p for p in todo}
    for index, result in _results(todo, jobs, scheduler, time_step_s, element_length_m):
        p = by_index[index]
        if isinstance(result, PassFailure):
            outcome = PassOutcome(p, [], result.error)
        else:
            outcome = PassOutcome(p, result.rows, run=result, droppers=result.droppers, roof=result.roof)
        if store is not None:
            ran = outcome.run is not None
            roof = None
            if ran and result.roof:  # (the traces hold z_b beside the force for the report)
                from ..core.line_features import prescribed_roof_motion
                roof = prescribed_roof_motion(p.cfg, result.histories, p.speed_kmh)
            store.write(index, p.variant.values, rows=outcome.rows, error=outcome.error, speed_kmh=p.speed_kmh,
                        histories=result.histories if ran else None, cutoff_hz=p.cfg.analysis.filter_cutoff_hz,
                        features={"droppers": list(result.droppers), "roof": list(result.roof)} if ran else None,
                        roof=roof)
        if progress is not None:
            progress.advance()
        if not keep_runs:
            outcome.run = None
        ready[index] = outcome
        yield from flush()
    yield from flush()


def _results(todo: list[StudyPass], jobs: int, scheduler: str | None, time_step_s, element_length_m):
    """(index, SpeedRun | PassFailure) of every pass of ``todo``, in any order."""
    if not todo:
        return
    if scheduler is not None:
        from .dask_engine import run_on_cluster
        yield from run_on_cluster(scheduler, [(p.index, p.cfg, p.speed_kmh) for p in todo],
                                  time_step_s=time_step_s, element_length_m=element_length_m)
        return
    from ..core.sweep import run_passes_iter
    runs = run_passes_iter([(p.cfg, p.speed_kmh) for p in todo], jobs=jobs, time_step_s=time_step_s,
                           element_length_m=element_length_m, keep_errors=True)
    for p, result in zip(todo, runs):
        yield p.index, result
