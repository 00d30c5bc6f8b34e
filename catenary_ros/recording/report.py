"""EN 50318 contact statistics and plots from a recording, the way a batch run reports them.

For each pantograph (topics '<ns>/contact/force', '<ns>/pantograph/panhead_height' (x =
position along the line), '<ns>/catenary/uplift', optionally '<ns>/catenary/support_uplift'),
samples are joined on their log time (simulated time of the step), split into passes where
the position jumps back (loop mode), and given to catenary_ros.core.statistics
.contact_statistics over the analysed window of the recorded model config. Output: a PNG per
pantograph and pass (contact force and uplift against position), report.json, report.md.

With the model's line features the report has more, and without them nothing more:
- irregularities (the recorded model's ``irregularities``): their parts and parameters, the contact wire's
  deviation from its design height drawn under the contact force, its RMS and peak over the window
  (core/line_features.py);
- roof motion (a pantograph's ``base_motion`` in the model, or a recorded '<ns>/pantograph/base_motion'): z_b
  over the pass drawn under the uplift, its RMS and peak over the window;
- dropper forces (a recorded 'catenary/dropper_forces'): per dropper in the window, the largest and smallest
  force, their range and the samples at 0 N (core/droppers.py, the batch pass's summary), and their figure.
"""
import dataclasses
import json
import math
import os
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from ..plots import force_axis_limits
from .loader import Recording, RecordingFileError, load_recording

FORCE, POSITION, UPLIFT, SUPPORT = ('/contact/force', '/pantograph/panhead_height',
                                    '/catenary/uplift', '/catenary/support_uplift')
BASE_MOTION = '/pantograph/base_motion'        # a pantograph's roof input (JointState: z_b, z_b')
DROPPER_FORCES = 'catenary/dropper_forces'     # the node's dropper forces (JointState), any namespace
#: a recorded dropper position is the model's dropper within this [m]
_DROPPER_MATCH_M = 1e-6
_PASS_RESET_M = 1.0   # a drop of the position by more than this starts a new pass
_ROWS = (('fm_n', 'Fm [N]', 1.0), ('sigma_n', 'sigma [N]', 1.0),
         ('stat_max_n', 'Fm + 3 sigma [N]', 1.0), ('stat_min_n', 'Fm - 3 sigma [N]', 1.0),
         ('max_n', 'max F [N]', 1.0), ('min_n', 'min F [N]', 1.0),
         ('max_support_uplift_m', 'max support uplift [mm]', 1000.0),
         ('contact_loss_pct', 'contact loss [%]', 1.0),
         ('uplift_mean_m', 'mean uplift [mm]', 1000.0),
         ('uplift_sigma_m', 'sigma uplift [mm]', 1000.0), ('n_samples', 'samples', 1.0))


class ReportError(ValueError):
    """The recording has not what the report needs; one line naming the file."""


@dataclasses.dataclass
class PassData:
    pantograph: str
    pass_index: int
    time_s: np.ndarray
    position_m: np.ndarray
    force_n: np.ndarray
    uplift_m: np.ndarray
    support_x_m: Optional[np.ndarray]
    support_uplift_m: Optional[np.ndarray]


@dataclasses.dataclass
class AnalysisSettings:
    window_m: Tuple[float, float]
    cutoff_hz: float
    source: str          # where the window came from


def _recorded_model(rec: Recording):
    """The ModelConfig rebuilt from the config YAML attached to the recording, or None. A model whose
    measured profile or roof-motion table is a file beside the model file is rebuilt with the values the
    recording's config metadata holds (the validated config the node ran)."""
    if '_model_config' in rec.__dict__:
        return rec.__dict__['_model_config']
    from catenary_ros.core.config import load_model_config
    model = None
    for name, data in rec.attachments.items():
        if not name.endswith(('.yaml', '.yml')):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, os.path.basename(name))
            with open(path, 'wb') as stream:
                stream.write(data)
            try:
                model = load_model_config(path)
            except Exception:  # noqa: BLE001 - attachment is not a model config (or names files): try on
                model = _with_recorded_tables(name, data, rec.config)
        if model is not None:
            break
    rec.__dict__['_model_config'] = model
    return model


