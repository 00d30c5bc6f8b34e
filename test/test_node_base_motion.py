"""pantograph/base_motion into the `sim` node from another process: a roof moving up at a constant speed pushes
the frame through the roof damper (c z_b'), so the contact force rises by about c z_b' (the soft lift spring
passes the frame's force on to the panhead); when the messages stop, the input goes stale and the force comes
back. A roof state taken before a step acts in that step, as the core's set_base_state does, and is recorded."""
import math

import pytest

rclpy = pytest.importorskip('rclpy')

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from node_harness import Probe, ros_args, short_line_config, stamp_ns  # noqa: E402
from test_node_lockstep import _messages  # noqa: E402

BASE_MOTION = '/pantograph/base_motion'

ROOF_DAMPER_NS_M = 70.0     # the seed pantograph's frame damper (config/seed_ktx.yaml)
ROOF_SPEED_MPS = 0.5
#: contact force messages over two spans (63 m at 300 km/h, published at 500 Hz): means over whole spans, so the
#: force's variation along a span does not move them
WINDOW = 2 * 378


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def test_a_live_roof_speed_raises_the_contact_force_until_it_goes_stale(start_installed, probe, wait_until,
                                                                          tmp_path):
    cfg = short_line_config(tmp_path, n_spans=10)
    sim = start_installed('sim', *ros_args(config_file=str(cfg), run_mode='continuous', real_time_factor=1.0,
                                           record=False, actuator_timeout_s=0.1, publish_rate_hz=500.0))
    forces = probe.collect('/contact/force', WrenchStamped)
    wait_until(lambda: sim.poll() is None and len(forces) >= WINDOW + 500, 30, 'sim up')
    before = [f.wrench.force.z for f in forces[-WINDOW:]]
    roof = probe.publisher(BASE_MOTION, JointState, depth=10)

    def send():
        msg = JointState()
        msg.name, msg.position, msg.velocity = ['base'], [0.0], [ROOF_SPEED_MPS]
        roof.publish(msg)

    timer = probe.every(0.02, send)
    n = len(forces)
    wait_until(lambda: len(forces) >= n + 1000, 30, 'a second with the roof moving')
    during = [f.wrench.force.z for f in forces[-WINDOW:]]
    timer.cancel()
    n = len(forces)
    wait_until(lambda: len(forces) >= n + 1000, 30, 'a second after the roof stopped')
    after = [f.wrench.force.z for f in forces[-WINDOW:]]
    mean = lambda v: sum(v) / len(v)  # noqa: E731
    rise = mean(during) - mean(before)
    assert 0.85 * ROOF_DAMPER_NS_M * ROOF_SPEED_MPS < rise < 1.15 * ROOF_DAMPER_NS_M * ROOF_SPEED_MPS, rise
    assert abs(mean(after) - mean(before)) < 0.3 * ROOF_DAMPER_NS_M * ROOF_SPEED_MPS
    _, out, err = sim.stop()
    assert 'base_motion is stale' in out + err


def _roof(stamp_ns: int, z_m: float, z_dot_mps: float) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name, msg.position, msg.velocity = ['base'], [z_m], [z_dot_mps]
    return msg


def test_a_roof_state_is_recorded_and_acts_from_the_next_step(probe, wait_until, tmp_path):
    """In-process node, paused and stepped by hand: a roof state taken after step k (at t_k) is in the MCAP with
    log time t_k and its stamp as publish time, and the state of step k + 1 is the core's with that roof state
    set before the step (bit for bit), not the one without."""
    from rclpy.parameter import Parameter
    from std_srvs.srv import SetBool, Trigger

    from catenary_ros.core.simulation import make_simulation
    from catenary_ros.nodes import sim_node
    from catenary_ros.recording.loader import load_recording

    cfg = short_line_config(tmp_path, n_spans=3)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = sim_node.SimNode(context=context, parameter_overrides=[
            Parameter('config_file', value=str(cfg)), Parameter('record_dir', value=str(tmp_path / 'rec')),
            Parameter('real_time_factor', value=0.0)])
        node.lifecycle.on_pause(SetBool.Request(data=True), SetBool.Response())
        steps = 5
        for _ in range(steps):
            assert node.lifecycle.on_step(Trigger.Request(), Trigger.Response()).success
        taken_at_ns = steps * 1_000_000
        roof = probe.publisher(BASE_MOTION, JointState, depth=10)
        wait_until(lambda: roof.get_subscription_count() > 0, 20, 'the node subscribed')
        roof.publish(_roof(4_000_000, 0.01, 0.3))          # (in free run the stamp is recorded, not used)
        base = node.inputs.base_motion.inputs[0]

        def taken():
            node.take_messages()            # what the node's loop does when a message wakes it
            return base.received == 1

        wait_until(taken, 20, 'the roof state taken')
        assert node.sim.step_index == steps                 # taken between the steps
        assert node.lifecycle.on_step(Trigger.Request(), Trigger.Response()).success
        after = node.sim.last_result.pantographs[0]
        still, moved = (make_simulation(node.lifecycle.cfg, speed_kmh=node.sim.speed_kmh) for _ in range(2))
        for _ in range(steps):
            a, b = still.step(), moved.step()
        moved.set_base_state(0, 0.01, 0.3)
        a, b = still.step().pantographs[0], moved.step().pantographs[0]
        assert list(after.positions_m) == list(b.positions_m) and after.contact_force_n == b.contact_force_n
        assert list(after.positions_m) != list(a.positions_m)
        node.destroy_node()
        node.close()
    finally:
        rclpy.try_shutdown(context=context)
    (path,) = (tmp_path / 'rec').glob('*.mcap')
    roofs = load_recording(path).topics[BASE_MOTION]      # (what `catenary report` and replay read)
    assert roofs.type_name == 'sensor_msgs/msg/JointState'
    assert list(roofs.log_time_ns) == [taken_at_ns] and list(roofs.publish_time_ns) == [4_000_000]
    assert roofs.fields['position'].tolist() == [[0.01]] and roofs.fields['velocity'].tolist() == [[0.3]]


