"""The example `controller` closing the loop on `sim`, both installed executables in their own processes."""
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from node_harness import Probe, diag_values, ros_args, stamp_ns  # noqa: E402


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def test_controller_answers_every_state_and_the_sim_applies_its_commands(start_installed, probe, wait_until):
    controller = start_installed('controller', *ros_args(setpoint_n=170.0))
    sim = start_installed('sim', *ros_args(record=False, run_mode='continuous', real_time_factor=1.0,
                                           publish_rate_hz=200.0))
    forces = probe.collect('/contact/force', WrenchStamped, depth=5000)
    commands = probe.collect('/pantograph/actuator_force', WrenchStamped, depth=5000)
    joints = probe.collect('/pantograph/joint_states', JointState, depth=5000)
    diags = probe.collect('/diagnostics', DiagnosticArray, depth=10)
    # both streams: on a loaded machine this process may match one topic's publisher well after the other's
    wait_until(lambda: sim.poll() is None and controller.poll() is None and len(commands) > 200 and len(forces) > 50,
               25, 'commands from the controller and contact forces from the sim')

    # every command carries the stamp of a published state (the rule lockstep relies on)
    force_stamps = {stamp_ns(m.header) for m in forces}
    answered = [stamp_ns(c.header) for c in commands[-100:]]
    assert set(answered) <= force_stamps | {s for s in answered if s < min(force_stamps)}
    assert any(c.wrench.force.z != 0.0 for c in commands)
    # the sim applies them: the effort reported on the frame is one of the commands sent
    sent = {c.wrench.force.z for c in commands}
    wait_until(lambda: joints[-1].effort[0] != 0.0, 10, 'actuator force applied')
    assert joints[-1].effort[0] in sent or abs(joints[-1].effort[0]) == 500.0
    wait_until(lambda: diags and int(diag_values(diags[-1], ': pantograph pantograph')['commands_received']) > 100,
               10, 'sim counts the received commands')
    assert diag_values(diags[-1], ': pantograph pantograph')['commands_rejected_nonfinite'] == '0'

    # runtime gains: a good value is taken, a bad one refused with a reason
    (ok,) = probe.set_parameters('/controller', kp=0.1)
    assert ok.successful
    (bad,) = probe.set_parameters('/controller', max_force_n=-5.0)
    assert not bad.successful and bad.reason
    assert sim.stop()[0] == 0
    assert controller.stop()[0] == 0