def _with_recorded_tables(name: str, data: bytes, recorded: Optional[dict]):
    """The attached model without its file-based parts (a measured profile, a roof-motion table), those put
    back from the config metadata; None when that does not give a valid model."""
    import dataclasses as dc

    from catenary_ros.core.base_motion import TableBaseMotion
    from catenary_ros.core.config import load_yaml, parse_model_config
    from catenary_ros.core.irregularity import IrregularityConfig, MeasuredProfile
    if not isinstance(recorded, dict):
        return None
    try:
        text = data.decode('utf-8')
        model_data = load_yaml(text)
        if not isinstance(model_data, dict):
            return None
        measured = None
        irregular = model_data.get('irregularities')
        if isinstance(irregular, dict) and 'measured_profile' in irregular:
            measured = (recorded.get('irregularities') or {}).get('measured')
            if not isinstance(measured, dict):
                return None
            irregular.pop('measured_profile')
            if not irregular:
                model_data.pop('irregularities')
        sections = [model_data.get('pantograph')]
        sections += list((model_data.get('train') or {}).get('pantographs') or [])
        for section in sections:
            if isinstance(section, dict) and isinstance(section.get('base_motion'), dict) \
                    and 'file' in section['base_motion']:
                section.pop('base_motion')
        cfg = parse_model_config(model_data, name, text)
        if measured is not None:
            profile = MeasuredProfile(str(measured['file']), tuple(float(v) for v in measured['position_m']),
                                      tuple(float(v) for v in measured['deviation_m']))
            cfg = dc.replace(cfg, irregularities=dc.replace(cfg.irregularities or IrregularityConfig(),
                                                            measured=profile))
        pantographs = list(cfg.pantographs)
        for k, meta in enumerate(recorded.get('pantographs') or []):
            motion = meta.get('base_motion') if isinstance(meta, dict) else None
            if k < len(pantographs) and isinstance(motion, dict) and 'over' in motion:
                table = TableBaseMotion(str(motion['file']), str(motion['over']),
                                        tuple(float(v) for v in motion['points']),
                                        tuple(float(v) for v in motion['z_m']))
                pantographs[k] = dc.replace(pantographs[k], base_motion=table)
        return cfg.with_pantographs(pantographs)
    except Exception:  # noqa: BLE001 - not a model config after all
        return None


def analysis_settings(rec: Recording, window_m: Optional[Sequence[float]] = None,
                      cutoff_hz: Optional[float] = None) -> AnalysisSettings:
    model = _recorded_model(rec)
    cfg_cutoff = model.analysis.filter_cutoff_hz if model is not None else None
    if cfg_cutoff is None and rec.config:
        cfg_cutoff = (rec.config.get('analysis') or {}).get('filter_cutoff_hz')
    cutoff = float(cutoff_hz if cutoff_hz is not None else (cfg_cutoff or 20.0))
    if window_m is not None:
        x0, x1 = (float(v) for v in window_m)
        source = 'command line'
    elif model is not None:
        x0, x1 = model.analysis.window_m
        source = f'model config {model.name!r} (attached YAML)'
    else:
        raise ReportError(f'{rec.path}: no model config attached to the recording, so the '
                          'analysed window is unknown; give it with --window X0 X1')
    if not x1 > x0:
        raise ReportError(f'{rec.path}: analysed window {x0:g}..{x1:g} m is empty')
    return AnalysisSettings((x0, x1), cutoff, source)


def _joined(rec: Recording, ns: str):
    topics = rec.topics
    missing = [ns + t for t in (FORCE, POSITION, UPLIFT) if ns + t not in topics]
    if missing:
        raise ReportError(f'{rec.path}: topic {missing[0]} missing, cannot compute contact '
                          'statistics')
    force, pos, up = topics[ns + FORCE], topics[ns + POSITION], topics[ns + UPLIFT]
    common = np.intersect1d(np.intersect1d(force.log_time_ns, pos.log_time_ns), up.log_time_ns)
    if len(common) == 0:
        raise ReportError(f'{rec.path}: {ns + FORCE}, {ns + POSITION} and {ns + UPLIFT} share '
                          'no sample time')

    def pick(data, values):
        # first occurrence of each common time (log times are unique per topic in a run)
        index = np.searchsorted(data.log_time_ns, common)
        return values[index]

    support = topics.get(ns + SUPPORT)
    sx = su = None
    if support is not None and len(support):
        sx, su = support.fields['point'][:, 0], support.fields['point'][:, 2]
    return (common * 1e-9, pick(pos, pos.fields['point'][:, 0]),
            pick(force, force.fields['force'][:, 2]), pick(up, up.fields['point'][:, 2]),
            (support.log_time_ns if support is not None else None), sx, su)


