"""The sim node's fast paths and loop figures, without processes: patched wire-profile bytes, lateness
histograms, the pacer's due instants, and a recorder failure (disk full) stopping the recording cleanly."""
from __future__ import annotations

import errno

import numpy as np
import pytest

from catenary_ros.nodes.loop_stats import LatenessHistogram, LoopStats
from catenary_ros.nodes.pacing import Pacer


# ---------------------------------------------------------------------------------------------- lateness figures
def test_histogram_percentiles_bound_the_exact_ones_within_a_bin():
    rng = np.random.default_rng(3)
    values = rng.exponential(0.0004, 20000)
    values[:5] = [0.02, 0.05, 0.3, 2.0, -1e-6]       # beyond the last bin, and a hair early
    h = LatenessHistogram(bin_s=1e-5, max_s=0.25)
    for v in values:
        h.add(float(v))
    clipped = np.maximum(values, 0.0)
    for q, got in zip((50, 99, 99.9), h.percentiles((50, 99, 99.9))):
        exact = float(np.percentile(clipped, q, method='inverted_cdf'))
        assert exact <= got <= exact + 1e-5 + 1e-12, (q, exact, got)
    assert h.count == len(values) and h.max_s == pytest.approx(2.0)
    s = h.summary_ms()
    assert s['max_ms'] == pytest.approx(2000.0) and s['p50_ms'] < s['p99_ms'] <= s['max_ms']


def test_loop_stats_tick_lateness_from_the_timer_schedule_and_deadline_misses():
    st = LoopStats(tick_period_s=0.002)
    st.tick_started(10.000, 0.002)      # first tick: nothing to compare with yet
    st.tick_started(10.0025, 0.0015)    # due at 10.002: 0.5 ms late
    st.interrupted()                    # e.g. a pause: the next tick is not compared
    st.tick_started(11.0, 0.002)
    st.tick_started(11.002, 0.002)      # on time
    assert st.tick_lateness.count == 2
    assert st.tick_lateness.max_s == pytest.approx(0.0005)
    st.step_done(5.0015, 5.0)           # 1.5 ms after due: within the tick period
    st.step_done(5.0030, 5.0)           # 3 ms: missed its tick
    st.step_done(5.0, None)             # as fast as possible: not counted
    st.step_done(4.9996, 5.0)           # done before its period ended (it ran from the period's start): 0 late
    assert st.step_lateness.count == 3 and st.deadline_misses == 1
    assert st.step_lateness.percentiles([0])[0] <= st.step_lateness.bin_s
    d = st.as_dict()
    assert d['deadline_misses'] == 1 and d['tick_lateness']['count'] == 2


def test_pacer_due_instants_follow_the_schedule():
    p = Pacer(0.001, 1.0, 0.002)
    p.restart(100.0)
    assert p.step_due_s(1) == pytest.approx(100.001)
    p.tick_done(3, 100.0031)
    assert p.step_due_s(1) == pytest.approx(100.004)
    p.set_rtf(2.0, 200.0)
    assert p.step_due_s(2) == pytest.approx(200.001)
    p.set_rtf(0.0, 300.0)
    assert p.step_due_s(1) is None


# ---------------------------------------------------------------------------------------------- wire profile bytes
def _profile(n_nodes, n_droppers, rng):
    from types import SimpleNamespace
    x = np.sort(rng.uniform(0, 600, n_nodes))
    dx = np.sort(rng.uniform(0, 600, n_droppers))
    return SimpleNamespace(x_m=x, messenger_z_m=6.5 + rng.normal(0, 0.1, n_nodes),
                           contact_z_m=5.3 + rng.normal(0, 0.05, n_nodes), dropper_x_m=dx,
                           dropper_top_z_m=6.4 + rng.normal(0, 0.1, n_droppers),
                           dropper_bottom_z_m=5.3 + rng.normal(0, 0.05, n_droppers))


