"""The roof inputs of a model's pantographs (nodes/base_motion_input.py, BaseMotionInputs), with a stand-in
simulation: what reaches the core before a step, the warnings, and what lockstep lets through."""
from catenary_ros.nodes.base_motion_input import BaseMotionInputs
from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepGate, LockstepInput


class Sim:
    def __init__(self):
        self.base = {}

    def set_base_state(self, i, z_m=None, z_dot_mps=None):
        self.base[i] = None if z_m is None else (z_m, z_dot_mps)


def test_held_states_reach_the_core_until_stale_and_bad_messages_are_warned():
    warned = []
    inputs = BaseMotionInputs(['front', 'rear'], 0.1, lambda key, text: warned.append((key, text)))
    sim = Sim()
    assert inputs.receive(0, [0.01], [0.2], 0.0)
    assert not inputs.receive(1, [], [], 0.0)
    assert warned == [('base1', 'rear: base_motion message without a position: ignored')]
    assert inputs.receive(1, [float('nan')], [], 0.0)          # rejected, held nothing: still a message
    assert warned[-1][0] == 'base1' and 'non-finite' in warned[-1][1]
    inputs.apply(sim, 0.05)
    assert sim.base == {0: (0.01, 0.2), 1: None}
    inputs.apply(sim, 0.2)
    assert sim.base == {0: None, 1: None}
    assert warned[-1][0] == 'base_stale0' and 'front: base_motion is stale' in warned[-1][1]
    inputs.receive(0, [0.02], [], 0.3)
    inputs.clear(sim)
    inputs.apply(sim, 0.31)
    assert sim.base == {0: None, 1: None}


class Roof:
    """What take() reads of a taken message (command_intake.RoofState)."""

    def __init__(self, stamp_ns, z_m, z_dot_mps=0.0):
        self.stamp_ns, self.position, self.velocity = stamp_ns, (z_m,), (z_dot_mps,)


def test_in_lockstep_only_the_answer_to_the_awaited_state_is_held_the_others_are_counted():
    inputs = BaseMotionInputs(['front', 'rear'], 0.1, lambda key, text: None)
    gate, sim = LockstepGate(1, 0.5), Sim()
    assert not inputs.take(0, Roof(1_000_000, 0.01), 0.001, gate)      # no wait: not applied
    gate.begin(2_000_000, 0.0, [LockstepInput(0, BASE_MOTION), LockstepInput(1, BASE_MOTION)])
    assert not inputs.take(0, Roof(1_000_000, 0.02), 0.002, gate)      # answers an older state
    assert inputs.take(0, Roof(2_000_000, 0.03, 0.4), 0.002, gate)
    assert not inputs.take(0, Roof(2_000_000, 0.04), 0.002, gate)      # a second answer
    assert inputs.counters(0) == {'base_motion_received': 1, 'base_motion_rejected_nonfinite': 0,
                                  'base_motion_stale_events': 0, 'base_motion_lockstep_ignored': 3}
    inputs.apply(sim, 0.002)
    assert sim.base == {0: (0.03, 0.4), 1: None} and gate.waiting        # the rear roof has not answered
    assert inputs.take(1, Roof(2_000_000, 0.05), 0.002, gate) and gate.answered(0.1)
    assert inputs.take(0, Roof(0, 0.06), 0.003)                          # free-running: every message is held
    inputs.apply(sim, 0.003)
    assert sim.base == {0: (0.06, 0.0), 1: (0.05, 0.0)}
