"""The `sim` node: the physics core as a live ROS 2 model (`ros2 run catenary_ros sim`).

SimNode is the ROS wiring of the parts below; it holds no physics. It declares the parameters, makes the
publishers, subscriptions, services and the diagnostics timer, and composes the parts that do the work: the
stepping (stepper.py: ticks of its own loop, step_loop.py, and the physics steps through `Simulation.step`), a
step's results on their topics and in the recording (step_publisher.py), the inputs of each pantograph
(pantograph_inputs.py: actuator commands, roof states), the run from build to end and the reset / pause / step
services (run_lifecycle.py, one MCAP file per run through recording_session.py). Parameters and their checks
are in parameters.py, what a runtime change does in parameter_changes.py, /diagnostics in diagnostics.py,
lockstep in lockstep.py. Topics, parameters and timing are documented in docs/node.md.
"""
from __future__ import annotations

import gc
import json
import math
import os
import sys
import time
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from catenary_ros.core import notices
from catenary_ros.nodes import diagnostics as diag
from catenary_ros.nodes import messages as msgs
from catenary_ros.nodes._rclpy_adapter import rcl_error
from catenary_ros.nodes.core_log import RosLogHandler
from catenary_ros.nodes.heap import limit_heap_fragmentation, peak_rss_mb
from catenary_ros.nodes.pantograph_inputs import PantographInputs
from catenary_ros.nodes.parameter_changes import LiveParts, apply_changes, load_model_config_file, refusal
from catenary_ros.nodes.parameters import (
    SIM_PARAMETERS,
    ParameterError,
    SimParameters,
    check_params_files,
    declare,
    default_model_config_path,
    unknown_parameter_warnings,
)
from catenary_ros.nodes.realtime import LoopThreadScheduling, RealtimeError
from catenary_ros.nodes.run_lifecycle import RunLifecycle, StartupError
from catenary_ros.nodes.signals import stop_on_sigint_without_keyboard_interrupt
from catenary_ros.nodes.sim_state import SimStatePublisher, state_qos
from catenary_ros.nodes.step_loop import StepLoop
from catenary_ros.nodes.step_publisher import StepPublisher
from catenary_ros.nodes.stepper import Stepper

NODE_NAME = 'sim'
WARN_THROTTLE_S = 5.0


def _load_config(path: str):
    try:
        return load_model_config_file(path)
    except ValueError as exc:
        raise StartupError(str(exc)) from None