def test_patched_wire_profile_bytes_decode_to_the_plainly_built_message():
    pytest.importorskip('rclpy')
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.wire_profile_cdr import WireProfileSerializer

    rng = np.random.default_rng(7)
    ser = WireProfileSerializer()
    for n_nodes, n_droppers, t_ns in ((130, 9, 0), (130, 9, 12_345_678_901), (41, 3, 3_000_000_001)):
        profile = _profile(n_nodes, n_droppers, rng)
        got = deserialize_message(ser.serialize(t_ns, profile), MarkerArray)
        plain = deserialize_message(serialize_message(m.wire_profile_markers(m.stamp(t_ns), profile)), MarkerArray)
        assert ser.fast, 'the template path was not used'
        assert got == plain
        assert [len(mk.points) for mk in got.markers] == [n_nodes, n_nodes, 2 * n_droppers]
        assert got.markers[1].points[5].x == profile.x_m[5] and got.markers[2].points[3].z == \
            profile.dropper_bottom_z_m[1]
        assert m.stamp_to_ns(got.markers[2].header.stamp) == t_ns


def test_wire_profile_of_the_seed_model_through_the_fast_path():
    pytest.importorskip('rclpy')
    import tempfile
    from pathlib import Path

    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from catenary_ros.core.config import load_model_config
    from catenary_ros.core.simulation import make_simulation
    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.wire_profile_cdr import WireProfileSerializer
    from node_harness import short_line_config

    with tempfile.TemporaryDirectory() as tmp:
        sim = make_simulation(load_model_config(short_line_config(Path(tmp), n_spans=3)), continuous=True)
    for _ in range(50):
        sim.step()
    profile = sim.wire_profile()
    ser = WireProfileSerializer()
    got = deserialize_message(ser.serialize(50_000_000, profile), MarkerArray)
    plain = deserialize_message(serialize_message(m.wire_profile_markers(m.stamp(50_000_000), profile)),
                                MarkerArray)
    assert ser.fast and got == plain


# ---------------------------------------------------------------------------------------------- recorder failure
class _Logger:
    def __init__(self):
        self.errors = []

    def error(self, text):
        self.errors.append(text)

    def warning(self, text):
        pass

    def info(self, text):
        pass


class _TinyCfg:
    """The least of a model config RunRecording needs."""
    name = 'tiny'
    source_path = None
    source_text = 'name: tiny\n'

    @staticmethod
    def to_dict():
        return {'name': 'tiny'}


def test_disk_full_stops_the_recording_once_and_is_reported(tmp_path, monkeypatch):
    pytest.importorskip('rclpy')
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.recording_session import RunRecording
    from catenary_ros.recording import writer

    logger = _Logger()
    rec = RunRecording(str(tmp_path), [('/contact/force', WrenchStamped, m.qos(100))], logger)
    rec.start(_TinyCfg, 300.0, {'record': True})
    data = serialize_message(WrenchStamped())
    rec.write('/contact/force', data, 1)
    rec.recorder.flush()

    def full(fd, view):
        raise OSError(errno.ENOSPC, 'No space left on device')

    monkeypatch.setattr(writer.os, 'write', full)
    rec.write('/contact/force', data, 2)
    with pytest.raises(RuntimeError):
        rec.recorder.flush()                         # the writer thread hit the full disk
    assert rec.active and not logger.errors
    rec.write('/contact/force', data, 3)             # the node's next write learns about it
    rec.write('/contact/force', data, 1000)          # after the failure: ignored, no exception
    assert not rec.active
    stats = rec.stats()
    assert stats['recording'] == 'failed' and 'No space left' in stats['recording_error']
    assert len(logger.errors) == 1 and 'recording stopped' in logger.errors[0]
    assert rec.close() is None                       # nothing left open


def test_loop_status_is_an_error_when_the_recording_failed():
    pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticStatus

    from catenary_ros.nodes import diagnostics as diag
    st = diag.loop_status('sim', {'state': 'running', 'recording': 'failed', 'recording_error': 'disk full'},
                          overloaded=False, lockstep_timeouts_recent=0, recording_failed=True)
    assert st.level == DiagnosticStatus.ERROR and 'disk full' in st.message
    ok = diag.loop_status('sim', {'state': 'running'}, overloaded=False, lockstep_timeouts_recent=0)
    assert ok.level == DiagnosticStatus.OK


# ---------------------------------------------------------------------------------------------- fast topic bytes
@pytest.mark.parametrize('name, masses', [('pantograph', ('frame', 'plunger', 'panhead')),
                                          ('trailing', ('frame', 'head'))])
