"""The result store of a study (``catenary run ... --out DIR``): what survives a crash, a Ctrl-C or a lost cluster.

    DIR/study.json          the study's definition: model file and text, --set axes, speeds, mesh/step overrides,
                            the command and the versions that ran it
    DIR/rows.csv            one line per pantograph and pass (an error line for a failed pass), in the order the
                            passes finished; column ``pass`` is the pass's place in the study
    DIR/traces/pass-N.npz   each pass's contact force (low-pass filtered) and uplift against position, thinned,
                            for the HTML report (and a prescribed roof motion's z_b)
    DIR/features/pass-N.json  a pass's line features, when its model has them: the dropper statistics
                            (analysis.dropper_statistics) and the roof motion's RMS and peak

Why CSV and not Parquet: a pass's lines are appended with one write and an fsync as it finishes, so what is in the
file is what has finished; Parquet files cannot be appended to (a file per pass, or rewriting the table, instead),
and pyarrow alone would outweigh the rest of the package's dependencies (~40 MB against a table of ~300 bytes a
row: 10,000 passes of two pantographs are ~6 MB of CSV). Floats are written with repr(), so they read back bit for
bit.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import platform
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..core.analyses import RESULT_KEYS

DEFINITION = "study.json"
ROWS = "rows.csv"
TRACES = "traces"
FEATURES = "features"
FORMAT = 1
#: the definition's items that must match for a rerun to resume the study (the rest is information)
IDENTITY = ("config_sha256", "axes", "speeds_kmh", "time_step_s", "element_length_m")
#: points kept per pantograph of a pass's traces
TRACE_POINTS = 2000
_INT_KEYS = ("n_samples", "steps")


class StoreError(ValueError):
    """The directory cannot hold this study (another study's, unreadable, unwritable): one line."""


def definition(config_path: Path, config_text: str, axes: list[tuple[str, list]], speeds_kmh: list[float] | None,
               time_step_s: float | None, element_length_m: float | None, command: list[str]) -> dict:
    """What study.json holds for a study of the model file ``config_path`` (its text ``config_text``)."""
    from importlib import metadata

    import numpy
    import scipy
    try:
        package_version = metadata.version("catenary_ros")
    except metadata.PackageNotFoundError:  # the source tree
        package_version = "source"
    return {"format": FORMAT, "config_file": str(config_path),
            "config_sha256": hashlib.sha256(config_text.encode()).hexdigest(), "config_text": config_text,
            "axes": [[key, list(values)] for key, values in axes],
            "speeds_kmh": None if speeds_kmh is None else [float(v) for v in speeds_kmh],
            "time_step_s": time_step_s, "element_length_m": element_length_m, "command": list(command),
            "versions": {"catenary_ros": package_version, "python": platform.python_version(),
                         "numpy": numpy.__version__, "scipy": scipy.__version__}}


def _described(key: str, value: Any) -> str:
    if key == "config_sha256":
        return "the model file's content"
    return f"{key} {json.dumps(value)}"


@dataclass
class StoredPass:
    """A pass read back from the store: its rows (RESULT_KEYS dicts) or its error."""
    rows: list[dict]
    error: str | None = None


class StudyStore:
    """A study's directory: open() it with the study's definition, read ``done``, write() each pass."""

    def __init__(self, directory: Path, study: dict, done: dict[int, StoredPass]):
        self.directory, self.definition, self.done = directory, study, done
        self.axis_keys = [key for key, _ in study["axes"]]
        self.columns = ["pass", *self.axis_keys, *RESULT_KEYS, "error"]

    @classmethod
    def open(cls, directory: str | Path, study: dict, pantographs_of_pass) -> "StudyStore":
        """Create ``directory`` for ``study`` or resume the study it holds; refuse another study's. A pass counts
        as done when all its rows (``pantographs_of_pass(index)`` of them) or its error are there; the lines of a
        pass cut short by a crash are dropped."""
        directory = Path(directory)
        where = f"--out {directory}"
        try:
            directory.mkdir(parents=True, exist_ok=True)
            (directory / TRACES).mkdir(exist_ok=True)
        except OSError as exc:
            raise StoreError(f"{where}: cannot create it: {exc.strerror or exc}") from None
        path = directory / DEFINITION
        if path.exists():
            try:
                stored = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise StoreError(f"{where}: {DEFINITION} is unreadable ({exc}): give another --out") from None
            for key in IDENTITY:
                if stored.get(key) != study.get(key):
                    raise StoreError(
                        f"{where} holds another study ({_described(key, stored.get(key))} there, "
                        f"{_described(key, study.get(key))} here): give another --out, or delete it to start over")
            study = {**study, "command": stored.get("command", study["command"])}
        else:
            _write_atomically(path, json.dumps(study, indent=1) + "\n")
        store = cls(directory, study, {})
        store.done = store._read_done(pantographs_of_pass)
        return store

    # ----------------------------------------------------------------- reading
    def _read_done(self, pantographs_of_pass) -> dict[int, StoredPass]:
        path = self.directory / ROWS
        if not path.exists():
            _write_atomically(path, _csv_line(self.columns))
            return {}
        text = path.read_text(encoding="utf-8")
        complete_text = text[:text.rfind("\n") + 1]  # a line cut short by a crash is not a row
        lines = list(csv.reader(io.StringIO(complete_text)))
        if not lines or lines[0] != self.columns:
            raise StoreError(f"--out {self.directory}: {ROWS} has other columns than this study's: give another "
                             "--out, or delete it to start over")
        passes: dict[int, StoredPass] = {}
        for number, cells in enumerate(lines[1:], 2):
            row = dict(zip(self.columns, cells))
            try:
                entry = passes.setdefault(int(row["pass"]), StoredPass([]))
                if row["error"]:
                    entry.error = row["error"]
                else:
                    entry.rows.append(parse_result_row(row))
            except (KeyError, ValueError):
                raise StoreError(f"--out {self.directory}: line {number} of {ROWS} is not a row of this study: "
                                 "give another --out, or delete it to start over") from None
        done = {i: p for i, p in passes.items() if p.error is not None or len(p.rows) == pantographs_of_pass(i)}
        if len(done) < len(passes) or len(complete_text) < len(text):  # keep the file to what counts
            kept = [self.columns] + [cells for cells in lines[1:] if int(cells[0]) in done]
            _write_atomically(path, "".join(_csv_line(cells) for cells in kept))
        return done

    # ----------------------------------------------------------------- writing
    def write(self, index: int, values: dict, rows: list[dict] | None = None, error: str | None = None,
              speed_kmh: float | None = None, histories: dict | None = None, cutoff_hz: float | None = None,
              features: dict | None = None, roof: dict | None = None) -> None:
        """Append pass ``index`` (its --set ``values``): its rows, or its error (at ``speed_kmh``); and its
        traces (with ``roof``: {pantograph: (x, z_b)}) and its line ``features`` (written before the rows: a
        pass in rows.csv has them)."""
        axis = [json.dumps(values.get(key)) for key in self.axis_keys]
        if error is not None:
            assert RESULT_KEYS[0] == "speed_kmh"
            lines = [[index, *axis, _cell(speed_kmh), *[""] * (len(RESULT_KEYS) - 1), error]]
        else:
            lines = [[index, *axis, *[_cell(row[key]) for key in RESULT_KEYS], ""] for row in rows]
        if histories:
            self._write_traces(index, histories, cutoff_hz, roof or {})
        if features and any(features.values()):
            self._write_features(index, features)
        data = "".join(_csv_line(cells) for cells in lines).encode()
        try:
            fd = os.open(self.directory / ROWS, os.O_WRONLY | os.O_APPEND)
            try:
                os.write(fd, data)  # one write: the pass's lines are all in the file or none is
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            raise StoreError(f"--out {self.directory}: cannot write {ROWS}: {exc.strerror or exc}") from None

    def _write_features(self, index: int, features: dict) -> None:
        directory = self.directory / FEATURES
        try:
            directory.mkdir(exist_ok=True)
            _write_atomically(directory / f"pass-{index:06d}.json", json.dumps(features) + "\n")
        except (OSError, StoreError):
            pass  # (as the traces: for the report and the table's comments; the rows are what the study is)

    def read_features(self, index: int) -> dict:
        """A stored pass's line features ({} when it has none)."""
        return read_features(self.directory, index)

    def _write_traces(self, index: int, histories: dict, cutoff_hz: float | None, roof: dict) -> None:
        from ..core.statistics import lowpass
        arrays = {}
        for k, (name, h) in enumerate(histories.items()):
            on = np.asarray(h["x"]) >= 0.0
            x, force, uplift, t = h["x"][on], h["force"][on], h["uplift"][on], h["time"][on]
            if len(t) > 16 and cutoff_hz:
                force = lowpass(force, 1.0 / float(np.median(np.diff(t))), cutoff_hz)
            stride = max(1, math.ceil(len(x) / TRACE_POINTS))
            arrays[f"name_{k}"] = np.array(name)
            for field, values in (("x", x), ("force", force), ("uplift", uplift)):
                arrays[f"{field}_{k}"] = np.asarray(values[::stride], dtype=np.float32)
            if name in roof:  # (its samples are those of x: the history's on the line)
                arrays[f"roof_{k}"] = np.asarray(roof[name][1][::stride], dtype=np.float32)
        path = self.directory / TRACES / f"pass-{index:06d}.npz"
        tmp = path.with_suffix(".tmp.npz")
        try:
            np.savez_compressed(tmp, cutoff_hz=np.array(cutoff_hz or 0.0), **arrays)
            os.replace(tmp, path)
        except OSError:
            pass  # the traces are for the report; the rows are what the study is


def read_traces(path: Path) -> dict[str, dict[str, np.ndarray]]:
    """{pantograph: {"x", "force", "uplift"[, "roof"]}} of one traces/pass-N.npz ("roof": z_b of a prescribed
    roof motion)."""
    with np.load(path) as data:
        names = sorted(k for k in data.files if k.startswith("name_"))
        return {str(data[n]): {f: data[f"{f}_{n[5:]}"] for f in ("x", "force", "uplift", "roof")
                               if f"{f}_{n[5:]}" in data.files} for n in names}


def read_features(directory: Path, index: int) -> dict:
    """features/pass-N.json of a study directory: {"droppers": [...], "roof": [...]} ({} when absent)."""
    path = Path(directory) / FEATURES / f"pass-{index:06d}.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def parse_result_row(row: dict) -> dict:
    """A rows.csv line's RESULT_KEYS, typed as a pass gives them (None for an empty cell)."""
    out = {}
    for key in RESULT_KEYS:
        text = row[key]
        if key == "pantograph":
            out[key] = text
        elif text == "":
            out[key] = None
        elif key in _INT_KEYS:
            out[key] = int(text)
        else:
            out[key] = float(text)
    return out


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return float.__repr__(float(value))  # (numpy 2's repr of a float64 is "np.float64(...)")
    return str(value)


def _csv_line(cells: Iterable) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue()


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise StoreError(f"--out {path.parent}: cannot write {path.name}: {exc.strerror or exc}") from None
