"""Two parts of the sim node on their own: the inputs of each pantograph (catenary_ros/nodes/pantograph_inputs.py,
on an in-process rclpy node, the stepper replaced by a list of what it is asked) and the publisher of a step's
results (step_publisher.py, on a stand-in node that keeps what is published)."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path
from types import SimpleNamespace

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock as ClockMsg  # noqa: E402

from catenary_ros.nodes import messages as msgs  # noqa: E402
from catenary_ros.nodes.command_intake import Command, RoofState  # noqa: E402
from catenary_ros.nodes.lockstep import LockstepGate, LockstepRun  # noqa: E402
from catenary_ros.nodes.pantograph_inputs import PantographInputs  # noqa: E402
from catenary_ros.nodes.step_publisher import StepPublisher  # noqa: E402


class FakeRecording:
    active = True

    def __init__(self):
        self.writes, self.steps = [], []

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        self.writes.append((topic, data, log_time_ns, publish_time_ns))

    def write_many(self, topics, datas, log_time_ns):
        self.steps.append((topics, list(datas), log_time_ns))


class FakeSim:
    pantograph_names = ('front', 'rear')

    def __init__(self):
        self.time_s, self.step_index = 0.0, 0
        self.base_states = {}

    def set_base_state(self, i, z_m=None, z_dot_mps=0.0):
        self.base_states[i] = None if z_m is None else (z_m, z_dot_mps)


@pytest.fixture
def inputs():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('pantograph_inputs_test', context=context)
    settings = SimpleNamespace(params=SimpleNamespace(tick_period_s=0.002, actuator_timeout_s=0.05,
                                                      max_actuator_force_n=100.0))
    part = PantographInputs(node, settings, clock=lambda: 5.0, warn=lambda key, text: part.warned.append(key),
                            run_due=lambda answered: part.asked.append(answered))
    part.warned, part.asked = [], []
    part.make_endpoints(FakeSim.pantograph_names)
    part.sim = FakeSim()
    part.new_model(part.sim, None, None)
    part.new_run(1, None)
    part.recording = FakeRecording()
    try:
        yield part
    finally:
        part.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_commands_are_held_recorded_and_ask_for_the_due_steps(inputs):
    assert inputs.actuator_topics == ['/front/pantograph/actuator_force', '/rear/pantograph/actuator_force']
    inputs.sim.time_s = 0.01
    inputs.on_command(1, Command(7, 40.0, b'cdr'))
    assert inputs.recording.writes == [('/rear/pantograph/actuator_force', b'cdr', 10_000_000, 7)]
    assert inputs.asked == [None]                      # outside lockstep: the stepper decides what is due
    assert inputs.for_step(inputs.sim, 0.01) == [0.0, 40.0]
    inputs.on_command(1, Command(8, math.nan, b'nan'))
    assert inputs.warned == ['reject1'] and inputs.for_step(inputs.sim, 0.02) == [0.0, 40.0]
    assert inputs.for_step(inputs.sim, 0.07) == [0.0, 0.0] and inputs.warned == ['reject1', 'stale1']
    inputs.for_step(inputs.sim, 0.08)
    assert inputs.warned == ['reject1', 'stale1']      # one warning per stale event


def test_a_command_answering_the_run_before_a_reset_is_dropped(inputs):
    inputs.new_run(2, old_run_end_ns=1_000_000_000)
    inputs.on_command(0, Command(500_000_000, 40.0, b'old'))
    assert not inputs.recording.writes and not inputs.asked
    assert inputs.for_step(inputs.sim, 0.0) == [0.0, 0.0]
    assert inputs.diagnosed[0].boundary.from_before_reset == 1


def test_a_roof_state_is_held_recorded_and_dropped_when_it_answers_the_run_before_a_reset(inputs):
    inputs.sim.time_s = 0.01
    inputs.new_run(2, old_run_end_ns=1_000_000_000)
    inputs._on_base_motion(0, RoofState(500_000_000, (0.02,), (0.1,), b'old'))      # a state of the old run
    assert not inputs.recording.writes and not inputs.base_live
    inputs._on_base_motion(1, RoofState(3, (0.02,), (0.1,), b'roof'))
    assert inputs.recording.writes == [('/rear/pantograph/base_motion', b'roof', 10_000_000, 3)]
    inputs.for_step(inputs.sim, 0.01)
    assert inputs.sim.base_states == {0: None, 1: (0.02, 0.1)}


def test_in_lockstep_only_the_awaited_answer_is_applied_and_recorded(inputs):
    gate = LockstepGate(1, timeout_s=1.0)
    log = SimpleNamespace(info=print, warning=print, error=print)
    inputs.new_model(inputs.sim, gate, LockstepRun(gate, FakeSim.pantograph_names, log, lambda key, text: None))
    gate.begin(1_000_000, 5.0, [0])
    inputs.on_command(0, Command(2_000_000, 40.0, b'other'))
    assert not inputs.recording.writes and not inputs.asked
    assert inputs.actuators[0].counters.lockstep_ignored == 1
    inputs.on_command(0, Command(1_000_000, 45.0, b'awaited'))
    assert [w[1] for w in inputs.recording.writes] == [b'awaited'] and inputs.asked == [True]
    assert not gate.waiting and inputs.for_step(inputs.sim, 0.0) == [45.0, 0.0]


# ------------------------------------------------------------------------------------------------- StepPublisher
class FakePublisher:
    def __init__(self, topic):
        self.topic_name, self.sent = topic, []

    def publish(self, data):
        self.sent.append(data)


class FakeNode:
    def __init__(self):
        self.publishers = {}

    def create_publisher(self, msg_type, topic, qos):
        name = topic if topic.startswith('/') else '/' + topic
        self.publishers[name] = FakePublisher(name)
        return self.publishers[name]

    def destroy_publisher(self, pub):
        del self.publishers[pub.topic_name]


def _publisher_of_a_stepped_model():
    from catenary_ros.core.config import load_model_config
    from catenary_ros.core.simulation import make_simulation
    from node_harness import short_line_config

    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_model_config(short_line_config(Path(tmp), n_spans=3))
    sim = make_simulation(cfg, continuous=True)
    node, settings = FakeNode(), SimpleNamespace(params=SimpleNamespace(publish_clock=True))
    log = SimpleNamespace(warnings=[])
    log.warning = log.warnings.append
    publisher = StepPublisher(node, settings, log)
    publisher.make_pantograph_publishers(sim.pantograph_names)
    publisher.new_model(sim, cfg)
    return publisher, node, settings, (sim, cfg, log), sim.step()


def test_a_step_is_published_and_recorded_as_the_same_bytes_with_clock_first():
    publisher, node, settings, _, res = _publisher_of_a_stepped_model()
    rec = FakeRecording()
    publisher.new_run(rec)
    publisher.publish_fast(res, 1_000_000, keep=True)
    settings.params.publish_clock = False
    publisher.publish_fast(res, 1_000_000)
    (with_clock, datas, t_ns), (without, datas2, _) = rec.steps
    assert t_ns == 1_000_000 and with_clock == ('/clock',) + without and datas[1:] == datas2
    assert all(node.publishers[topic].sent[0] == data for topic, data in zip(with_clock, datas))
    assert len(node.publishers['/clock'].sent) == 1
    publisher.republish_control_step()                # the kept control step: the same bytes again
    assert node.publishers[without[0]].sent == [datas[1], datas[1], datas[1]]
    assert [(topic, type_.__name__) for topic, type_, _ in publisher.model_channels()][0] == \
        (without[0], 'WrenchStamped')


def test_without_templates_the_messages_are_built_into_the_same_bytes(monkeypatch):
    from catenary_ros.nodes import step_publisher

    publisher, node, settings, (sim, cfg, log), res = _publisher_of_a_stepped_model()
    publisher.publish_fast(res, 1_000_000)
    fast = {topic: pub.sent[-1] for topic, pub in node.publishers.items() if pub.sent}

    def no_template(*args):
        raise ValueError('no template')
    monkeypatch.setattr(step_publisher, 'SampleCdr', no_template)
    publisher.new_model(sim, cfg)
    assert log.warnings == ['fast message path unavailable (no template): building messages instead']
    publisher.publish_fast(res, 1_000_000)
    plain = {topic: pub.sent[-1] for topic, pub in node.publishers.items() if pub.sent}
    # compared decoded: the serializer leaves CDR padding bytes (after a bool) unset, so the bytes may differ there
    types = {'/clock': ClockMsg, **{'/' + topic: msg_type for topic, msg_type in msgs.FAST_TOPIC_TYPES.items()}}
    assert len(fast) == 1 + 6 and plain.keys() == fast.keys()
    for topic in fast:
        assert deserialize_message(plain[topic], types[topic]) == deserialize_message(fast[topic], types[topic]), topic
