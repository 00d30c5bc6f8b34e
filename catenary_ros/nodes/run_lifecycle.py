"""A run of the sim node, from its build to its end: the simulation and lockstep made from the parameters and
handed to the parts, the start at t = 0 (inputs cleared, a fresh schedule, a new recording file, the state
topic), the end of a pass or a state guard breach, and the restart (the reset service, loop mode). The
reset / pause / step services are here too: they start, hold and step runs.

At startup a run that cannot be built, or a recording that cannot be started, is a StartupError; on a later
reset a build error is the service's answer and a recording error is logged (the run goes on unrecorded).
"""
from __future__ import annotations

from typing import Callable, Optional

from catenary_ros.core.config import override_step_and_mesh
from catenary_ros.core.guard import StateGuard
from catenary_ros.nodes import messages as msgs
from catenary_ros.nodes.diagnostics import pass_summary
from catenary_ros.nodes.lockstep import LockstepGate, LockstepRun
from catenary_ros.nodes.parameter_changes import STEP_PARAMETER_NAMES
from catenary_ros.nodes.parameters import LIVE, SIM_PARAMETERS
from catenary_ros.nodes.recording_session import RecordingError, RunRecording


class StartupError(Exception):
    """The node cannot start (bad model config, bad parameter, recording impossible): message for the user."""


