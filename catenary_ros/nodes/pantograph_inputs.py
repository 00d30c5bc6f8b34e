"""What comes into the sim node per pantograph: actuator commands and the roof state.

Actuator commands: a subscription served by the step loop (step_loop.py), taken a bounded number at a time
(command_intake.py), held for the steps (actuator.py), checked across resets (run_boundary.py), their publishers
watched (publisher_watch.py). A command that answers a state from before a reset is dropped; in lockstep only
the awaited answer is applied and recorded; outside lockstep every command is recorded and held. Once a command
is held, `run_due(answered)` lets the stepper run the steps due now (answered: whether it ended a lockstep wait,
None outside lockstep).

The roof state (`pantograph/base_motion`, base_motion_input.py) comes in the same way (the loop takes it, the
same intake, recorded, in lockstep only the awaited answer); its section is below.
"""
from __future__ import annotations

from typing import Callable, Optional

from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from catenary_ros.nodes import messages as msgs
from catenary_ros.nodes.actuator import REJECTED, ActuatorInput
from catenary_ros.nodes.base_motion_input import BaseMotionInputs
from catenary_ros.nodes.command_intake import ACTUATOR_QUEUE_DEPTH, CommandIntake, decode_joint_state
from catenary_ros.nodes.diagnostics import PantographParts
from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepInput, connected_inputs
from catenary_ros.nodes.publisher_watch import NO_DEFAULT_EVENTS, PublisherWatch
from catenary_ros.nodes.run_boundary import RunBoundary
from catenary_ros.nodes.step_loop import StepLoopGroup, taken_by_the_loop


