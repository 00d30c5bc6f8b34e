"""/diagnostics content of the sim node: one status for the stepping loop, one per pantograph.

DiagnosticsBuilder gathers the values from the parts the node hands in (simulation, pacing, lockstep gate,
recording, per-pantograph inputs) and keeps what the last report said, for the counts "since the last report";
the functions below turn values into diagnostic_msgs with stable names and key order, and decide the level
(OK / WARN / ERROR) so that an overloaded loop, stale commands or lockstep timeouts are visible in
rqt_robot_monitor / Foxglove without reading the log.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepInput

HARDWARE_ID = 'catenary_ros_sim'


def _text(value: Any) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.6g}'
    if value is None:
        return '-'
    return str(value)


def status(name: str, level: bytes, message: str, values: Mapping[str, Any]) -> DiagnosticStatus:
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=HARDWARE_ID,
                            values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])


def loop_status(node_name: str, values: Mapping[str, Any], *, overloaded: bool,
                lockstep_timeouts_recent: int, recording_failed: bool = False,
                guard_breach: Optional[str] = None) -> DiagnosticStatus:
    """Stepping loop: requested vs achieved real-time factor, late ticks, state, recording, lockstep. ERROR for
    what a run asked for and does not get (a recording that is not happening), WARN for degraded running."""
    errors, problems = [], []
    if guard_breach is not None:
        errors.append(f'state guard: {guard_breach}')
    if recording_failed:
        errors.append(f'recording failed: {values.get("recording_error", "?")}')
    if overloaded:
        problems.append('overloaded: achieved real-time factor below requested')
    if lockstep_timeouts_recent:
        problems.append(f'{lockstep_timeouts_recent} lockstep timeout(s)')
    level = DiagnosticStatus.ERROR if errors else DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
    message = '; '.join(errors + problems) if errors or problems else str(values.get('state', 'running'))
    return status(f'{node_name}: stepping', level, message, values)


def pantograph_status(node_name: str, pantograph: str, values: Mapping[str, Any], *, stale: bool,
                      rejects_recent: int, problems: Sequence[str] = (), drops_recent: int = 0) -> DiagnosticStatus:
    problems = list(problems)
    if drops_recent:
        problems.append(f'{drops_recent} command(s) dropped: they arrive faster than the loop takes them')
    if stale:
        problems.append('actuator command stale (force 0 N)')
    if rejects_recent:
        problems.append(f'{rejects_recent} non-finite command(s) rejected')
    level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
    return status(f'{node_name}: pantograph {pantograph}', level, '; '.join(problems) or 'ok', values)


def statistics_values(stats) -> dict:
    """Running contact statistics (ContactStatistics or None) as diagnostics keys."""
    if stats is None:
        return {'stats': 'not enough data in the analysed window yet'}
    d = stats.to_dict()
    return {f'stats_{k}': v for k, v in d.items()}


def pass_summary(pantograph_names: Sequence[str], stats: Sequence[Any], steps: int, sim_time_s: float,
                 achieved_rtf: Optional[float]) -> list[str]:
    """The log lines at the end of a pass: each pantograph's contact statistics (ContactStatistics or None),
    then the steps, the simulated time and the achieved real-time factor (0 or None: not known)."""
    lines = []
    for name, st in zip(pantograph_names, stats):
        if st is None:
            lines.append(f'pass finished: {name}: not enough data for statistics')
            continue
        d = st.to_dict()
        lines.append(f'pass finished: {name}: Fm {d["fm_n"]:.1f} N, sigma {d["sigma_n"]:.1f} N, '
                     f'Fmax {d["max_n"]:.1f} N, Fmin {d["min_n"]:.1f} N, contact loss {d["contact_loss_pct"]:.2f} %, '
                     f'max uplift at support {1000 * d["max_support_uplift_m"]:.1f} mm')
    lines.append(f'pass finished: {steps} steps, {sim_time_s:.3f} s simulated, achieved real-time factor '
                 f'{achieved_rtf:.3g}' if achieved_rtf else 'pass finished')
    return lines


def array(stamp, statuses) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def rtf_overloaded(requested: float, achieved: Optional[float], tolerance: float = 0.05) -> bool:
    """Achieved factor more than `tolerance` (relative) below the requested one (never for 'as fast as
    possible')."""
    if requested <= 0.0 or achieved is None:
        return False
    return achieved < requested * (1.0 - tolerance)


@dataclass(frozen=True)
class PantographParts:
    """What the status of one pantograph reads: its actuator input (actuator.py), the command boundary across
    resets (run_boundary.py), the watch of its actuator topic (publisher_watch.py) and its intake
    (command_intake.py); the roof inputs of the model (base_motion_input.BaseMotionInputs) and the watch of its
    base-motion topic."""
    name: str
    actuator_topic: str
    actuator: Any
    boundary: Any
    watch: Any
    intake: Any
    base_motion: Any = None
    base_watch: Any = None


class DiagnosticsBuilder:
    """The /diagnostics array of the sim node, from the parts it reads. It remembers the counters of the last
    report (late ticks, lockstep timeouts, dropped and rejected commands): what is new since then sets the level,
    so a problem shows as WARN while it happens and clears afterwards. `warn(key, text)` is the node's throttled
    warning."""

    def __init__(self, node_name: str, warn: Callable[[str, str], None]):
        self.node_name = node_name
        self._warn = warn
        self.new_schedule()
        self.new_inputs(0)

    def new_schedule(self) -> None:
        """A new pacer and lockstep gate (their counters start from 0)."""
        self._late_ticks_reported = 0
        self._timeouts_reported = 0

    def new_inputs(self, pantographs: int) -> None:
        """New command intakes and actuator inputs (their counters start from 0)."""
        self._drops_reported = [0] * pantographs
        self._rejects_reported = [0] * pantographs

    def build(self, stamp, *, now_s: float, state: str, run_mode: str, model: str, sim, rtf_requested: float,
              rtf, lockstep: bool, pacer, publish_every: int, tick_period_s: float, gate, loop_stats,
              realtime: Mapping[str, Any], recording, failure: Optional[str], final_stats, last_res,
              pantographs: Sequence[PantographParts]) -> DiagnosticArray:
        """`rtf` is the RtfMeter, `gate` the LockstepGate or None, `recording` the RunRecording or None,
        `final_stats` the statistics of a finished pass (else the running ones are used), `last_res` the last
        step's result or None."""
        rtf_recent = rtf.recent() if rtf.running else None
        overloaded = rtf_overloaded(rtf_requested, rtf_recent) and not lockstep
        new_late = pacer.late_ticks - self._late_ticks_reported
        self._late_ticks_reported = pacer.late_ticks
        if overloaded:
            self._warn('overload', f'overloaded: achieved real-time factor {rtf_recent:.3g} of the requested '
                       f'{rtf_requested:g} ({pacer.late_ticks} late ticks, {pacer.rebases} schedule '
                       'rebases so far)')
        loop = {
            'state': state, 'run_mode': run_mode, 'model': model,
            'sim_time_s': sim.time_s, 'steps': sim.step_index, 'speed_kmh': sim.speed_kmh,
            'time_step_s': sim.dt, 'real_time_factor_requested': rtf_requested,
            'real_time_factor_achieved': rtf_recent, 'real_time_factor_achieved_overall': rtf.overall(),
            'late_ticks': pacer.late_ticks, 'late_ticks_since_last_report': new_late,
            'schedule_rebases': pacer.rebases, 'lag_s': pacer.lag_s(now_s),
            'publish_every_steps': publish_every, 'tick_period_s': tick_period_s,
            'lockstep': lockstep,
        }
        timeouts_recent = 0
        if gate is not None:
            counters = gate.counters.as_dict()
            loop.update({f'lockstep_{k}': v for k, v in counters.items()})
            loop['lockstep_control_period_steps'] = gate.control_period_steps
            timeouts_recent = counters['timeouts'] - self._timeouts_reported
            self._timeouts_reported = counters['timeouts']
        timing = loop_stats.as_dict()
        for kind in ('tick_lateness', 'step_lateness'):
            for key in ('p50_ms', 'p99_ms', 'max_ms'):
                loop[f'{kind}_{key}'] = timing[kind][key]
        loop['deadline_misses'] = timing['deadline_misses']
        loop.update(realtime)
        loop.update(recording.stats() if recording is not None else {'recording': 'off'})
        statuses = [loop_status(self.node_name, loop, overloaded=overloaded,
                                lockstep_timeouts_recent=timeouts_recent,
                                recording_failed=recording is not None and recording.failed,
                                guard_breach=failure)]
        stats = final_stats if final_stats is not None else sim.running_statistics()
        for i, part in enumerate(pantographs):
            statuses.append(self._pantograph(i, part, sim, last_res, gate, stats[i] if stats else None))
        return array(stamp, statuses)

    def _pantograph(self, i: int, part: PantographParts, sim, last_res, gate, stats) -> DiagnosticStatus:
        act = part.actuator
        values = {'actuator_topic': part.actuator_topic}
        if last_res is not None:
            sample = last_res.pantographs[i]
            values.update({'position_m': sample.position_m, 'contact_force_n': sample.contact_force_n,
                           'in_contact': sample.in_contact, 'on_line': sample.on_line,
                           'actuator_force_applied_n': sample.actuator_force_n})
        values.update({'command_held_n': act.held_force_n, 'command_age_s': act.age_s(sim.time_s),
                       'command_stale': act.stale})
        values.update({f'commands_{k}': v for k, v in act.counters.as_dict().items()})
        values['commands_from_before_reset'] = part.boundary.from_before_reset
        values.update(part.watch.diagnostics())
        problems = [part.watch.problem] if part.watch.problem else []
        if part.base_motion is not None:
            values.update(part.base_motion.counters(i))
        if part.base_watch is not None:
            values['base_motion_publishers_connected'] = part.base_watch.diagnostics()['publishers_connected']
            if part.base_watch.problem:
                problems.append(f'base_motion: {part.base_watch.problem}')
        if gate is not None and LockstepInput(i) in gate.given_up:
            problems.append('lockstep: controller given up on (no awaited answer)')
        if gate is not None and LockstepInput(i, BASE_MOTION) in gate.given_up:
            problems.append('lockstep: vehicle model given up on (no awaited answer)')
        dropped = part.intake.dropped
        values['commands_dropped'] = dropped
        drops_recent = dropped - self._drops_reported[i]
        self._drops_reported[i] = dropped
        if drops_recent:
            self._warn(f'drop{i}', f'{part.name}: commands arrive faster than the loop takes them: '
                       f'{dropped} dropped so far (the newest is used)')
        values.update(statistics_values(stats))
        rejects_recent = act.counters.rejected_nonfinite - self._rejects_reported[i]
        self._rejects_reported[i] = act.counters.rejected_nonfinite
        return pantograph_status(self.node_name, part.name, values, stale=act.stale, rejects_recent=rejects_recent,
                                 problems=problems, drops_recent=drops_recent)
