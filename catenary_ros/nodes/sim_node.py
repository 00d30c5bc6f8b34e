"""The `sim` node: the physics core as a live ROS 2 model (`ros2 run catenary_ros sim`).

SimNode is the ROS wiring of the parts below; it holds no physics. Its loop (step_loop.py) ticks on
the steady clock and runs the physics steps that are due (catch-up, several per tick, see pacing.py) through
`Simulation.step`; the node publishes the results stamped with the simulated time (and /clock), takes actuator
commands (command_intake.py, actuator.py), offers reset / pause / step services and records every run to MCAP
(recording_session.py). The logic lives in the parts it wires: parameters and their checks (parameters.py),
what a runtime change does (parameter_changes.py), /diagnostics (diagnostics.py), lockstep (lockstep.py).
Topics, parameters and timing are documented in docs/node.md.
"""
from __future__ import annotations

import gc
import json
import math
import os
import sys
import time
from typing import Any, Optional

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from catenary_ros.core import notices
from catenary_ros.core.config import override_step_and_mesh
from catenary_ros.core.guard import StateGuard
from catenary_ros.nodes import diagnostics as diag
from catenary_ros.nodes import messages as msgs
from catenary_ros.nodes._rclpy_adapter import rcl_error
from catenary_ros.nodes.actuator import REJECTED, ActuatorInput
from catenary_ros.nodes.actuator_watch import NO_DEFAULT_EVENTS, ActuatorWatch
from catenary_ros.nodes.base_motion_input import BaseMotionInputs
from catenary_ros.nodes.command_intake import ACTUATOR_QUEUE_DEPTH, CommandIntake, decode_joint_state
from catenary_ros.nodes.core_log import RosLogHandler
from catenary_ros.nodes.fast_cdr import ClockCdr, SampleCdr
from catenary_ros.nodes.heap import limit_heap_fragmentation, peak_rss_mb
from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepGate, LockstepInput, LockstepRun, connected_inputs
from catenary_ros.nodes.loop_stats import LoopStats
from catenary_ros.nodes.pacing import Pacer, RtfMeter
from catenary_ros.nodes.parameter_changes import (
    STEP_PARAMETER_NAMES,
    LiveParts,
    apply_changes,
    load_model_config_file,
    refusal,
)
from catenary_ros.nodes.parameters import (
    LIVE,
    SIM_PARAMETERS,
    ParameterError,
    SimParameters,
    check_params_files,
    declare,
    default_model_config_path,
    publish_every_steps,
    unknown_parameter_warnings,
)
from catenary_ros.nodes.realtime import LoopThreadScheduling, RealtimeError
from catenary_ros.nodes.recording_session import RecordingError, RunRecording
from catenary_ros.nodes.run_boundary import RunBoundary
from catenary_ros.nodes.signals import stop_on_sigint_without_keyboard_interrupt
from catenary_ros.nodes.sim_state import SimStatePublisher, state_qos
from catenary_ros.nodes.step_loop import StepLoop, StepLoopGroup, taken_by_the_loop
from catenary_ros.nodes.wire_profile_cdr import WireProfileSerializer

NODE_NAME = 'sim'
#: Longest a tick keeps stepping before it returns to the loop (services, commands, diagnostics stay
#: responsive even when real_time_factor is 0 or the loop is overloaded).
TICK_BUDGET_S = 0.01
WARN_THROTTLE_S = 5.0


class StartupError(Exception):
    """The node cannot start (bad model config, bad parameter, recording impossible): message for the user."""


def _load_config(path: str):
    try:
        return load_model_config_file(path)
    except ValueError as exc:
        raise StartupError(str(exc)) from None


class SimNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.exit_requested = False
        self.exit_code = 0
        self._stepping = False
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
        self._pending_cfg = None        # a config_file accepted at runtime, used at the next reset
        # Before the model is built and the recording started: a setting the OS refuses stops the start at once,
        # with nothing to clean up (realtime.py; this is the thread that runs the loop).
        self._realtime = LoopThreadScheduling()
        try:
            self._realtime.change(p.thread_priority, p.cpu_affinity, p.lock_memory)
        except RealtimeError as exc:
            raise StartupError(str(exc)) from None

        self._cfg = None
        self.sim = None
        self._gate = None
        self._lockstep_run: Optional[LockstepRun] = None
        self._pubs: list[dict] = []      # per pantograph: relative topic -> publisher
        self._subs: list = []
        self._builders: list[msgs.SampleMessages] = []
        self._actuators: list[ActuatorInput] = []
        self._actuator_topics: list[str] = []
        self._watches: list[ActuatorWatch] = []     # per pantograph: publishers and QoS events of its actuator topic
        self._boundaries: list[RunBoundary] = []    # per pantograph: commands across resets, the first one
        self._sim_state = SimStatePublisher(self)
        self._clock_pub = self.create_publisher(ClockMsg, msgs.CLOCK, msgs.qos(msgs.FAST_QOS_DEPTH))
        self._diag_pub = self.create_publisher(DiagnosticArray, msgs.DIAGNOSTICS, msgs.qos(msgs.SLOW_QOS_DEPTH))
        self._profile_pub = self.create_publisher(MarkerArray, msgs.WIRE_PROFILE, msgs.qos(msgs.SLOW_QOS_DEPTH))
        # Resolved names, looked up once (Publisher.topic_name is a call into rcl each time).
        self._clock_topic = self._clock_pub.topic_name
        self._diag_topic = self._diag_pub.topic_name
        self._profile_topic = self._profile_pub.topic_name
        self._profile_serializer = WireProfileSerializer()
        self._dropper_pub = None        # catenary/dropper_forces, made once a model asks for it
        self._base_motion: Optional[BaseMotionInputs] = None   # pantograph/base_motion of each pantograph
        self._base_subs: list = []
        self._base_watches: list[ActuatorWatch] = []     # per pantograph: publishers of its base_motion topic
        self._base_live = False         # a roof state has been received in this run (else no per-step cost)
        self._dropper_forces_on = False
        self._clock_cdr = ClockCdr()
        self._loop_stats: Optional[LoopStats] = None
        self._node_started_wall_s = time.monotonic()
        self._recording: Optional[RunRecording] = None
        self._diag_timer = None
        self._command_group = StepLoopGroup()   # the actuator subscriptions: served by StepLoop, not the executor
        self._wrong_type_commands = msgs.WrongTypePublishers('geometry_msgs/msg/WrenchStamped')
        self._diagnostics = diag.DiagnosticsBuilder(self.get_name(), self._warn)

        self._core_log = notices.show(RosLogHandler(self.get_logger()))   # e.g. a modal basis being computed
        try:
            self._build_run(cfg, startup=True)   # simulation, publishers, pacing, lockstep, recording
        except BaseException:
            notices.hide(self._core_log)
            raise
        self._set_diagnostics_rate(p.diagnostics_rate_hz)
        self.create_service(Trigger, 'reset', self._on_reset)
        self.create_service(SetBool, 'pause', self._on_pause)
        self.create_service(Trigger, 'step', self._on_step)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._remember_on_reset()

        names = ', '.join(self.sim.pantograph_names)
        self.get_logger().info(
            f'{cfg.name}: {self.sim.speed_kmh:g} km/h, dt {self.sim.dt:g} s, run_mode {p.run_mode}, '
            f'real_time_factor {p.real_time_factor:g}, pantograph(s) {names}, lockstep {p.lockstep}'
            + (', loop thread {loop_thread_scheduling} on CPUs {loop_thread_cpus}, memory locked {memory_locked}'
               .format(**self._realtime.describe()) if self._realtime.changed else '')
            + (f', recording to {self._recording.recorder.path}' if self._recording and self._recording.active
               else ', not recording'))
        for warning in cfg.validate_speed(self.sim.speed_kmh):  # (the speed run, which a parameter may set)
            self.get_logger().warning(f'{cfg.name}: {warning}')

    # ==========================================================================================================
    # building a run
    # ==========================================================================================================
    def _build_run(self, cfg, startup: bool = False) -> None:
        """(Re)create the simulation and everything that depends on it, from the current parameter values.

        At startup a recording that cannot be started is fatal (StartupError); on a later reset it is logged and
        the run goes on unrecorded."""
        from catenary_ros.core.simulation import make_simulation
        p = self.params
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
        self._cfg, self.sim = cfg, sim
        self._guard = StateGuard(cfg.guard)
        self._dropper_forces_on = cfg.analysis.dropper_statistics
        if self._dropper_forces_on and self._dropper_pub is None:
            self._dropper_pub = self.create_publisher(JointState, msgs.DROPPER_FORCES, msgs.qos(msgs.SLOW_QOS_DEPTH))
            self._dropper_topic = self._dropper_pub.topic_name
        self._run_mode = p.run_mode
        self._lockstep = p.lockstep
        if old_names != sim.pantograph_names:
            self._make_pantograph_endpoints()
        self._builders = [msgs.SampleMessages(name, sim.mass_names[i]) for i, name in enumerate(sim.pantograph_names)]
        try:     # the fast path (fast_cdr.py); the plain one if a template cannot be made
            self._sample_cdrs = [SampleCdr(name, sim.mass_names[i]) for i, name in enumerate(sim.pantograph_names)]
        except ValueError as exc:
            self.get_logger().warning(f'fast message path unavailable ({exc}): building messages instead')
            self._sample_cdrs = None
        self._update_rates()
        self._gate = LockstepGate(p.control_period_steps, p.lockstep_timeout_s) if self._lockstep else None
        self._lockstep_run = (LockstepRun(self._gate, sim.pantograph_names, self.get_logger(), self._warn)
                              if self._gate is not None else None)
        self._tick_period_s = p.tick_period_s
        self._pacer = Pacer(sim.dt, p.real_time_factor, self._tick_period_s, p.max_catch_up_s)
        if self._loop_stats is None:
            self._loop_stats = LoopStats(self._tick_period_s)   # kept over resets: figures of the node's life
        self._loop_stats.tick_period_s = self._tick_period_s
        self._loop_stats.interrupted()
        self._diagnostics.new_schedule()
        self._begin_run(startup)

    def _begin_run(self, startup: bool = False) -> None:
        """State of a new run at t = 0 (after building, or after sim.reset()): no commands held, no lockstep
        wait, fresh pacing and a new recording file."""
        self._run_number = getattr(self, '_run_number', 0) + 1
        old_run_end_ns = None if startup or self._last_res is None else msgs.sim_time_ns(self._last_res.time_s)
        for act, boundary in zip(self._actuators, self._boundaries):
            act.clear()
            boundary.new_run(old_run_end_ns)
        self._base_motion.clear(self.sim)
        self._base_live = False
        self._last_control_msgs: list = []     # lockstep: the last control step's messages, to send again
        self._paused = False
        self._finished = False
        self._failure: Optional[str] = None     # the state guard's breach that ended the run
        self._last_res = None
        self._final_stats = None
        now = self._now_s()
        if self._lockstep_run is not None:
            self._lockstep_run.restart(now)
        self._pacer.restart(now)
        self._rtf = RtfMeter()
        if not self._lockstep_starting:
            self._rtf.start(now)
        # The schedule is anchored again at the run's first tick: the time from here to the first spin (the
        # executor starting up, at launch) is not the run's lateness.
        self._anchor_at_first_tick = True
        try:
            self._start_recording()
        except StartupError as exc:
            if startup:
                raise
            self.get_logger().error(f'recording not started: {exc}')
        self._set_state('waiting' if self._lockstep_starting else 'stepping', 'start' if startup else 'reset')

    def _make_pantograph_endpoints(self) -> None:
        """Publishers and the actuator subscription per pantograph, under the naming scheme of messages.py."""
        for pubs in self._pubs:
            for pub in pubs.values():
                self.destroy_publisher(pub)
        for watch in self._watches + self._base_watches:
            watch.close()
        for sub in self._subs + self._base_subs:
            self.destroy_subscription(sub)
        names = self.sim.pantograph_names
        # base motion: taken by the loop at step boundaries as the commands are, watched as they are
        self._base_motion = BaseMotionInputs(names, self.params.actuator_timeout_s, self._warn)
        self._base_subs = [self.create_subscription(JointState, msgs.pantograph_namespace(names, i) + msgs.BASE_MOTION,
                                                    taken_by_the_loop, msgs.qos(ACTUATOR_QUEUE_DEPTH),
                                                    callback_group=self._command_group,
                                                    event_callbacks=NO_DEFAULT_EVENTS)
                           for i in range(len(names))]
        self._base_topics = [sub.topic_name for sub in self._base_subs]
        self._base_watches = [ActuatorWatch(self, sub, LockstepInput(i, BASE_MOTION), names[i],
                                            on_connected=self._on_controller_connected, who='a vehicle model',
                                            type_name='sensor_msgs/msg/JointState')
                              for i, sub in enumerate(self._base_subs)]
        self._base_intakes = [CommandIntake(rest_s=self.params.tick_period_s, decode=decode_joint_state)
                              for _ in names]
        self._pubs, self._subs, self._actuators, self._actuator_topics = [], [], [], []
        self._watches, self._boundaries = [], []
        self._intakes = [CommandIntake(rest_s=self.params.tick_period_s) for _ in names]
        self._pub_topics = []            # per pantograph: relative topic -> (publisher, resolved name)
        fast = msgs.qos(msgs.FAST_QOS_DEPTH)
        for i, name in enumerate(names):
            ns = msgs.pantograph_namespace(names, i)
            self._pubs.append({topic: self.create_publisher(msg_type, ns + topic, fast)
                               for topic, msg_type in msgs.FAST_TOPIC_TYPES.items()})
            self._pub_topics.append({topic: (pub, pub.topic_name) for topic, pub in self._pubs[-1].items()})
            sub = self.create_subscription(WrenchStamped, ns + msgs.ACTUATOR_FORCE, taken_by_the_loop,
                                           msgs.qos(ACTUATOR_QUEUE_DEPTH), callback_group=self._command_group,
                                           event_callbacks=NO_DEFAULT_EVENTS)
            self._subs.append(sub)
            self._actuator_topics.append(sub.topic_name)
            self._watches.append(ActuatorWatch(self, sub, i, name, on_connected=self._on_controller_connected))
            self._boundaries.append(RunBoundary())
            self._actuators.append(ActuatorInput(self.params.actuator_timeout_s, self.params.max_actuator_force_n))
        self._diagnostics.new_inputs(len(names))
        self._diagnosed_pantographs = [
            diag.PantographParts(name, self._actuator_topics[i], self._actuators[i], self._boundaries[i],
                                 self._watches[i], self._intakes[i], self._base_motion, self._base_watches[i])
            for i, name in enumerate(names)]
        self._loop_subs = self._subs + self._base_subs
        # the recorder's layouts of a fast step (see _publish_fast), without and with /clock
        fast_names = tuple(pubs[topic][1] for pubs in self._pub_topics for topic in msgs.FAST_TOPIC_TYPES)
        self._fast_record_topics = (fast_names, (self._clock_topic,) + fast_names)

    def _update_rates(self) -> None:
        dt = self.sim.dt
        self._publish_every = publish_every_steps(self.params.publish_rate_hz, dt)
        rate = self.params.profile_rate_hz
        self._profile_every = publish_every_steps(rate, dt) if rate > 0.0 else 0

    def _channels(self) -> list:
        fast, slow = msgs.qos(msgs.FAST_QOS_DEPTH), msgs.qos(msgs.SLOW_QOS_DEPTH)
        channels = [(self._clock_topic, ClockMsg, fast),
                    (self._diag_topic, DiagnosticArray, slow),
                    (self._sim_state.topic, DiagnosticArray, state_qos()),
                    (self._profile_topic, MarkerArray, slow)]
        if self._dropper_forces_on:
            channels.append((self._dropper_topic, JointState, slow))
        for pubs in self._pubs:
            channels += [(pub.topic_name, msgs.FAST_TOPIC_TYPES[topic], fast) for topic, pub in pubs.items()]
        channels += [(topic, WrenchStamped, msgs.qos(ACTUATOR_QUEUE_DEPTH)) for topic in self._actuator_topics]
        channels += [(topic, JointState, msgs.qos(ACTUATOR_QUEUE_DEPTH)) for topic in self._base_topics]
        return channels

    def _start_recording(self) -> None:
        if not self.params.record:
            self._recording = None
            return
        self._recording = RunRecording(self.params.record_dir, self._channels(), self.get_logger())
        try:
            with self._realtime.unpinned():     # the writer thread: not on the loop's CPUs
                self._recording.start(self._cfg, self.sim.speed_kmh, self.params.as_dict())
        except RecordingError as exc:     # (kept: its failure is an ERROR in /diagnostics)
            raise StartupError(str(exc)) from None

    def _close_recording(self) -> None:
        if self._recording is not None and self._recording.active:
            path = self._recording.close()
            self.get_logger().info(f'recording closed: {path}')

    # ==========================================================================================================
    # stepping
    # ==========================================================================================================
    def _now_s(self) -> float:
        return time.monotonic()

    # ==========================================================================================================
    # what StepLoop drives
    # ==========================================================================================================
    @property
    def tick_period_s(self) -> float:
        return self._tick_period_s

    @property
    def loop_subscriptions(self) -> list:
        return self._loop_subs

    def take_messages(self) -> bool:
        """The commands and roof states waiting on the input subscriptions, in arrival order per pantograph, a
        bounded number at a time (command_intake.py); True if more were waiting (a flood: the loop takes more at
        its next tick)."""
        flooded, now = False, self._now_s()
        for i, sub in enumerate(self._subs):
            commands, more = self._intakes[i].take(sub, now)
            flooded |= more
            for cmd in commands:
                self._on_command(i, cmd)
        for i, sub in enumerate(self._base_subs):
            states, more = self._base_intakes[i].take(sub, now)
            flooded |= more
            for state in states:
                self._on_base_motion(i, state)
        return flooded

    def on_tick(self, until_next_s: Optional[float] = None) -> None:
        """A tick of the loop; the next one is due in until_next_s."""
        now = self._now_s()
        if self._pacer.rtf > 0.0:       # as fast as possible, ticks have no schedule to be late for
            self._loop_stats.tick_started(now, until_next_s)
        else:
            self._loop_stats.interrupted()
        if self._anchor_at_first_tick:
            self._anchor_at_first_tick = False
            if not (self._paused or self._lockstep_starting or self._rtf.overall()):
                self._pacer.restart(now)
                self._rtf = RtfMeter()
                self._rtf.start(now)
        if self._paused or self._finished:
            return
        if self._lockstep_starting and not self._check_lockstep_start(now):
            return
        if self._gate is not None and self._gate.waiting:
            self._lockstep_run.check_wait(now, self.params.lockstep_start_timeout_s, self._republish_control_step)
            if self._gate.waiting:
                return
        self._advance(now)

    def _advance(self, now: float) -> None:
        """Run the steps the schedule wants now, until the tick budget, a lockstep wait or the end of the pass."""
        if self._paused or self._finished or self._lockstep_starting:
            return
        due = self._pacer.steps_due(now)
        done = 0
        deadline = now + TICK_BUDGET_S
        gate = self._gate
        context = self.context
        run = self._run_number
        pacer, stats = self._pacer, (self._loop_stats if gate is None else None)
        while done < due:
            if not context.ok():       # SIGINT/SIGTERM shut rclpy down meanwhile: publishing would fail
                break
            self._step_once()
            done += 1
            if stats is not None:
                stats.step_done(time.monotonic(), pacer.step_due_s(done))
            if self._run_number != run:
                return                 # loop mode restarted the run: the new run's schedule starts from now
            if self._finished or self.exit_requested or (gate is not None and gate.waiting):
                break
            if time.monotonic() > deadline:
                break
        end = time.monotonic()
        # Waiting for a lockstep answer is the protocol, not an overload: no late tick for it.
        self._pacer.tick_done(done, end, count_late=gate is None)
        if done:
            self._rtf.update(end, done * self.sim.dt)

    def _step_once(self, force_publish: bool = False) -> None:
        sim = self.sim
        # Commands that reached the node since the last step, taken now rather than after the whole tick: a
        # command received before step k acts in step k (see docs/node.md, "Actuator commands").
        self._stepping = True
        try:
            self.take_messages()
        finally:
            self._stepping = False
        t_s = sim.time_s
        forces = []
        for i, act in enumerate(self._actuators):
            force, went_stale = act.force_for_step(t_s)
            if went_stale:
                self._warn(f'stale{i}', f'{sim.pantograph_names[i]}: actuator command is stale (no command for '
                           f'more than {act.timeout_s:g} s of simulated time): actuator force back to 0 N')
            forces.append(force)
        if self._base_live:
            self._base_motion.apply(sim, t_s)
        res = sim.step(forces)
        self._last_res = res
        breach = self._guard.check(res)
        k = res.step_index
        t_ns = msgs.sim_time_ns(res.time_s)
        control = self._gate is not None and self._gate.is_control_step(k)
        if force_publish or control or k % self._publish_every == 0:
            self._publish_fast(res, t_ns, keep=control)
        if self._profile_every and k % self._profile_every == 0:
            self._publish_profile(t_ns)
        if breach is not None:           # (this step published and recorded: the last state shows the breach)
            self._stop_on_breach(breach)
            return
        if self._run_mode != 'continuous' and sim.finished:
            self._end_of_pass()
            return
        if control and not force_publish:
            self._lockstep_run.begin_wait(t_ns, self._now_s(), self._controlled())

    def _on_base_motion(self, i: int, state) -> None:
        """A roof state (command_intake.RoofState) for pantograph i, taken before a step: held for the steps
        (base_motion_input.py) and recorded as a command is; in lockstep only the awaited answer."""
        if not self._base_motion.take(i, state, self.sim.time_s, self._gate):
            return
        self._base_live = True
        if self._recording is not None and self._recording.active:
            self._recording.write(self._base_topics[i], state.data, msgs.sim_time_ns(self.sim.time_s), state.stamp_ns)
        if self._gate is not None and self._lockstep_run.answered(self._now_s()) and not self._stepping:
            self._advance(self._now_s())

    def _publish_fast(self, res, t_ns: int, keep: bool = False) -> None:
        # Fast path: every message is serialized once, into a template (fast_cdr.py), and the same CDR bytes
        # are published (rclpy's Publisher.publish takes bytes) and recorded: no message objects, no second
        # serialization for the recording.
        rec = self._recording if self._recording is not None and self._recording.active else None
        sent = []
        if self.params.publish_clock:
            sent.append((self._clock_pub, self._clock_topic, self._clock_cdr.serialize(t_ns)))
        cdrs = self._sample_cdrs
        stamp = msgs.stamp(t_ns) if cdrs is None else None
        for i, (pubs, sample) in enumerate(zip(self._pub_topics, res.pantographs)):
            if cdrs is not None:
                data = cdrs[i].serialize(t_ns, sample)
            else:
                data = {topic: serialize_message(msg) for topic, msg in self._builders[i].build(stamp, sample).items()}
            for topic in msgs.FAST_TOPIC_TYPES:
                pub, name = pubs[topic]
                sent.append((pub, name, data[topic]))
        for pub, _, data in sent:
            pub.publish(data)
        if rec is not None:
            topics = self._fast_record_topics[bool(self.params.publish_clock)]
            rec.write_many(topics, [data for _, _, data in sent], t_ns)
        if keep:
            self._last_control_msgs = [(pub, data) for pub, _, data in sent]

    def _publish_profile(self, t_ns: int) -> None:
        data = self._profile_serializer.serialize(t_ns, self.sim.wire_profile())   # see wire_profile_cdr.py
        self._profile_pub.publish(data)
        if self._recording is not None and self._recording.active:
            self._recording.write(self._profile_topic, data, t_ns)
        if self._dropper_forces_on:
            self._publish_dropper_forces(t_ns)

    def _publish_dropper_forces(self, t_ns: int) -> None:
        """The droppers within a span of a pantograph: one name each (dropper_<index along the line>), the
        position along the line [m] in `position`, the force [N] (0 when slack) in `effort`."""
        sim = self.sim
        near = sim.droppers_near(self._cfg.line.span_length_m)
        msg = JointState()
        msg.header.stamp = msgs.stamp(t_ns)
        msg.header.frame_id = 'catenary'
        msg.name = [f'dropper_{j}' for j in near.tolist()]
        msg.position = sim.dropper_positions_m[near].tolist()
        msg.effort = sim.dropper_forces()[near].tolist()
        data = serialize_message(msg)
        self._dropper_pub.publish(data)
        if self._recording is not None and self._recording.active:
            self._recording.write(self._dropper_topic, data, t_ns)

    def _end_of_pass(self) -> None:
        stats = self.sim.statistics()
        self._final_stats = stats
        for line in diag.pass_summary(self.sim.pantograph_names, stats, self.sim.step_index, self.sim.time_s,
                                      self._rtf.overall()):
            self.get_logger().info(line)
        if self._gate is not None:
            self._gate.cancel()
            self.get_logger().info(self._lockstep_run.summary())
        self._set_state('finished', 'end of the line')
        self._close_recording()
        if self._run_mode == 'loop':
            self._restart('loop: next pass')
            return
        self._finished = True
        self._rtf.pause(self._now_s())
        if self.params.exit_at_end:
            self.get_logger().info('single run finished: exiting (exit_at_end)')
            self.exit_requested = True
            self.exit_code = 0
        else:
            self.get_logger().info('single run finished: idle (call the reset service to run again)')

    def _stop_on_breach(self, breach: str) -> None:
        """The state guard found an impossible state: no further step until a reset; the recording is closed
        complete up to here; exit_at_end exits with status 1."""
        self._failure = breach
        self._finished = True
        self._rtf.pause(self._now_s())
        self.get_logger().error(f'state guard: {breach}: stopped (call the reset service to run again)')
        self._set_state('failed', f'state guard: {breach}')     # before the recording closes: it is recorded
        self._close_recording()
        if self.params.exit_at_end:
            self.exit_requested = True
            self.exit_code = 1

    def _restart(self, reason: str) -> Optional[str]:
        """Reset to t = 0 (new recording file). Returns an error text, or None on success."""
        self._close_recording()
        cfg = self._pending_cfg or self._cfg
        on_reset_changed = self._pending_cfg is not None or any(
            getattr(self.params, name) != self._active_on_reset.get(name) for name in self._active_on_reset)
        try:
            if on_reset_changed:
                self._build_run(cfg)
            else:
                self.sim.reset()
                self._begin_run()
        except StartupError as exc:
            self.get_logger().error(f'reset failed: {exc}')
            return str(exc)
        self._pending_cfg = None
        self._remember_on_reset()
        if self._recording is not None and self._recording.failed:   # asked for, not happening: not a success
            return f'back to t = 0, but not recording: {self._recording.failure}'
        self.get_logger().info(f'{reason}: back to t = 0'
                               + (f', recording to {self._recording.recorder.path}'
                                  if self._recording is not None and self._recording.active else ''))
        return None

    def _remember_on_reset(self) -> None:
        self._active_on_reset = {name: getattr(self.params, name) for name, spec in SIM_PARAMETERS.items()
                                 if spec.applies != LIVE}

    # ==========================================================================================================
    # lockstep
    # ==========================================================================================================
    def _controlled(self) -> list[LockstepInput]:
        """The inputs with a publisher (matched) right now: actuators with a controller, roofs with a vehicle
        model."""
        return connected_inputs([w.connected for w in self._watches], [w.connected for w in self._base_watches])

    def _on_controller_connected(self, i, connected: bool) -> None:
        """The graph changed (actuator_watch.py): the last publisher on input i (pantograph i's actuator, or a
        LockstepInput) left, or one came."""
        if self._lockstep_run is not None:
            self._lockstep_run.controller_changed(i, connected, self._now_s(), self.sim.time_s)

    @property
    def _lockstep_starting(self) -> bool:
        return self._lockstep_run is not None and self._lockstep_run.starting

    def _check_lockstep_start(self, now: float) -> bool:
        """Before the first step: wait until a controller is connected both ways (or the start timeout)."""
        ready = [i for i in self._controlled()
                 if self._pubs[i.pantograph][msgs.CONTACT_FORCE].get_subscription_count() > 0]
        if not self._lockstep_run.ready_to_start(now, ready, len({i.pantograph for i in ready}) == len(self._pubs),
                                                 self.params.lockstep_start_timeout_s,
                                                 self._actuator_topics + self._base_topics):
            return False
        self._pacer.restart(now)
        self._rtf.start(now)
        if not self._paused:
            self._set_state('stepping', 'controller connected' if ready else 'no controller')
        return True

    def _set_state(self, state: str, reason: str) -> None:
        """Publish the sim's state on its latched topic (sim_state.py) when it changes; recorded too."""
        t_ns = msgs.sim_time_ns(self.sim.time_s)
        data = self._sim_state.set(msgs.stamp(t_ns), state, self._run_number, self.sim.time_s, self.sim.step_index,
                                   reason)
        if data is not None and self._recording is not None and self._recording.active:
            self._recording.write(self._sim_state.topic, data, t_ns)

    def _republish_control_step(self) -> None:
        for pub, msg in self._last_control_msgs:
            pub.publish(msg)

    # ==========================================================================================================
    # commands
    # ==========================================================================================================
    def _on_command(self, i: int, cmd) -> None:
        """One command (command_intake.Command: stamp, force, CDR bytes) on pantograph i's actuator input."""
        sim_s = self.sim.time_s
        now_ns = msgs.sim_time_ns(sim_s)
        stamp_ns = cmd.stamp_ns
        boundary = self._boundaries[i]
        if boundary.from_old_run(stamp_ns, now_ns):      # answers a state from before the reset: dropped
            if boundary.from_before_reset_this_run == 1:   # (expected once per reset with a running controller)
                self.get_logger().info(f'{self.sim.pantograph_names[i]}: command stamped {stamp_ns * 1e-9:.6f} s '
                                       f'answers a state from before the reset (now t = {sim_s:.6f} s): dropped, '
                                       'and any more of them (commands_from_before_reset in /diagnostics)')
            return
        first = boundary.note(cmd.force_n, stamp_ns, sim_s, self.sim.step_index)
        if first is not None:
            self.get_logger().info(first.describe(self.sim.pantograph_names[i], self._run_number,
                                                  lockstep=self._gate is not None))
        recording = self._recording if self._recording is not None and self._recording.active else None
        act = self._actuators[i]
        if self._gate is not None:
            if not self._gate.offer(i, stamp_ns):
                act.note_ignored()
                return
            # Only the applied answers are recorded in lockstep: the others arrive at moments that depend on
            # timing (answers to the states between control steps), the applied ones at the awaited instant.
            if recording is not None:
                recording.write(self._actuator_topics[i], cmd.data, now_ns, stamp_ns)
            status = act.receive(cmd.force_n, sim_s)
            run_due = self._lockstep_run.answered(self._now_s())   # the lockstep wait is over
        else:
            if recording is not None:
                recording.write(self._actuator_topics[i], cmd.data, now_ns, stamp_ns)
            status = act.receive(cmd.force_n, sim_s)
            # A step already due runs now, with this command, instead of at the next tick: up to one tick period
            # less command-to-effect latency (only due steps run: the schedule does not move).
            run_due = self._pacer.rtf > 0.0 and not self._anchor_at_first_tick
        if run_due and not self._stepping:     # (taken inside a step: that step goes on by itself)
            self._advance(self._now_s())
        if status == REJECTED:
            self._warn(f'reject{i}', f'{self.sim.pantograph_names[i]}: non-finite actuator command rejected '
                       f'({act.counters.rejected_nonfinite} so far); holding the previous one')

    # ==========================================================================================================
    # services
    # ==========================================================================================================
    def _on_reset(self, request, response):
        error = self._restart('reset')
        response.success = error is None
        response.message = 'reset to t = 0' if error is None else f'reset failed: {error}'
        return response

    def _on_pause(self, request, response):
        now = self._now_s()
        if request.data:
            if not self._paused:
                self._paused = True
                self._rtf.pause(now)
                if not self._finished:
                    self._set_state('paused', 'pause service')
            response.message = f'paused at t = {self.sim.time_s:.6f} s'
        else:
            if self._paused:
                self._paused = False
                self._pacer.restart(now)
                if not self._finished and not self._lockstep_starting:
                    self._rtf.resume(now)
                if not self._finished:
                    self._set_state('waiting' if self._lockstep_starting else 'stepping', 'pause service')
            response.message = f'running from t = {self.sim.time_s:.6f} s'
        response.success = True
        return response

    def _on_step(self, request, response):
        if not self._paused:
            response.success = False
            response.message = 'not paused: pause first (service pause, data: true), then step'
            return response
        if self._finished:
            response.success = False
            response.message = 'the single run is finished: call reset to start again'
            return response
        if self._lockstep_run is not None:
            self._lockstep_run.manual_step()     # a manual step uses the held commands
        self._step_once(force_publish=True)
        self._rtf.update(self._now_s(), self.sim.dt)
        response.success = True
        response.message = f'stepped to t = {self.sim.time_s:.6f} s'
        return response

    # ==========================================================================================================
    # parameters
    # ==========================================================================================================
    def _validate_parameters(self, params) -> SetParametersResult:
        reason, candidate = refusal(SIM_PARAMETERS, {p.name: p.value for p in params}, self._cfg, self._pending_cfg)
        if candidate is not None:
            self._candidate_cfg = candidate     # used from the next reset once the change is applied
        if reason is not None:
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        parts = LiveParts(self.sim, self._pacer, self._actuators, self._gate, self._update_rates,
                          self._set_diagnostics_rate, self.get_logger())
        apply_changes(SIM_PARAMETERS, [(param.name, param.value) for param in params], parts, self._now_s(),
                      self._store_parameter)

    def _store_parameter(self, name: str, value) -> None:
        self.params = self.params.changed(name, value)
        if name == 'config_file':
            self._pending_cfg = self._candidate_cfg     # loaded (checked) by _validate_parameters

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

    def _state_text(self) -> str:
        if self._failure is not None:
            return 'failed'
        if self._finished:
            return 'finished'
        if self._paused:
            return 'paused'
        if self._lockstep_starting:
            return 'waiting for a controller (lockstep)'
        if self._gate is not None and self._gate.waiting:
            return 'running (lockstep)'
        return 'running'

    def _publish_diagnostics(self) -> None:
        for i, topic in enumerate(self._actuator_topics):
            for who in self._wrong_type_commands.new(self, topic):
                self.get_logger().warning(f'{topic}: publisher {who} has the wrong type (the node takes '
                                          'geometry_msgs/msg/WrenchStamped): none of its messages arrive')
        t_ns = msgs.sim_time_ns(self.sim.time_s)
        msg = self._diagnostics.build(
            msgs.stamp(t_ns), now_s=self._now_s(), state=self._state_text(), run_mode=self._run_mode,
            model=self._cfg.name, sim=self.sim, rtf_requested=self.params.real_time_factor, rtf=self._rtf,
            lockstep=self._lockstep, pacer=self._pacer, publish_every=self._publish_every,
            tick_period_s=self._tick_period_s, gate=self._gate, loop_stats=self._loop_stats,
            realtime=self._realtime.describe(), recording=self._recording, failure=self._failure,
            final_stats=self._final_stats, last_res=self._last_res, pantographs=self._diagnosed_pantographs)
        data = serialize_message(msg)
        self._diag_pub.publish(data)
        if self._recording is not None and self._recording.active:
            self._recording.write(self._diag_topic, data, t_ns)

    # ==========================================================================================================
    def destroy_node(self) -> None:
        # The QoS event handlers hold the subscriptions' handles and so the node's: without closing them first,
        # rcl keeps the node and its /rosout publisher, and what close() logs after a signal fails to publish.
        for watch in self._watches + self._base_watches:
            watch.close()
        super().destroy_node()

    def close(self) -> None:
        """Finish the recording and write the stats file (SIGINT/SIGTERM, exit): safe to call more than once."""
        if self._recording is not None:
            self._close_recording()
        self._write_stats_file()
        notices.hide(self._core_log)

    def loop_figures(self) -> dict:
        """What `stats_file` holds (docs/node.md, "Loop timing")."""
        now = self._now_s()
        figures = {
            'model': self._cfg.name, 'run_mode': self._run_mode, 'time_step_s': self.sim.dt,
            'real_time_factor_requested': self.params.real_time_factor,
            'real_time_factor_achieved_overall': self._rtf.overall(),
            'run_number': self._run_number, 'sim_time_s': self.sim.time_s, 'steps': self.sim.step_index,
            'node_wall_s': now - self._node_started_wall_s, 'late_ticks': self._pacer.late_ticks,
            'schedule_rebases': self._pacer.rebases, 'lockstep': self._lockstep,
            'publish_every_steps': self._publish_every,
            'max_rss_mb': peak_rss_mb(),
        }
        figures.update(self._realtime.describe())
        figures.update(self._loop_stats.as_dict())
        figures['recording'] = self._recording.stats() if self._recording is not None else {'recording': 'off'}
        if self._recording is not None:
            figures['recording']['files'] = list(self._recording.files)
        return figures

    def _write_stats_file(self) -> None:
        path = self.params.stats_file or ''
        if not path or getattr(self, '_stats_written', False):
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