class PantographInputs:
    """The inputs of every pantograph of the model. `settings.params` is the node's current SimParameters,
    `clock()` the node's monotonic clock [s], `warn(key, text)` its throttled warning."""

    def __init__(self, node, settings, clock: Callable[[], float], warn: Callable[[str, str], None],
                 run_due: Callable[[Optional[bool]], None]):
        self._node = node
        self._settings = settings
        self._clock = clock
        self._warn = warn
        self._run_due = run_due
        self._log = node.get_logger()
        self._group = StepLoopGroup()          # the input subscriptions: served by StepLoop, not the executor
        self.subscriptions: list = []          # per pantograph: the actuator subscription
        self.loop_subscriptions: list = []     # every subscription StepLoop serves: actuators, then roofs
        self.actuator_topics: list[str] = []
        self.actuators: list[ActuatorInput] = []
        self._intakes: list[CommandIntake] = []
        self._watches: list[PublisherWatch] = []     # per pantograph: publishers and QoS events of its actuator topic
        self._boundaries: list[RunBoundary] = []    # per pantograph: commands across resets, the first one
        self.diagnosed: list[PantographParts] = []  # what /diagnostics reads of each pantograph
        self._base_motion: Optional[BaseMotionInputs] = None
        self._base_subs: list = []
        self._base_topics: list[str] = []
        self._base_watches: list[PublisherWatch] = []     # per pantograph: publishers of its base_motion topic
        self._base_intakes: list[CommandIntake] = []
        self._base_boundaries: list[RunBoundary] = []    # per pantograph: roof states across resets
        self.base_live = False          # a roof state has been received in this run (else no per-step cost)
        self._sim = None
        self._gate = None
        self._lockstep_run = None
        self.recording = None
        self._run_number = 0

    # -- set-up ----------------------------------------------------------------------------------------------------
    def make_endpoints(self, names) -> None:
        """The subscriptions of each pantograph, under the naming scheme of messages.py (the old ones destroyed)."""
        node, p = self._node, self._settings.params
        self.close()
        for sub in self.subscriptions:
            node.destroy_subscription(sub)
        self._make_base_motion_inputs(names)
        self.subscriptions, self.actuator_topics, self.actuators = [], [], []
        self._watches, self._boundaries = [], []
        self._intakes = [CommandIntake(rest_s=p.tick_period_s) for _ in names]
        for i, name in enumerate(names):
            ns = msgs.pantograph_namespace(names, i)
            sub = node.create_subscription(WrenchStamped, ns + msgs.ACTUATOR_FORCE, taken_by_the_loop,
                                           msgs.qos(ACTUATOR_QUEUE_DEPTH), callback_group=self._group,
                                           event_callbacks=NO_DEFAULT_EVENTS)
            self.subscriptions.append(sub)
            self.actuator_topics.append(sub.topic_name)
            self._watches.append(PublisherWatch(node, sub, i, name, on_connected=self._on_controller_connected))
            self._boundaries.append(RunBoundary())
            self.actuators.append(ActuatorInput(p.actuator_timeout_s, p.max_actuator_force_n))
        self.diagnosed = [PantographParts(name, self.actuator_topics[i], self.actuators[i], self._boundaries[i],
                                          self._watches[i], self._intakes[i], self._base_motion,
                                          self._base_watches[i]) for i, name in enumerate(names)]
        self.loop_subscriptions = self.subscriptions + self._base_subs

    def new_model(self, sim, gate, lockstep_run) -> None:
        """The simulation the inputs act on, its LockstepGate and LockstepRun (None without lockstep)."""
        self._sim, self._gate, self._lockstep_run = sim, gate, lockstep_run

    def new_run(self, run_number: int, old_run_end_ns: Optional[int]) -> None:
        """A run starts (`old_run_end_ns`: where the one before ended, None at start): nothing held."""
        self._run_number = run_number
        for act, boundary in zip(self.actuators, self._boundaries):
            act.clear()
            boundary.new_run(old_run_end_ns)
        for boundary in self._base_boundaries:
            boundary.new_run(old_run_end_ns)
        self._clear_base_motion()

    def channels(self) -> list:
        """Recording channels (topic, type, QoS) of the actuator commands and the roof states."""
        qos = msgs.qos(ACTUATOR_QUEUE_DEPTH)
        return ([(topic, WrenchStamped, qos) for topic in self.actuator_topics]
                + [(topic, JointState, qos) for topic in self._base_topics])

    def close(self) -> None:
        # The QoS event handlers hold the subscriptions' handles and so the node's: closed before the node.
        for watch in self._watches + self._base_watches:
            watch.close()

    # -- commands --------------------------------------------------------------------------------------------------
    def take_messages(self) -> bool:
        """The commands and roof states waiting on the input subscriptions, in arrival order per pantograph, a
        bounded number at a time (command_intake.py); True if more were waiting (a flood: the loop takes more at
        its next tick)."""
        flooded, now = False, self._clock()
        for i, sub in enumerate(self.subscriptions):
            commands, more = self._intakes[i].take(sub, now)
            flooded |= more
            for cmd in commands:
                self.on_command(i, cmd)
        for i, sub in enumerate(self._base_subs):
            states, more = self._base_intakes[i].take(sub, now)
            flooded |= more
            for state in states:
                self._on_base_motion(i, state)
        return flooded

    def on_command(self, i: int, cmd) -> None:
        """One command (command_intake.Command: stamp, force, CDR bytes) on pantograph i's actuator input."""
        sim = self._sim
        sim_s = sim.time_s
        now_ns = msgs.sim_time_ns(sim_s)
        stamp_ns = cmd.stamp_ns
        boundary = self._boundaries[i]
        if boundary.from_old_run(stamp_ns, now_ns):      # answers a state from before the reset: dropped
            if boundary.from_before_reset_this_run == 1:   # (expected once per reset with a running controller)
                self._log.info(f'{sim.pantograph_names[i]}: command stamped {stamp_ns * 1e-9:.6f} s '
                               f'answers a state from before the reset (now t = {sim_s:.6f} s): dropped, '
                               'and any more of them (commands_from_before_reset in /diagnostics)')
            return
        first = boundary.note(cmd.force_n, stamp_ns, sim_s, sim.step_index)
        if first is not None:
            self._log.info(first.describe(sim.pantograph_names[i], self._run_number, lockstep=self._gate is not None))
        recording = self.recording if self.recording is not None and self.recording.active else None
        act = self.actuators[i]
        answered = None
        if self._gate is not None:
            if not self._gate.offer(i, stamp_ns):
                act.note_ignored()
                return
            # Only the applied answers are recorded in lockstep: the others arrive at moments that depend on
            # timing (answers to the states between control steps), the applied ones at the awaited instant.
            if recording is not None:
                recording.write(self.actuator_topics[i], cmd.data, now_ns, stamp_ns)
            status = act.receive(cmd.force_n, sim_s)
            answered = self._lockstep_run.answered(self._clock())   # the lockstep wait is over
        else:
            if recording is not None:
                recording.write(self.actuator_topics[i], cmd.data, now_ns, stamp_ns)
            status = act.receive(cmd.force_n, sim_s)
        self._run_due(answered)
        if status == REJECTED:
            self._warn(f'reject{i}', f'{sim.pantograph_names[i]}: non-finite actuator command rejected '
                       f'({act.counters.rejected_nonfinite} so far); holding the previous one')

    def for_step(self, sim, t_s: float) -> list:
        """Before the step at `t_s`: the actuator force of each pantograph (the held command, 0 once stale), and
        the held roof states handed to the simulation."""
        forces = []
        for i, act in enumerate(self.actuators):
            force, went_stale = act.force_for_step(t_s)
            if went_stale:
                self._warn(f'stale{i}', f'{sim.pantograph_names[i]}: actuator command is stale (no command for '
                           f'more than {act.timeout_s:g} s of simulated time): actuator force back to 0 N')
            forces.append(force)
        if self.base_live:
            self._base_motion.apply(sim, t_s)
        return forces

    def controlled(self) -> list[LockstepInput]:
        """The inputs with a publisher (matched) right now: actuators with a controller, roofs with a vehicle
        model."""
        return connected_inputs([w.connected for w in self._watches], [w.connected for w in self._base_watches])

    @property
    def input_topics(self) -> list[str]:
        """The resolved names of every input a lockstep run may wait for."""
        return self.actuator_topics + self._base_topics

    def _on_controller_connected(self, i, connected: bool) -> None:
        """The graph changed (publisher_watch.py): the last publisher on input i (pantograph i's actuator, or a
        LockstepInput) left, or one came."""
        if self._lockstep_run is not None:
            self._lockstep_run.controller_changed(i, connected, self._clock(), self._sim.time_s)

    # -- the roof state (pantograph/base_motion) -------------------------------------------------------------------
    @property
    def base_motion(self) -> Optional[BaseMotionInputs]:
        """The roof inputs of the model's pantographs (their held states and counts)."""
        return self._base_motion

    def _make_base_motion_inputs(self, names) -> None:
        node = self._node
        for watch in self._base_watches:
            watch.close()
        for sub in self._base_subs:
            node.destroy_subscription(sub)
        self._base_motion = BaseMotionInputs(names, self._settings.params.actuator_timeout_s, self._warn)
        self._base_subs = [node.create_subscription(
            JointState, msgs.pantograph_namespace(names, i) + msgs.BASE_MOTION, taken_by_the_loop,
            msgs.qos(ACTUATOR_QUEUE_DEPTH), callback_group=self._group, event_callbacks=NO_DEFAULT_EVENTS)
            for i in range(len(names))]
        self._base_topics = [sub.topic_name for sub in self._base_subs]
        self._base_watches = [PublisherWatch(node, sub, LockstepInput(i, BASE_MOTION), names[i],
                                            on_connected=self._on_controller_connected, who='a vehicle model',
                                            type_name='sensor_msgs/msg/JointState')
                              for i, sub in enumerate(self._base_subs)]
        self._base_intakes = [CommandIntake(rest_s=self._settings.params.tick_period_s, decode=decode_joint_state)
                              for _ in names]
        self._base_boundaries = [RunBoundary() for _ in names]

    def _on_base_motion(self, i: int, state) -> None:
        """A roof state (command_intake.RoofState) for pantograph i, taken before a step: held for the steps
        (base_motion_input.py) and recorded as a command is; in lockstep only the awaited answer. One that
        answers a state from before a reset is dropped, as a command is (run_boundary.py)."""
        sim = self._sim
        if self._base_boundaries[i].from_old_run(state.stamp_ns, msgs.sim_time_ns(sim.time_s)):
            return
        if not self._base_motion.take(i, state, sim.time_s, self._gate):
            return
        self.base_live = True
        recording = self.recording
        if recording is not None and recording.active:
            recording.write(self._base_topics[i], state.data, msgs.sim_time_ns(sim.time_s), state.stamp_ns)
        if self._gate is not None:
            self._run_due(self._lockstep_run.answered(self._clock()))

    def _clear_base_motion(self) -> None:
        self._base_motion.clear(self._sim)
        self.base_live = False