class RunLifecycle:
    """The current run: its model config and simulation, lockstep gate, recording, number and how it ended.

    The node hands in its parts (Stepper, PantographInputs, StepPublisher, SimStatePublisher, the
    DiagnosticsBuilder), `settings` (whose `params` are the current SimParameters), the loop thread's
    scheduling (`realtime`: the recorder's thread is started off the loop's CPUs), `channels()` (what a
    recording registers) and `request_exit(code)`."""

    def __init__(self, node, settings, *, stepper, inputs, publisher, sim_state, diagnostics, clock, warn,
                 realtime, channels: Callable[[], list], request_exit: Callable[[int], None]):
        self._node = node
        self._settings = settings
        self._stepper, self._inputs, self._publisher = stepper, inputs, publisher
        self._sim_state = sim_state
        self._diagnostics = diagnostics
        self._clock = clock
        self._warn = warn
        self._realtime = realtime
        self._channels = channels
        self._request_exit = request_exit
        self._log = node.get_logger()
        self.cfg = None
        self.sim = None
        self.pending_cfg = None          # a config_file accepted at runtime, used at the next reset
        self.run_mode = ''
        self.lockstep = False
        self.gate: Optional[LockstepGate] = None
        self.lockstep_run: Optional[LockstepRun] = None
        self.recording: Optional[RunRecording] = None
        self.run_number = 0
        self.failure: Optional[str] = None     # the state guard's breach that ended the run
        self.final_stats = None
        self._active_on_reset: dict = {}

    # -- build and start -------------------------------------------------------------------------------------------
    def build_run(self, cfg, startup: bool = False) -> None:
        """(Re)create the simulation and everything that depends on it, from the current parameter values."""
        from catenary_ros.core.simulation import make_simulation
        p = self._settings.params
        try:
            # the step parameter is checked as the model file's simulation.time_step_s is (core/config.py)
            cfg = override_step_and_mesh(cfg, time_step_s=p.time_step_s, names=STEP_PARAMETER_NAMES)
            sim = make_simulation(cfg, speed_kmh=p.speed_kmh, continuous=p.run_mode == 'continuous')
        except ValueError as exc:   # ConfigError included: e.g. speed above the wave speed, bad step
            raise StartupError(f'{cfg.source_path}: {exc}' if str(cfg.source_path) not in str(exc) else str(exc)) \
                from None
        try:
            msgs.check_pantograph_names(sim.pantograph_names)
        except ValueError as exc:
            raise StartupError(f'{cfg.source_path}: {exc}') from None
        old_names = self.sim.pantograph_names if self.sim is not None else None
        self.cfg, self.sim = cfg, sim
        self.run_mode = p.run_mode
        self.lockstep = p.lockstep
        if old_names != sim.pantograph_names:
            self._publisher.make_pantograph_publishers(sim.pantograph_names)
            self._inputs.make_endpoints(sim.pantograph_names)
            self._diagnostics.new_inputs(len(sim.pantograph_names))
        self._publisher.new_model(sim, cfg)
        self.gate = LockstepGate(p.control_period_steps, p.lockstep_timeout_s) if self.lockstep else None
        self.lockstep_run = (LockstepRun(self.gate, sim.pantograph_names, self._log, self._warn)
                             if self.gate is not None else None)
        self._inputs.new_model(sim, self.gate, self.lockstep_run)
        self._stepper.new_model(sim, StateGuard(cfg.guard), self.gate, self.lockstep_run, self.run_mode)
        self._diagnostics.new_schedule()
        self.begin_run(startup)

    def begin_run(self, startup: bool = False) -> None:
        """State of a new run at t = 0 (after building, or after sim.reset()): no commands held, no lockstep
        wait, fresh pacing and a new recording file."""
        self.run_number += 1
        last = self._stepper.last_res
        old_run_end_ns = None if startup or last is None else msgs.sim_time_ns(last.time_s)
        self._inputs.new_run(self.run_number, old_run_end_ns)
        self.failure = None
        self.final_stats = None
        self._stepper.new_run(self.run_number, self._clock())
        try:
            self._start_recording()
        except StartupError as exc:
            if startup:
                raise
            self._log.error(f'recording not started: {exc}')
        self.set_state('waiting' if self._stepper.lockstep_starting else 'stepping', 'start' if startup else 'reset')

    def _start_recording(self) -> None:
        p = self._settings.params
        self.recording = RunRecording(p.record_dir, self._channels(), self._log) if p.record else None
        self._publisher.new_run(self.recording)
        self._inputs.recording = self.recording
        if self.recording is None:
            return
        try:
            with self._realtime.unpinned():     # the writer thread: not on the loop's CPUs
                self.recording.start(self.cfg, self.sim.speed_kmh, p.as_dict())
        except RecordingError as exc:     # (kept: its failure is an ERROR in /diagnostics)
            raise StartupError(str(exc)) from None

    def close_recording(self) -> None:
        if self.recording is not None and self.recording.active:
            path = self.recording.close()
            self._log.info(f'recording closed: {path}')

    def set_state(self, state: str, reason: str) -> None:
        """Publish the sim's state on its latched topic (sim_state.py) when it changes; recorded too."""
        sim = self.sim
        t_ns = msgs.sim_time_ns(sim.time_s)
        data = self._sim_state.set(msgs.stamp(t_ns), state, self.run_number, sim.time_s, sim.step_index, reason)
        if data is not None and self.recording is not None and self.recording.active:
            self.recording.write(self._sim_state.topic, data, t_ns)

    def state_text(self) -> str:
        """The state for /diagnostics."""
        stepper = self._stepper
        if self.failure is not None:
            return 'failed'
        if stepper.finished:
            return 'finished'
        if stepper.paused:
            return 'paused'
        if stepper.lockstep_starting:
            return 'waiting for a controller (lockstep)'
        if self.gate is not None and self.gate.waiting:
            return 'running (lockstep)'
        return 'running'

    # -- the end of a run, the next one ----------------------------------------------------------------------------
    def end_of_pass(self) -> None:
        sim, log = self.sim, self._log
        stats = sim.statistics()
        self.final_stats = stats
        for line in pass_summary(sim.pantograph_names, stats, sim.step_index, sim.time_s,
                                 self._stepper.rtf.overall()):
            log.info(line)
        if self.gate is not None:
            self.gate.cancel()
            log.info(self.lockstep_run.summary())
        self.set_state('finished', 'end of the line')
        self.close_recording()
        if self.run_mode == 'loop':
            self.restart('loop: next pass')
            return
        self._stepper.stop(self._clock())
        if self._settings.params.exit_at_end:
            log.info('single run finished: exiting (exit_at_end)')
            self._request_exit(0)
        else:
            log.info('single run finished: idle (call the reset service to run again)')

    def stop_on_breach(self, breach: str) -> None:
        """The state guard found an impossible state: no further step until a reset; the recording is closed
        complete up to here; exit_at_end exits with status 1."""
        self.failure = breach
        self._stepper.stop(self._clock())
        self._log.error(f'state guard: {breach}: stopped (call the reset service to run again)')
        self.set_state('failed', f'state guard: {breach}')     # before the recording closes: it is recorded
        self.close_recording()
        if self._settings.params.exit_at_end:
            self._request_exit(1)

    def restart(self, reason: str) -> Optional[str]:
        """Reset to t = 0 (new recording file). Returns an error text, or None on success."""
        self.close_recording()
        params = self._settings.params
        cfg = self.pending_cfg or self.cfg
        on_reset_changed = self.pending_cfg is not None or any(
            getattr(params, name) != self._active_on_reset.get(name) for name in self._active_on_reset)
        try:
            if on_reset_changed:
                self.build_run(cfg)
            else:
                self.sim.reset()
                self.begin_run()
        except StartupError as exc:
            self._log.error(f'reset failed: {exc}')
            return str(exc)
        self.pending_cfg = None
        self.remember_on_reset()
        if self.recording is not None and self.recording.failed:   # asked for, not happening: not a success
            return f'back to t = 0, but not recording: {self.recording.failure}'
        self._log.info(f'{reason}: back to t = 0'
                       + (f', recording to {self.recording.recorder.path}'
                          if self.recording is not None and self.recording.active else ''))
        return None

    def remember_on_reset(self) -> None:
        """The values of the parameters that apply at a reset, as this run uses them."""
        params = self._settings.params
        self._active_on_reset = {name: getattr(params, name) for name, spec in SIM_PARAMETERS.items()
                                 if spec.applies != LIVE}

    # -- services --------------------------------------------------------------------------------------------------
    def on_reset(self, request, response):
        error = self.restart('reset')
        response.success = error is None
        response.message = 'reset to t = 0' if error is None else f'reset failed: {error}'
        return response

    def on_pause(self, request, response):
        now, stepper = self._clock(), self._stepper
        if request.data:
            if stepper.pause(now) and not stepper.finished:
                self.set_state('paused', 'pause service')
            response.message = f'paused at t = {self.sim.time_s:.6f} s'
        else:
            if stepper.resume(now) and not stepper.finished:
                self.set_state('waiting' if stepper.lockstep_starting else 'stepping', 'pause service')
            response.message = f'running from t = {self.sim.time_s:.6f} s'
        response.success = True
        return response

    def on_step(self, request, response):
        if not self._stepper.paused:
            response.success = False
            response.message = 'not paused: pause first (service pause, data: true), then step'
            return response
        if self._stepper.finished:
            response.success = False
            response.message = 'the single run is finished: call reset to start again'
            return response
        self._stepper.manual_step()
        response.success = True
        response.message = f'stepped to t = {self.sim.time_s:.6f} s'
        return response