def test_patched_fast_topic_bytes_decode_to_the_plainly_built_messages(name, masses):
    pytest.importorskip('rclpy')
    from types import SimpleNamespace

    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock

    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.fast_cdr import ClockCdr, SampleCdr

    rng = np.random.default_rng(11)
    cdr, builder, clock = SampleCdr(name, masses), m.SampleMessages(name, masses), ClockCdr()
    n = len(masses)
    for k, t_ns in enumerate((0, 1_000_000, 7_123_456_789, 2**31 * 10**9 - 1)):
        sample = SimpleNamespace(
            contact_force_n=float(rng.uniform(0, 300)) if k else 0.0, in_contact=bool(k % 2),
            positions_m=rng.normal(0, 0.05, n), velocities_mps=rng.normal(0, 0.5, n),
            actuator_force_n=float(rng.normal(0, 50)), position_m=float(rng.uniform(0, 1e4)),
            uplift_m=float(rng.normal(0, 0.05)), nearest_support_x_m=float(rng.uniform(0, 1e4)),
            nearest_support_uplift_m=float(rng.normal(0, 0.05)))
        got = cdr.serialize(t_ns, sample)
        plain = builder.build(m.stamp(t_ns), sample)
        assert set(got) == set(plain) == set(m.FAST_TOPIC_TYPES)
        for topic, msg in plain.items():
            decoded = deserialize_message(got[topic], type(msg))
            assert decoded == deserialize_message(serialize_message(msg), type(msg)), topic
        assert deserialize_message(clock.serialize(t_ns), Clock).clock == m.stamp(t_ns)
        joints = deserialize_message(got[m.JOINT_STATES], type(plain[m.JOINT_STATES]))
        assert list(joints.position) == [float(v) for v in sample.positions_m]
        assert joints.effort[0] == sample.actuator_force_n and joints.name == list(masses)


def test_record_split_parameters_give_complete_files(tmp_path):
    pytest.importorskip('rclpy')
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message

    from catenary_ros.nodes import messages as m
    from catenary_ros.nodes.recording_session import RecordingError, RunRecording
    from catenary_ros.recording.loader import inspect_recording

    channels = [('/contact/force', WrenchStamped, m.qos(100))]
    rec = RunRecording(str(tmp_path), channels, _Logger())
    rec.start(_TinyCfg, 300.0, {'record_split_duration_s': 0.05})
    data = serialize_message(WrenchStamped())
    for k in range(200):                              # 0.2 s of simulated time at 1 ms
        rec.write_many(('/contact/force',), [data], k * 1_000_000)
    rec.close()
    assert len(rec.files) >= 4
    counts = [inspect_recording(path).message_count for path in rec.files]
    assert sum(counts) == 200 and min(counts) > 0     # every file complete and readable, nothing lost
    with pytest.raises(RecordingError, match='record_split_size_mb'):
        RunRecording(str(tmp_path / 'b'), channels, _Logger()).start(_TinyCfg, 300.0, {'record_split_size_mb': 1e-6})


# ---------------------------------------------------------------------------------------------- command latency
def test_a_command_runs_the_steps_already_due_instead_of_waiting_for_the_tick(monkeypatch):
    """A command that arrives between two ticks runs the steps due by then at once, with it (up to one tick
    period less command-to-effect latency); a command when nothing is due runs nothing. In-process node with a
    hand-driven clock: the 0.1 s tick never fires here."""
    pytest.importorskip('rclpy')
    import time

    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from catenary_ros.nodes import sim_node, stepper
    from catenary_ros.nodes.command_intake import decode_wrench_stamped

    monkeypatch.setattr(stepper, 'TICK_BUDGET_S', 60.0)   # (the budget is against the real clock)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        now = [time.monotonic()]
        node = sim_node.SimNode(clock=lambda: now[0], context=context, parameter_overrides=[
            Parameter('run_mode', value='continuous'), Parameter('real_time_factor', value=1.0),
            Parameter('tick_period_s', value=0.1), Parameter('record', value=False)])
        node.on_tick()                                      # the first tick anchors the schedule
        assert node.sim.step_index == 1                     # and runs the step whose period begins there
        command = WrenchStamped()
        command.wrench.force.z = 40.0
        now[0] += 0.0005                                    # the next step's period has not begun
        node.inputs.on_command(0, decode_wrench_stamped(serialize_message(command)))
        assert node.sim.step_index == 1
        now[0] += 0.0101                                    # 10 more due, the next tick ~90 ms away
        command.wrench.force.z = 45.0
        node.inputs.on_command(0, decode_wrench_stamped(serialize_message(command)))
        assert node.sim.step_index == 11
        assert node.sim.last_result.pantographs[0].actuator_force_n == 45.0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