def pantograph_passes(rec: Recording) -> List[PassData]:
    namespaces = rec.pantograph_namespaces()
    if not namespaces:
        raise ReportError(f'{rec.path}: no */contact/force topic: not a catenary_ros sim '
                          f'recording (topics: {", ".join(sorted(rec.topics)) or "none"})')
    passes: List[PassData] = []
    default_name = 'pantograph'
    if rec.config and rec.config.get('pantographs'):
        default_name = rec.config['pantographs'][0].get('name', default_name)
    for ns in namespaces:
        name = ns.strip('/') or default_name
        t, x, f, u, st, sx, su = _joined(rec, ns)
        starts = np.concatenate(([0], np.nonzero(np.diff(x) < -_PASS_RESET_M)[0] + 1, [len(x)]))
        for k in range(len(starts) - 1):
            a, b = starts[k], starts[k + 1]
            psx = psu = None
            if sx is not None:
                inside = (st >= round(t[a] * 1e9)) & (st <= round(t[b - 1] * 1e9))
                psx, psu = sx[inside], su[inside]
            passes.append(PassData(name, k, t[a:b], x[a:b], f[a:b], u[a:b], psx, psu))
    return passes


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def compute(rec: Recording, settings: AnalysisSettings,
            passes: Optional[List[PassData]] = None) -> List[dict]:
    from catenary_ros.core.statistics import contact_statistics
    results = []
    for data in passes if passes is not None else pantograph_passes(rec):
        entry = {'pantograph': data.pantograph, 'pass': data.pass_index,
                 'position_range_m': [float(data.position_m.min()), float(data.position_m.max())]}
        try:
            stats = contact_statistics(data.time_s, data.position_m, data.force_n, data.uplift_m,
                                       settings.window_m, support_x_m=data.support_x_m,
                                       support_uplift_m=data.support_uplift_m,
                                       cutoff_hz=settings.cutoff_hz)
        except ValueError as exc:
            entry['error'] = str(exc)
        else:
            entry.update({k: _finite(v) for k, v in stats.to_dict().items()})
        results.append(entry)
    if not any('error' not in r for r in results):
        first = results[0]
        raise ReportError(
            f'{rec.path}: no pass covers the analysed window {settings.window_m[0]:g}..'
            f'{settings.window_m[1]:g} m ({first["pantograph"]}: {first["error"]}; recorded '
            f'positions {first["position_range_m"][0]:.1f}..{first["position_range_m"][1]:.1f} m)')
    return results


# --------------------------------------------------------------------------- line features
@dataclasses.dataclass
class RoofSeries:
    """z_b under one pantograph over a pass, at the pass's samples: recorded (the latest message held, NaN
    before the first and once stale) or prescribed by the model."""
    source: str          # 'recorded' or 'prescribed'
    what: str            # the topic, or the motion in a few words
    position_m: np.ndarray
    z_m: np.ndarray

    def summary(self, window_m) -> dict:
        from catenary_ros.core.line_features import roof_summary
        key = 'topic' if self.source == 'recorded' else 'motion'
        return {'source': self.source, key: self.what, **roof_summary(self.z_m, self.position_m, window_m)}

    @property
    def label(self) -> str:
        return f'{self.source}: {self.what}'


def _model_pantograph(model, name: str):
    if model is None:
        return None
    for p in model.pantographs:
        if p.name == name:
            return p
    return model.pantographs[0] if len(model.pantographs) == 1 else None


