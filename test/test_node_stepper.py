"""The sim node's stepping (catenary_ros/nodes/stepper.py) on its own: a hand-driven clock, a stand-in simulation,
inputs and publisher; real pacing and lockstep logic."""
from __future__ import annotations

from types import SimpleNamespace

import pytest

pytest.importorskip('rclpy')

from catenary_ros.nodes import stepper as stepper_module  # noqa: E402
from catenary_ros.nodes.lockstep import LockstepGate, LockstepInput, LockstepRun  # noqa: E402
from catenary_ros.nodes.stepper import Stepper  # noqa: E402

DT = 0.001


class FakeSim:
    pantograph_names = ('p',)

    def __init__(self, steps_in_pass: int = 10_000):
        self.dt, self.time_s, self.step_index = DT, 0.0, 0
        self.steps_in_pass = steps_in_pass
        self.forces = []

    def step(self, forces):
        self.forces.append(list(forces))
        self.step_index += 1
        self.time_s = self.step_index * self.dt
        return SimpleNamespace(step_index=self.step_index, time_s=self.time_s, pantographs=())

    @property
    def finished(self) -> bool:
        return self.step_index >= self.steps_in_pass


class FakeGuard:
    def __init__(self, breach_at: int | None = None):
        self.breach_at = breach_at

    def check(self, res):
        return 'impossible state' if res.step_index == self.breach_at else None


class FakeInputs:
    input_topics = ['/p/pantograph/actuator_force']

    def __init__(self):
        self.taken = 0
        self.connected = [LockstepInput(0)]
        self.on_take = None       # called while the stepper takes the commands of a step

    def take_messages(self):
        self.taken += 1
        if self.on_take is not None:
            self.on_take()
        return False

    def for_step(self, sim, t_s):
        return [float(sim.step_index)]

    def controlled(self):
        return list(self.connected)


class FakePublisher:
    def __init__(self):
        self.fast, self.profiles, self.republished = [], [], 0

    def publish_fast(self, res, t_ns, keep=False):
        self.fast.append((res.step_index, t_ns, keep))

    def publish_profile(self, t_ns):
        self.profiles.append(t_ns)

    def republish_control_step(self):
        self.republished += 1

    def contact_force_subscribers(self, i):
        return 1


class Harness:
    """A Stepper with its stand-ins; `now` is the clock [s], also the wall clock the stepper reads between the
    steps of a tick (its budget), each of those reads taking `read_cost_s`."""

    def __init__(self, monkeypatch, *, rtf=1.0, publish_rate_hz=1000.0, profile_rate_hz=0.0, run_mode='single',
                 steps_in_pass=10_000, breach_at=None, lockstep=False, control_period_steps=2):
        self.now = 100.0
        self.read_cost_s = 0.0
        monkeypatch.setattr(stepper_module, 'time', SimpleNamespace(monotonic=self._wall))
        self.params = SimpleNamespace(publish_rate_hz=publish_rate_hz, profile_rate_hz=profile_rate_hz,
                                      tick_period_s=0.002, real_time_factor=rtf, max_catch_up_s=0.1,
                                      lockstep_start_timeout_s=5.0)
        self.sim, self.inputs, self.publisher = FakeSim(steps_in_pass), FakeInputs(), FakePublisher()
        self.breaches, self.ends, self.states = [], [], []
        self.stepper = Stepper(self, self.inputs, self.publisher, lambda: self.now, SimpleNamespace(ok=lambda: True),
                               on_breach=self._breach, on_end_of_pass=self._end,
                               set_state=lambda state, reason: self.states.append(state))
        gate = LockstepGate(control_period_steps, timeout_s=1.0) if lockstep else None
        run = LockstepRun(gate, self.sim.pantograph_names, SimpleNamespace(warning=print, info=print, error=print),
                          lambda key, text: None) if lockstep else None
        self.stepper.new_model(self.sim, FakeGuard(breach_at), gate, run, run_mode)
        self.stepper.new_run(1, self.now)

    def _wall(self) -> float:
        self.now += self.read_cost_s
        return self.now

    def _breach(self, breach):      # what the run lifecycle does
        self.breaches.append(breach)
        self.stepper.stop(self.now)

    def _end(self):
        self.ends.append(self.sim.step_index)
        self.stepper.stop(self.now)

    def tick(self, after_s: float = 0.0):
        self.now += after_s
        self.stepper.on_tick(0.002)