# -------------------------------------------------------------------------------------------- lockstep
#: The vehicle model's roof: near the first mode of the seed pantograph on the line (its masses on the wire's
#: ~3 kN/m in series with the contact spring: 1.9 Hz), so that it moves the contact force well above noise.
ROOF_AMPLITUDE_M, ROOF_FREQUENCY_HZ = 0.02, 2.0
N_STEPS = 2268                  # 3 spans of 63 m at 300 km/h, 1 ms steps


def roof_at(t_ns: int) -> tuple[float, float]:
    w = 2.0 * math.pi * ROOF_FREQUENCY_HZ
    t = t_ns * 1e-9
    return ROOF_AMPLITUDE_M * math.sin(w * t), ROOF_AMPLITUDE_M * w * math.cos(w * t)


class VehicleModel:
    """A vehicle model in this process (the sim runs in another): answers every state on contact/force with the
    roof state at the state's time, stamped as the state. Stateless, so a re-sent state gets the same answer."""

    def __init__(self, probe: Probe):
        self._pub = probe.publisher(BASE_MOTION, JointState, depth=10)
        probe.subscribe('/contact/force', WrenchStamped, self._answer, depth=100)

    def _answer(self, state) -> None:
        z, z_dot = roof_at(stamp_ns(state.header))
        msg = JointState()
        msg.header.stamp = state.header.stamp
        msg.name, msg.position, msg.velocity = ['base'], [z], [z_dot]
        self._pub.publish(msg)


def _single_pass(start_installed, cfg, record_dir, **params):
    sim = start_installed('sim', *ros_args(config_file=str(cfg), real_time_factor=0.0, exit_at_end=True,
                                           record=True, record_dir=str(record_dir), **params))
    code, out, err = sim.wait(120)
    assert code == 0, err[-3000:]
    (path,) = record_dir.glob('*.mcap')
    return _messages(path), out + err


def test_lockstep_with_a_vehicle_model_is_bit_identical_and_records_the_applied_roof_states(start_installed,
                                                                                             probe, tmp_path):
    cfg = short_line_config(tmp_path, n_spans=3)
    still, _ = _single_pass(start_installed, cfg, tmp_path / 'still')        # no base motion, no controller
    VehicleModel(probe)
    a, log = _single_pass(start_installed, cfg, tmp_path / 'first', lockstep=True)
    b, _ = _single_pass(start_installed, cfg, tmp_path / 'second', lockstep=True)
    assert f'lockstep: {N_STEPS - 1} waits, {N_STEPS - 1} answered, 0 timeouts' in log, log[-2000:]
    assert 'a vehicle model connected on /pantograph/base_motion' in log
    # every recorded topic but /diagnostics (wall-clock figures) equal, the roof states included
    assert set(a) == set(b) and BASE_MOTION in a
    for topic in sorted(set(a) - {'/diagnostics'}):
        assert a[topic] == b[topic], topic
    # the applied answers, one per waited state (the last state ends the pass), each at its state's instant
    roofs = a[BASE_MOTION]
    assert [log_time for log_time, _, _ in roofs] == [k * 1_000_000 for k in range(1, N_STEPS)]
    assert all(log_time == publish_time for log_time, publish_time, _ in roofs)
    assert all((msg.position[0], msg.velocity[0]) == roof_at(log_time) for log_time, _, msg in roofs)
    forces = [msg.wrench.force.z for _, _, msg in a['/contact/force']]
    passive = [msg.wrench.force.z for _, _, msg in still['/contact/force']]
    assert len(forces) == len(passive) == N_STEPS
    assert max(abs(f - p) for f, p in zip(forces, passive)) > 10.0, 'the roof moves the contact force'