class SimNode(Node):
    """The sim node. `clock` is the monotonic clock [s] of its schedule, warnings and timeouts (a test may
    drive it by hand)."""

    def __init__(self, clock=time.monotonic, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self._now_s = clock
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.exit_requested = False
        self.exit_code = 0
        self._warned_at: dict[str, float] = {}

        # -- parameters: config_file first, the model config gives the defaults of speed and step -------------
        values: dict[str, Any] = {}
        try:
            values['config_file'] = declare(self, SIM_PARAMETERS['config_file'], default_model_config_path())
            cfg = _load_config(values['config_file'])
            values['speed_kmh'] = declare(self, SIM_PARAMETERS['speed_kmh'], cfg.simulation.speed_kmh)
            values['time_step_s'] = declare(self, SIM_PARAMETERS['time_step_s'], cfg.simulation.time_step_s)
            for name, spec in SIM_PARAMETERS.items():
                if name not in values:
                    values[name] = declare(self, spec)
        except ParameterError as exc:
            raise StartupError(str(exc)) from None
        self.params = SimParameters(**values)
        p = self.params
        for warning in unknown_parameter_warnings(self, SIM_PARAMETERS):
            self.get_logger().warning(warning)
        self._candidate_cfg = None      # a config_file being checked, pending once the change is applied
        # Before the model is built and the recording started: a setting the OS refuses stops the start at once,
        # with nothing to clean up (realtime.py; this is the thread that runs the loop).
        self._realtime = LoopThreadScheduling()
        try:
            self._realtime.change(p.thread_priority, p.cpu_affinity, p.lock_memory)
        except RealtimeError as exc:
            raise StartupError(str(exc)) from None

        # -- the parts: each reads the current parameters from the node (settings.params) ----------------------
        self._node_started_wall_s = time.monotonic()
        self._stats_written = False
        self._diag_timer = None
        self._sim_state = SimStatePublisher(self)
        self._diag_pub = self.create_publisher(DiagnosticArray, msgs.DIAGNOSTICS, msgs.qos(msgs.SLOW_QOS_DEPTH))
        self._diag_topic = self._diag_pub.topic_name
        self._wrong_type_commands = msgs.WrongTypePublishers('geometry_msgs/msg/WrenchStamped')
        self._diagnostics = diag.DiagnosticsBuilder(self.get_name(), self._warn)
        self.step_publisher = StepPublisher(self, self, self.get_logger())
        # (the lambdas: the stepper and the lifecycle are made after the parts that call them)
        self.inputs = PantographInputs(self, self, clock, self._warn,
                                       run_due=lambda answered: self.stepper.run_due(answered))
        self.stepper = Stepper(self, self.inputs, self.step_publisher, clock, self.context,
                               on_breach=lambda breach: self.lifecycle.stop_on_breach(breach),
                               on_end_of_pass=lambda: self.lifecycle.end_of_pass(),
                               set_state=lambda state, reason: self.lifecycle.set_state(state, reason))
        self.lifecycle = RunLifecycle(self, self, stepper=self.stepper, inputs=self.inputs,
                                      publisher=self.step_publisher, sim_state=self._sim_state,
                                      diagnostics=self._diagnostics, clock=clock, warn=self._warn,
                                      realtime=self._realtime, channels=self._channels,
                                      request_exit=self._request_exit)

        self._core_log = notices.show(RosLogHandler(self.get_logger()))   # e.g. a modal basis being computed
        try:
            self.lifecycle.build_run(cfg, startup=True)   # simulation, publishers, pacing, lockstep, recording
        except BaseException:
            notices.hide(self._core_log)
            raise
        self._set_diagnostics_rate(p.diagnostics_rate_hz)
        self.create_service(Trigger, 'reset', self.lifecycle.on_reset)
        self.create_service(SetBool, 'pause', self.lifecycle.on_pause)
        self.create_service(Trigger, 'step', self.lifecycle.on_step)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.lifecycle.remember_on_reset()

        sim, recording = self.sim, self.lifecycle.recording
        self.get_logger().info(
            f'{cfg.name}: {sim.speed_kmh:g} km/h, dt {sim.dt:g} s, run_mode {p.run_mode}, '
            f'real_time_factor {p.real_time_factor:g}, pantograph(s) {", ".join(sim.pantograph_names)}, '
            f'lockstep {p.lockstep}'
            + (', loop thread {loop_thread_scheduling} on CPUs {loop_thread_cpus}, memory locked {memory_locked}'
               .format(**self._realtime.describe()) if self._realtime.changed else '')
            + (f', recording to {recording.recorder.path}' if recording and recording.active else ', not recording'))
        for warning in cfg.validate_speed(sim.speed_kmh):  # (the speed run, which a parameter may set)
            self.get_logger().warning(f'{cfg.name}: {warning}')

    @property
    def sim(self):
        """The running Simulation."""
        return self.lifecycle.sim

    def _channels(self) -> list:
        """What a recording registers: every topic the node publishes or takes (name, type, QoS)."""
        fast, slow = msgs.qos(msgs.FAST_QOS_DEPTH), msgs.qos(msgs.SLOW_QOS_DEPTH)
        pub = self.step_publisher
        channels = [(pub.clock_topic, ClockMsg, fast),
                    (self._diag_topic, DiagnosticArray, slow),
                    (self._sim_state.topic, DiagnosticArray, state_qos()),
                    (pub.profile_topic, MarkerArray, slow)]
        return channels + pub.model_channels() + self.inputs.channels()

    def _request_exit(self, code: int) -> None:
        self.exit_requested = True
        self.exit_code = code

    # ==========================================================================================================
    # what StepLoop drives
    # ==========================================================================================================
    @property
    def tick_period_s(self) -> float:
        return self.stepper.tick_period_s

    @property
    def loop_subscriptions(self) -> list:
        return self.inputs.loop_subscriptions

    def take_messages(self) -> bool:
        return self.inputs.take_messages()

    def on_tick(self, until_next_s=None) -> None:
        self.stepper.on_tick(until_next_s)

    # ==========================================================================================================
    # parameters
    # ==========================================================================================================
    def _validate_parameters(self, params) -> SetParametersResult:
        run = self.lifecycle
        reason, candidate = refusal(SIM_PARAMETERS, {p.name: p.value for p in params}, run.cfg, run.pending_cfg)
        if candidate is not None:
            self._candidate_cfg = candidate     # used from the next reset once the change is applied
        if reason is not None:
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        parts = LiveParts(self.sim, self.stepper.pacer, self.inputs.actuators, self.lifecycle.gate,
                          self.stepper.update_rates, self._set_diagnostics_rate, self.get_logger())
        apply_changes(SIM_PARAMETERS, [(param.name, param.value) for param in params], parts, self._now_s(),
                      self._store_parameter)

    def _store_parameter(self, name: str, value) -> None:
        self.params = self.params.changed(name, value)
        if name == 'config_file':
            self.lifecycle.pending_cfg = self._candidate_cfg     # loaded (checked) by _validate_parameters

    def _set_diagnostics_rate(self, rate_hz: float) -> None:
        if self._diag_timer is not None:
            self._diag_timer.cancel()
            self.destroy_timer(self._diag_timer)
        self._diag_timer = self.create_timer(1.0 / rate_hz, self._publish_diagnostics, clock=self._steady)

    # ==========================================================================================================
    # diagnostics and logging
    # ==========================================================================================================
    def _warn(self, key: str, text: str) -> None:
        """Warning at most every WARN_THROTTLE_S per key (wall clock)."""
        now = self._now_s()
        if now - self._warned_at.get(key, -math.inf) >= WARN_THROTTLE_S:
            self._warned_at[key] = now
            self.get_logger().warning(text)

    def _publish_diagnostics(self) -> None:
        for topic in self.inputs.actuator_topics:
            for who in self._wrong_type_commands.new(self, topic):
                self.get_logger().warning(f'{topic}: publisher {who} has the wrong type (the node takes '
                                          'geometry_msgs/msg/WrenchStamped): none of its messages arrive')
        run, stepper = self.lifecycle, self.stepper
        t_ns = msgs.sim_time_ns(run.sim.time_s)
        msg = self._diagnostics.build(
            msgs.stamp(t_ns), now_s=self._now_s(), state=run.state_text(), run_mode=run.run_mode,
            model=run.cfg.name, sim=run.sim, rtf_requested=self.params.real_time_factor, rtf=stepper.rtf,
            lockstep=run.lockstep, pacer=stepper.pacer, publish_every=stepper.publish_every,
            tick_period_s=stepper.tick_period_s, gate=run.gate, loop_stats=stepper.loop_stats,
            realtime=self._realtime.describe(), recording=run.recording, failure=run.failure,
            final_stats=run.final_stats, last_res=stepper.last_res, pantographs=self.inputs.diagnosed)
        data = serialize_message(msg)
        self._diag_pub.publish(data)
        if run.recording is not None and run.recording.active:
            run.recording.write(self._diag_topic, data, t_ns)

    # ==========================================================================================================
    def destroy_node(self) -> None:
        # The QoS event handlers hold the subscriptions' handles and so the node's: without closing them first,
        # rcl keeps the node and its /rosout publisher, and what close() logs after a signal fails to publish.
        self.inputs.close()
        super().destroy_node()

    def close(self) -> None:
        """Finish the recording and write the stats file (SIGINT/SIGTERM, exit): safe to call more than once."""
        self.lifecycle.close_recording()
        self._write_stats_file()
        notices.hide(self._core_log)

    def loop_figures(self) -> dict:
        """What `stats_file` holds (docs/node.md, "Loop timing")."""
        now = self._now_s()
        run, stepper, sim, recording = self.lifecycle, self.stepper, self.sim, self.lifecycle.recording
        figures = {
            'model': run.cfg.name, 'run_mode': run.run_mode, 'time_step_s': sim.dt,
            'real_time_factor_requested': self.params.real_time_factor,
            'real_time_factor_achieved_overall': stepper.rtf.overall(),
            'run_number': run.run_number, 'sim_time_s': sim.time_s, 'steps': sim.step_index,
            'node_wall_s': now - self._node_started_wall_s, 'late_ticks': stepper.pacer.late_ticks,
            'schedule_rebases': stepper.pacer.rebases, 'lockstep': run.lockstep,
            'publish_every_steps': stepper.publish_every,
            'max_rss_mb': peak_rss_mb(),
        }
        figures.update(self._realtime.describe())
        figures.update(stepper.loop_stats.as_dict())
        figures['recording'] = recording.stats() if recording is not None else {'recording': 'off'}
        if recording is not None:
            figures['recording']['files'] = list(recording.files)
        return figures

    def _write_stats_file(self) -> None:
        path = self.params.stats_file or ''
        if not path or self._stats_written:
            return
        self._stats_written = True
        try:
            tmp = f'{path}.tmp'
            with open(tmp, 'w') as f:
                json.dump(self.loop_figures(), f, indent=2)
            os.replace(tmp, path)     # whole file or none: a reader never sees half a JSON
        except OSError as exc:
            print(f'[sim] error: stats_file {path!r}: {exc.strerror or exc}', file=sys.stderr, flush=True)


def _rcl_reason(exc: Exception) -> str:
    """rcl's error text on one line, without the C source locations it appends."""
    return ' '.join(str(exc).split(', at /')[0].split())


def main(args=None) -> int:
    limit_heap_fragmentation()  # before rclpy's threads (heap.py: a recording node's RSS grew ~5 MB/h without)
    stop_on_sigint_without_keyboard_interrupt()   # before rclpy.init (signals.py)
    problem = check_params_files(sys.argv if args is None else args)
    if problem is not None:
        print(f'[sim] error: {problem}', file=sys.stderr, flush=True)
        return 2
    try:
        rclpy.init(args=args)
    except rcl_error() as exc:    # other arguments rcl refuses: its reason without the C source locations
        print(f'[sim] error: {_rcl_reason(exc)}', file=sys.stderr, flush=True)
        return 2
    try:
        node = SimNode()
    except StartupError as exc:
        print(f'[sim] error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except rcl_error() as exc:    # e.g. an enclave that DDS cannot use (SROS2)
        print(f'[sim] error: {_rcl_reason(exc)}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    except Exception:
        if not rclpy.ok():      # SIGINT / SIGTERM while starting: a stop, not a failure
            return 0
        raise
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    loop = StepLoop(node, executor)
    # Latency: everything allocated so far (modules, the model, rclpy) is moved out of the garbage collector's
    # reach, so the occasional full collection only scans what the loop allocates (20-25 ms stalls -> ~1 ms).
    gc.collect()
    gc.freeze()
    try:
        loop.run()      # until SIGINT / SIGTERM or exit_at_end; the finally block still closes the MCAP file
    finally:
        loop.close()
        executor.remove_node(node)
        # The node first: after a signal the context is shut down, and what close() logs would fail to reach
        # /rosout ("Failed to publish log message to rosout"); without the node it goes to the console only.
        node.destroy_node()
        node.close()
        rclpy.try_shutdown()
    return node.exit_code


if __name__ == '__main__':
    sys.exit(main())