def test_each_tick_runs_the_steps_due_and_publishes_at_the_rate(monkeypatch):
    h = Harness(monkeypatch, publish_rate_hz=250.0, profile_rate_hz=100.0)
    h.tick()                                  # anchors the schedule, runs the step whose period begins now
    assert h.sim.step_index == 1
    h.tick(0.0099)                            # 9 more periods have begun
    assert h.sim.step_index == 10
    assert [k for k, _, _ in h.publisher.fast] == [4, 8]             # every 4th step at 250 Hz
    assert h.publisher.profiles == [10_000_000]                       # every 10th, stamped with its time
    assert h.inputs.taken == 10                                       # the commands taken before each step
    assert h.sim.forces[-1] == [9.0]                                  # the inputs of that step applied


def test_a_tick_stops_at_its_budget_and_the_next_catches_up(monkeypatch):
    h = Harness(monkeypatch)
    h.tick()
    h.read_cost_s = 0.002                     # two reads a step: each step takes 4 ms
    h.tick(0.02)                              # 20 due, the 10 ms budget allows 3
    assert h.sim.step_index == 1 + 3
    h.tick(0.0)
    assert h.sim.step_index == 1 + 6          # 3 more of the backlog, at once
    assert h.stepper.pacer.late_ticks == 2


def test_a_breach_and_the_end_of_a_pass_end_the_stepping(monkeypatch):
    h = Harness(monkeypatch, breach_at=5)
    h.tick()
    h.tick(0.02)
    assert h.breaches == ['impossible state'] and h.sim.step_index == 5
    assert h.publisher.fast[-1][0] == 5       # the breached step is still published
    h.tick(1.0)
    assert h.sim.step_index == 5              # finished: no step until a new run
    single = Harness(monkeypatch, steps_in_pass=7)
    single.tick()
    single.tick(0.02)
    assert single.ends == [7] and single.sim.step_index == 7
    continuous = Harness(monkeypatch, steps_in_pass=7, run_mode='continuous')
    continuous.tick()
    continuous.tick(0.02)
    assert not continuous.ends and continuous.sim.step_index == 21


def test_a_command_runs_the_due_steps_at_once_but_not_inside_a_step(monkeypatch):
    h = Harness(monkeypatch)
    h.stepper.run_due(None)                   # before the first tick: the schedule is not anchored yet
    assert h.sim.step_index == 0
    h.tick()
    h.now += 0.0025                           # two more periods have begun
    h.stepper.run_due(None)
    assert h.sim.step_index == 3
    h.now += 0.001
    h.inputs.on_take = lambda: h.stepper.run_due(None)   # a command taken by the step itself
    h.tick()
    assert h.sim.step_index == 4              # that step goes on by itself, nothing more


def test_lockstep_waits_at_a_control_step_until_the_answer(monkeypatch):
    h = Harness(monkeypatch, lockstep=True, control_period_steps=2)
    h.tick()                                  # the controller is connected both ways: the run starts
    assert h.states == ['stepping'] and h.sim.step_index == 1
    h.tick(0.001)
    assert h.publisher.fast[-1] == (2, 2_000_000, True)          # the control step, kept to be re-sent
    h.tick(0.01)
    assert h.sim.step_index == 2              # waiting for the answer to t = 2 ms, though 10 steps are due
    assert h.stepper.gate.offer(0, 2_000_000)
    h.stepper.run_due(h.stepper.lockstep_run.answered(h.now))
    assert h.sim.step_index == 4              # the next control period ran at once, up to its wait


def test_pause_holds_time_and_a_manual_step_publishes(monkeypatch):
    h = Harness(monkeypatch, publish_rate_hz=100.0)
    h.tick()
    assert h.stepper.pause(h.now) and not h.stepper.pause(h.now)
    h.tick(0.05)
    assert h.sim.step_index == 1
    h.stepper.manual_step()
    assert h.sim.step_index == 2 and h.publisher.fast[-1][0] == 2   # published whatever the rate
    assert h.stepper.resume(h.now)
    h.tick(0.0)
    assert h.sim.step_index == 3              # the schedule starts again from the resume