def roof_series(rec: Recording, data: PassData, model, speed_kmh: Optional[float]) -> List[RoofSeries]:
    """The roof motion of a pass: the recorded <ns>/pantograph/base_motion held at each sample (stale after the
    recorded actuator_timeout_s, as the node takes it), and the model's prescribed base_motion."""
    from catenary_ros.core.config import KMH
    from catenary_ros.core.line_features import base_motion_along, describe_base_motion
    out = []
    namespaces = rec.pantograph_namespaces()
    index = next((k for k, ns in enumerate(namespaces) if (ns.strip('/') or data.pantograph) == data.pantograph), 0)
    ns = namespaces[index] if namespaces else ''
    topic = rec.topics.get(ns + BASE_MOTION)
    if topic is not None and len(topic) and 'position' in topic.fields:
        times = topic.log_time_ns
        z = topic.fields['position'][:, 0]
        at = np.round(data.time_s * 1e9).astype(np.int64)
        last = np.searchsorted(times, at, side='right') - 1
        held = np.full(len(at), np.nan)
        known = last >= 0
        held[known] = z[last[known]]
        timeout = (rec.parameters or {}).get('actuator_timeout_s')
        if isinstance(timeout, (int, float)) and timeout > 0:
            stale = known & ((at - times[np.maximum(last, 0)]) > timeout * 1e9)
            held[stale] = np.nan
        out.append(RoofSeries('recorded', ns + BASE_MOTION, data.position_m, held))
    pantograph = _model_pantograph(model, data.pantograph)
    if pantograph is not None and pantograph.base_motion is not None:
        speed = speed_kmh if speed_kmh is not None else model.simulation.speed_kmh
        z = base_motion_along(pantograph.base_motion, data.time_s, data.position_m, speed * KMH)
        out.append(RoofSeries('prescribed', describe_base_motion(pantograph.base_motion), data.position_m, z))
    return out


def dropper_topics(rec: Recording) -> List[str]:
    return sorted(t for t, d in rec.topics.items()
                  if t.endswith(DROPPER_FORCES) and d.type_name == 'sensor_msgs/msg/JointState' and len(d))


def dropper_summaries(rec: Recording, settings: AnalysisSettings, passes: List[PassData], model) -> List[dict]:
    """Per recorded dropper-forces topic and pass: {'topic', 'pass', 'rows'}, rows as a batch pass gives them
    (core/droppers.py) over the droppers inside the window, each over its samples in the pass (a message holds
    the droppers near a pantograph), slack = a sample at 0 N; 'static_n' from the recorded model."""
    from catenary_ros.core.droppers import DropperForceStatistics
    topics = dropper_topics(rec)
    if not topics:
        return []
    model_x = static = None
    if model is not None:
        from catenary_ros.core.catenary import CatenaryModel
        catenary = CatenaryModel(model)
        model_x, static = catenary.dropper_x, catenary.static.dropper_tension_n
    first = passes[0].pantograph
    ranges = [(p.pass_index, p.time_s[0], p.time_s[-1]) for p in passes if p.pantograph == first]
    out = []
    for topic in topics:
        data = rec.topics[topic]
        positions, efforts = data.fields.get('position'), data.fields.get('effort')
        if positions is None or efforts is None or not positions.size:
            continue
        times = data.log_time_ns * 1e-9
        for k, (index, t0, t1) in enumerate(ranges):
            # a pass: from its first sample (from 0 for the first) to the next pass's first
            start = t0 if k else -np.inf
            end = ranges[k + 1][1] if k + 1 < len(ranges) else np.inf
            rows = np.flatnonzero((times >= start) & (times < end))
            finite = np.isfinite(positions[rows]) & np.isfinite(efforts[rows])
            x = np.unique(positions[rows][finite])
            if not len(x):
                continue
            ids = np.full(len(x), -1)
            static_n = np.full(len(x), np.nan)
            if model_x is not None:
                nearest = np.clip(np.searchsorted(model_x, x), 1, len(model_x) - 1)
                nearest = np.where(np.abs(model_x[nearest - 1] - x) < np.abs(model_x[nearest] - x),
                                   nearest - 1, nearest)
                match = np.abs(model_x[nearest] - x) <= _DROPPER_MATCH_M
                ids[match], static_n[match] = nearest[match], static[nearest[match]]
            stats = DropperForceStatistics(x, settings.window_m, static_n=static_n, ids=ids)
            for i in rows:
                ok = np.isfinite(positions[i]) & np.isfinite(efforts[i])
                forces = efforts[i][ok]
                stats.add(forces, forces == 0.0, index=np.searchsorted(x, positions[i][ok]))
            found = [{**r, 'dropper': r['dropper'] if r['dropper'] >= 0 else None} for r in stats.rows()]
            if found:
                out.append({'topic': topic, 'pass': index, 'rows': found})
    return out


