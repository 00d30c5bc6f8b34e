"""The sim node's stepping: what a tick of its loop does, and one physics step. The hot path.

A tick runs the steps the schedule wants (pacing.py: catch-up, several per tick), until the tick's time budget,
a lockstep wait or the end of the pass; before the first step of a lockstep run it waits for controllers, and
during a wait it checks the timeouts (lockstep.py). A step takes the commands that reached the node since the
last one, applies the held inputs (pantograph_inputs.py), steps the simulation, checks the state guard and
publishes (step_publisher.py). What ends a run is the run lifecycle's (`on_breach`, `on_end_of_pass`), as is
the state topic (`set_state`).
"""
from __future__ import annotations

import time
from typing import Callable, Optional

from catenary_ros.nodes.loop_stats import LoopStats
from catenary_ros.nodes.messages import sim_time_ns
from catenary_ros.nodes.pacing import Pacer, RtfMeter
from catenary_ros.nodes.parameters import publish_every_steps

#: Longest a tick keeps stepping before it returns to the loop (services, commands, diagnostics stay
#: responsive even when real_time_factor is 0 or the loop is overloaded).
TICK_BUDGET_S = 0.01


class Stepper:
    """The stepping of the current run. `settings.params` is the node's current SimParameters, `clock()` the
    node's monotonic clock [s], `context` rclpy's (a signal shuts it down); `inputs` and `publisher` are the
    node's PantographInputs and StepPublisher."""

    def __init__(self, settings, inputs, publisher, clock: Callable[[], float], context, *,
                 on_breach: Callable[[str], None], on_end_of_pass: Callable[[], None],
                 set_state: Callable[[str, str], None]):
        self._settings = settings
        self._inputs = inputs
        self._publisher = publisher
        self._clock = clock
        self._context = context
        self._on_breach = on_breach
        self._on_end_of_pass = on_end_of_pass
        self._set_state = set_state
        self.sim = None
        self._guard = None
        self.gate = None                 # LockstepGate or None
        self.lockstep_run = None         # LockstepRun or None
        self._continuous = False
        self.pacer: Optional[Pacer] = None
        self.rtf = RtfMeter()
        self.loop_stats: Optional[LoopStats] = None
        self.tick_period_s = 0.0
        self.publish_every = 1
        self.profile_every = 0
        self.run_number = 0
        self.paused = False
        self.finished = False
        self.last_res = None
        self.anchor_at_first_tick = True
        self._stepping = False

    # -- a new model, a new run ------------------------------------------------------------------------------------
    def new_model(self, sim, guard, gate, lockstep_run, run_mode: str) -> None:
        """Step `sim` (checked by `guard`, core/guard.py), with a new schedule from the current parameters."""
        p = self._settings.params
        self.sim, self._guard, self.gate, self.lockstep_run = sim, guard, gate, lockstep_run
        self._continuous = run_mode == 'continuous'
        self.update_rates()
        self.tick_period_s = p.tick_period_s
        self.pacer = Pacer(sim.dt, p.real_time_factor, self.tick_period_s, p.max_catch_up_s)
        if self.loop_stats is None:
            self.loop_stats = LoopStats(self.tick_period_s)   # kept over resets: figures of the node's life
        self.loop_stats.tick_period_s = self.tick_period_s
        self.loop_stats.interrupted()

    def update_rates(self) -> None:
        """Publish and profile decimation from the current parameters."""
        p, dt = self._settings.params, self.sim.dt
        self.publish_every = publish_every_steps(p.publish_rate_hz, dt)
        rate = p.profile_rate_hz
        self.profile_every = publish_every_steps(rate, dt) if rate > 0.0 else 0

    def new_run(self, run_number: int, now: float) -> None:
        """A run at t = 0: not paused, no lockstep wait, fresh pacing, anchored again at the first tick."""
        self.run_number = run_number
        self.paused = False
        self.finished = False
        self.last_res = None
        if self.lockstep_run is not None:
            self.lockstep_run.restart(now)
        self.pacer.restart(now)
        self.rtf = RtfMeter()
        if not self.lockstep_starting:
            self.rtf.start(now)
        # The schedule is anchored again at the run's first tick: the time from here to the first spin (the
        # executor starting up, at launch) is not the run's lateness.
        self.anchor_at_first_tick = True

    @property
    def lockstep_starting(self) -> bool:
        return self.lockstep_run is not None and self.lockstep_run.starting

    # -- pause, step, stop -----------------------------------------------------------------------------------------
    def pause(self, now: float) -> bool:
        """Stop time; False if already paused."""
        if self.paused:
            return False
        self.paused = True
        self.rtf.pause(now)
        return True

    def resume(self, now: float) -> bool:
        """Time runs again from now; False if not paused."""
        if not self.paused:
            return False
        self.paused = False
        self.pacer.restart(now)
        if not self.finished and not self.lockstep_starting:
            self.rtf.resume(now)
        return True

    def manual_step(self) -> None:
        """One step while paused (the step service): published whatever the rate, with the held commands."""
        if self.lockstep_run is not None:
            self.lockstep_run.manual_step()
        self.step_once(force_publish=True)
        self.rtf.update(self._clock(), self.sim.dt)

    def stop(self, now: float) -> None:
        """No further step in this run (a single pass is over, or the state guard stopped it)."""
        self.finished = True
        self.rtf.pause(now)

    # -- ticks and steps -------------------------------------------------------------------------------------------
    def on_tick(self, until_next_s: Optional[float] = None) -> None:
        """A tick of the loop; the next one is due in until_next_s."""
        now = self._clock()
        if self.pacer.rtf > 0.0:       # as fast as possible, ticks have no schedule to be late for
            self.loop_stats.tick_started(now, until_next_s)
        else:
            self.loop_stats.interrupted()
        if self.anchor_at_first_tick:
            self.anchor_at_first_tick = False
            if not (self.paused or self.lockstep_starting or self.rtf.overall()):
                self.pacer.restart(now)
                self.rtf = RtfMeter()
                self.rtf.start(now)
        if self.paused or self.finished:
            return
        if self.lockstep_starting and not self._check_lockstep_start(now):
            return
        gate = self.gate
        if gate is not None and gate.waiting:
            self.lockstep_run.check_wait(now, self._settings.params.lockstep_start_timeout_s,
                                         self._publisher.republish_control_step)
            if gate.waiting:
                return
        self.advance(now)

    def run_due(self, lockstep_answered: Optional[bool]) -> None:
        """A command was just held. Outside lockstep (`lockstep_answered` None) a step already due runs now, with
        it, instead of at the next tick: up to one tick period less command-to-effect latency (only due steps
        run: the schedule does not move). In lockstep the run goes on once the awaited answers are in."""
        if lockstep_answered is None:
            due = self.pacer.rtf > 0.0 and not self.anchor_at_first_tick
        else:
            due = lockstep_answered
        if due and not self._stepping:     # (taken inside a step: that step goes on by itself)
            self.advance(self._clock())

    def advance(self, now: float) -> None:
        """Run the steps the schedule wants now, until the tick budget, a lockstep wait or the end of the pass."""
        if self.paused or self.finished or self.lockstep_starting:
            return
        due = self.pacer.steps_due(now)
        done = 0
        deadline = now + TICK_BUDGET_S
        gate = self.gate
        context = self._context
        run = self.run_number
        pacer, stats = self.pacer, (self.loop_stats if gate is None else None)
        while done < due:
            if not context.ok():       # SIGINT/SIGTERM shut rclpy down meanwhile: publishing would fail
                break
            self.step_once()
            done += 1
            if stats is not None:
                stats.step_done(time.monotonic(), pacer.step_due_s(done))
            if self.run_number != run:
                return                 # loop mode restarted the run: the new run's schedule starts from now
            if self.finished or (gate is not None and gate.waiting):
                break
            if time.monotonic() > deadline:
                break
        end = time.monotonic()
        # Waiting for a lockstep answer is the protocol, not an overload: no late tick for it.
        self.pacer.tick_done(done, end, count_late=gate is None)
        if done:
            self.rtf.update(end, done * self.sim.dt)

    def step_once(self, force_publish: bool = False) -> None:
        sim, inputs = self.sim, self._inputs
        # Commands that reached the node since the last step, taken now rather than after the whole tick: a
        # command received before step k acts in step k (see docs/node.md, "Actuator commands").
        self._stepping = True
        try:
            inputs.take_messages()
        finally:
            self._stepping = False
        res = sim.step(inputs.for_step(sim, sim.time_s))
        self.last_res = res
        breach = self._guard.check(res)
        k = res.step_index
        t_ns = sim_time_ns(res.time_s)
        control = self.gate is not None and self.gate.is_control_step(k)
        if force_publish or control or k % self.publish_every == 0:
            self._publisher.publish_fast(res, t_ns, keep=control)
        if self.profile_every and k % self.profile_every == 0:
            self._publisher.publish_profile(t_ns)
        if breach is not None:           # (this step published and recorded: the last state shows the breach)
            self._on_breach(breach)
            return
        if not self._continuous and sim.finished:
            self._on_end_of_pass()
            return
        if control and not force_publish:
            self.lockstep_run.begin_wait(t_ns, self._clock(), inputs.controlled())

    def _check_lockstep_start(self, now: float) -> bool:
        """Before the first step: wait until a controller is connected both ways (or the start timeout)."""
        inputs, publisher = self._inputs, self._publisher
        ready = [i for i in inputs.controlled() if publisher.contact_force_subscribers(i.pantograph) > 0]
        everyone = len({i.pantograph for i in ready}) == len(self.sim.pantograph_names)
        if not self.lockstep_run.ready_to_start(now, ready, everyone, self._settings.params.lockstep_start_timeout_s,
                                                inputs.input_topics):
            return False
        self.pacer.restart(now)
        self.rtf.start(now)
        if not self.paused:
            self._set_state('stepping', 'controller connected' if ready else 'no controller')
        return True