def _irregularities(model, settings: AnalysisSettings):
    """(summary, deviation) of the recorded model's irregularities, or (None, None)."""
    if model is None or model.irregularities is None:
        return None, None
    from catenary_ros.core.line_features import contact_wire_deviation, irregularity_summary
    deviation = contact_wire_deviation(model)
    return irregularity_summary(model, settings.window_m, deviation), deviation


def _label(entry: dict, several_passes: bool) -> str:
    return entry['pantograph'] + (f' pass {entry["pass"]}' if several_passes else '')


def markdown_table(results: List[dict]) -> str:
    several = len({r['pass'] for r in results}) > 1
    usable = [r for r in results if 'error' not in r]
    head = '| quantity | ' + ' | '.join(_label(r, several) for r in usable) + ' |'
    lines = [head, '|---|' + '---:|' * len(usable)]
    for key, title, scale in _ROWS:
        cells = []
        for r in usable:
            value = r.get(key)
            if value is None:
                cells.append('-')
            elif key == 'n_samples':
                cells.append(str(int(value)))
            else:
                cells.append(f'{value * scale:.2f}')
        lines.append(f'| {title} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _filtered(data: PassData, cutoff_hz: float):
    from catenary_ros.core.statistics import lowpass
    if len(data.time_s) < 16:
        return None
    dt = float(np.median(np.diff(data.time_s)))
    return lowpass(data.force_n, 1.0 / dt, cutoff_hz) if dt > 0 else None


def plot_title(pantograph: str, pass_index: int, entry: dict, line: Optional[str], speed_kmh: Optional[float]) -> str:
    """'<line> at <v> km/h, <pantograph>[ pass k]: Fm .., sigma .., contact loss ..'."""
    where = ' at '.join(part for part in (line or '', f'{speed_kmh:g} km/h' if speed_kmh is not None else '')
                        if part)
    title = ', '.join(part for part in (where, pantograph + (f' pass {pass_index}' if pass_index else '')) if part)
    if entry.get('sigma_n') is not None:
        title += (f': Fm {entry["fm_n"]:.1f} N, sigma {entry["sigma_n"]:.1f} N, '
                  f'contact loss {entry["contact_loss_pct"]:.2f} %')
    return title


def _legend(ax):
    """A legend whose keys look like the data: full-opacity lines and markers large enough to see."""
    legend = ax.legend(loc='upper right', fontsize=8, markerscale=4)
    for handle in getattr(legend, 'legend_handles', None) or getattr(legend, 'legendHandles', []):
        if hasattr(handle, 'set_linewidth') and hasattr(handle, 'get_marker') and handle.get_marker() in ('', 'None'):
            handle.set_alpha(1.0)
            handle.set_linewidth(max(handle.get_linewidth(), 1.5))
    return legend


def plot_pass(data: PassData, entry: dict, settings: AnalysisSettings, path: str, line: Optional[str] = None,
              speed_kmh: Optional[float] = None, deviation=None, roof: Sequence[RoofSeries] = ()) -> Dict:
    """Write the pass's PNG (force over uplift against position; with ``deviation``, the contact wire's
    deviation under the force; with ``roof``, z_b under the uplift); return what it shows (title, force
    limits, legend labels, panels)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from catenary_ros.plots import draw_deviation, draw_roof_motion
    panels = ['force'] + (['deviation'] if deviation is not None else []) + ['uplift'] + (['roof'] if roof else [])
    fig, axes = plt.subplots(len(panels), 1, figsize=(10, 6.5 + 2.3 * (len(panels) - 2)), sharex=True)
    ax_of = dict(zip(panels, axes))
    ax_f, ax_u = ax_of['force'], ax_of['uplift']
    x0, x1 = settings.window_m
    for ax in axes:
        ax.axvspan(x0, x1, color='0.9', label=f'analysed window {x0:g}-{x1:g} m')
        for x in (x0, x1):
            ax.axvline(x, color='0.45', lw=0.8, ls='--')
        ax.grid(True, alpha=0.3)
    ax_f.plot(data.position_m, data.force_n, lw=0.5, color='tab:blue', alpha=0.5,
              label='contact force')
    filtered = _filtered(data, settings.cutoff_hz)
    if filtered is not None:
        ax_f.plot(data.position_m, filtered, lw=1.0, color='navy',
                  label=f'low-pass {settings.cutoff_hz:g} Hz')
    if entry.get('fm_n') is not None:
        ax_f.axhline(entry['fm_n'], color='k', lw=0.8, ls='--', label=f'Fm {entry["fm_n"]:.1f} N')
    limits = force_axis_limits(data.position_m, data.force_n, settings.window_m)
    if limits is not None:
        ax_f.set_ylim(*limits)
    ax_f.set_ylabel('contact force [N]')
    legends = [_legend(ax_f)]
    if deviation is not None:
        draw_deviation(ax_of['deviation'], deviation, (float(data.position_m.min()), float(data.position_m.max())))
        legends.append(_legend(ax_of['deviation']))
    ax_u.plot(data.position_m, data.uplift_m * 1e3, lw=0.6, color='tab:orange',
              label='uplift at contact point')
    if data.support_x_m is not None and len(data.support_x_m):
        ax_u.plot(data.support_x_m, data.support_uplift_m * 1e3, '.', ms=2, color='tab:red',
                  label='uplift at nearest support')
    ax_u.set_ylabel('uplift [mm]')
    legends.append(_legend(ax_u))
    if roof:
        draw_roof_motion(ax_of['roof'], [(r.label, r.position_m, r.z_m) for r in roof])
        legends.append(_legend(ax_of['roof']))
    axes[-1].set_xlabel('position along the line [m]')
    title = plot_title(data.pantograph, data.pass_index, entry, line, speed_kmh)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    shown = {'title': title, 'force_ylim': tuple(float(v) for v in ax_f.get_ylim()),
             'legend': [[text.get_text() for text in legend.get_texts()] for legend in legends], 'panels': panels}
    plt.close(fig)
    return shown


def build_report(path, out_dir: Optional[str] = None, window_m=None, cutoff_hz=None,
                 plots: bool = True) -> Dict:
    """Compute the statistics of a recording; write PNGs, report.json and report.md."""
    rec = load_recording(path)
    passes = pantograph_passes(rec)
    settings = analysis_settings(rec, window_m, cutoff_hz)
    results = compute(rec, settings, passes)
    stem = os.path.splitext(os.path.basename(rec.path))[0]
    out_dir = out_dir or os.path.join(os.path.dirname(os.path.abspath(rec.path)), stem + '_report')
    report = {
        'file': os.path.abspath(rec.path),
        'config': (rec.config or {}).get('name'),
        'speed_kmh': _speed(rec),
        'window_m': list(settings.window_m),
        'window_source': settings.source,
        'filter_cutoff_hz': settings.cutoff_hz,
        'pantographs': results,
        'plots': [],
    }
    model = _recorded_model(rec)
    irregular, deviation = _irregularities(model, settings)
    if irregular is not None:
        report['irregularities'] = irregular
    roofs = [roof_series(rec, data, model, report['speed_kmh']) for data in passes]
    for entry, series in zip(results, roofs):
        if series:
            entry['base_motion'] = [r.summary(settings.window_m) for r in series]
    droppers = dropper_summaries(rec, settings, passes, model)
    if droppers:
        report['dropper_forces'] = droppers
    try:
        os.makedirs(out_dir, exist_ok=True)
        if plots:
            several = len({r['pass'] for r in results}) > 1
            for data, entry, series in zip(passes, results, roofs):
                suffix = data.pantograph + (f'_pass{data.pass_index}' if several else '')
                png = os.path.join(out_dir, f'{stem}_{suffix}.png')
                plot_pass(data, entry, settings, png, line=report['config'], speed_kmh=report['speed_kmh'],
                          deviation=deviation, roof=series)
                report['plots'].append(png)
            if droppers:
                from catenary_ros.plots import plot_dropper_forces
                for block in droppers:
                    suffix = (f'_{block["topic"].strip("/").replace("/", "_")}'
                              + (f'_pass{block["pass"]}' if several else ''))
                    png = os.path.join(out_dir, f'{stem}{suffix}.png')
                    plot_dropper_forces(block['rows'], png, _dropper_title(report, block, several))
                    report['plots'].append(png)
        with open(os.path.join(out_dir, 'report.json'), 'w', encoding='utf-8') as stream:
            json.dump(report, stream, indent=2)
        with open(os.path.join(out_dir, 'report.md'), 'w', encoding='utf-8') as stream:
            stream.write(markdown_text(report))
    except OSError as exc:
        raise ReportError(f'{out_dir}: cannot write the report: {exc.strerror or exc}') from None
    report['out_dir'] = out_dir
    return report


def _dropper_title(report: Dict, block: dict, several: bool) -> str:
    where = ' at '.join(part for part in (report.get('config') or '', f'{report["speed_kmh"]:g} km/h'
                                          if report.get('speed_kmh') is not None else '') if part)
    return (f'{where + ": " if where else ""}dropper forces, {block["topic"]}'
            + (f' pass {block["pass"]}' if several else '') + ' (droppers in the analysed window)')


def _speed(rec: Recording) -> Optional[float]:
    for source in (rec.parameters or {}, (rec.config or {}).get('simulation') or {}):
        value = source.get('speed_kmh')
        if isinstance(value, (int, float)):
            return float(value)
    return None


def markdown_text(report: Dict) -> str:
    speed = report.get('speed_kmh')
    lines = [f'# Contact statistics: {os.path.basename(report["file"])}', '',
             f'- model: {report.get("config") or "?"}'
             + (f', speed {speed:g} km/h' if speed is not None else ''),
             f'- analysed window: {report["window_m"][0]:g} .. {report["window_m"][1]:g} m '
             f'({report["window_source"]}), force low-pass {report["filter_cutoff_hz"]:g} Hz',
             '']
    lines.append(markdown_table(report['pantographs']))
    for r in report['pantographs']:
        if 'error' in r:
            lines.append(f'- {r["pantograph"]} pass {r["pass"]}: not analysed ({r["error"]})')
    lines += _feature_markdown(report)
    for png in report.get('plots', []):
        name = os.path.basename(png)  # report.md sits next to its PNGs
        lines += ['', f'![{os.path.splitext(name)[0]}]({name})']
    return '\n'.join(lines) + '\n'


def _mm(value: Optional[float]) -> str:
    return '-' if value is None else f'{1000.0 * value:.2f}'


def _feature_markdown(report: Dict) -> List[str]:
    """The sections of the line features the recording has (none without them)."""
    from catenary_ros.core.line_features import describe_irregularities
    lines: List[str] = []
    if 'irregularities' in report:
        lines += ['', '## Contact-wire irregularities', '',
                  f'- {describe_irregularities(report["irregularities"])}',
                  '- drawn under the contact force: the static contact wire minus the regular line\'s']
    roofs = [(r, item) for r in report['pantographs'] for item in r.get('base_motion', ())]
    if roofs:
        several = len({r['pass'] for r in report['pantographs']}) > 1
        lines += ['', '## Roof motion under the pantograph (z_b over the analysed window)', '',
                  '| pantograph | source | RMS [mm] | peak [mm] | samples |', '|---|---|---:|---:|---:|']
        for r, item in roofs:
            source = f'{item["source"]}: {item.get("topic") or item.get("motion")}'
            lines.append(f'| {_label(r, several)} | {source} | {_mm(item["rms_m"])} | {_mm(item["peak_m"])} '
                         f'| {item["n_samples"]} |')
    for block in report.get('dropper_forces', ()):
        several = len({b['pass'] for b in report['dropper_forces']}) > 1
        lines += ['', f'## Dropper forces: {block["topic"]}' + (f', pass {block["pass"]}' if several else ''),
                  '', 'Droppers in the analysed window, over their recorded samples in the pass '
                  '(slack: samples at 0 N).', '',
                  '| dropper | x [m] | max [N] | min [N] | range [N] | static [N] | slack [samples] | samples |',
                  '|---:|---:|---:|---:|---:|---:|---:|---:|']
        for row in block['rows']:
            static = f'{row["static_n"]:.1f}' if 'static_n' in row else '-'
            dropper = '-' if row['dropper'] is None else str(row['dropper'])
            lines.append(f'| {dropper} | {row["x_m"]:.2f} | {row["max_n"]:.1f} | {row["min_n"]:.1f} | '
                         f'{row["range_n"]:.1f} | {static} | {row["slack_steps"]} | {row["steps"]} |')
    return lines


__all__ = ['ReportError', 'RecordingFileError', 'build_report', 'compute', 'analysis_settings',
           'pantograph_passes', 'markdown_table', 'plot_title', 'roof_series',
           'dropper_summaries', 'RoofSeries']
