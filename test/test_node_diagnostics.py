"""The /diagnostics builder (nodes/diagnostics.py) from real pacing/actuator/lockstep parts and stand-ins for
the simulation and the ROS-side watch: levels follow what is new since the last report."""
import pytest

pytest.importorskip('diagnostic_msgs')

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

from catenary_ros.nodes.actuator import ActuatorInput  # noqa: E402
from catenary_ros.nodes.base_motion_input import BaseMotionInputs  # noqa: E402
from catenary_ros.nodes.diagnostics import DiagnosticsBuilder, PantographParts  # noqa: E402
from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepGate, LockstepInput  # noqa: E402
from catenary_ros.nodes.loop_stats import LoopStats  # noqa: E402
from catenary_ros.nodes.pacing import Pacer, RtfMeter  # noqa: E402
from catenary_ros.nodes.run_boundary import RunBoundary  # noqa: E402


class Sim:
    time_s, step_index, speed_kmh, dt = 0.5, 5000, 250.0, 1e-4

    def running_statistics(self):
        return None


class Watch:
    problem = None

    def diagnostics(self):
        return {'publishers_connected': 1}


class Intake:
    dropped = 0


def _build(builder, parts, gate, pacer):
    return builder.build(None, now_s=1.0, state='running', run_mode='single', model='seed', sim=Sim(),
                         rtf_requested=1.0, rtf=RtfMeter(), lockstep=gate is not None, pacer=pacer,
                         publish_every=10, tick_period_s=0.002, gate=gate, loop_stats=LoopStats(0.002),
                         realtime={}, recording=None, failure=None, final_stats=None, last_res=None,
                         pantographs=parts)


def _values(status):
    return {kv.key: kv.value for kv in status.values}


def test_new_drops_rejects_and_timeouts_warn_once_then_clear():
    warned = []
    builder = DiagnosticsBuilder('sim', lambda key, text: warned.append(key))
    act, intake = ActuatorInput(0.1, 300.0), Intake()
    parts = [PantographParts('p0', '/p0/actuator', act, RunBoundary(), Watch(), intake)]
    builder.new_inputs(1)
    gate, pacer = LockstepGate(1, 0.5), Pacer(1e-4, 1.0, 0.002)
    first = _build(builder, parts, gate, pacer)
    assert [s.level for s in first.status] == [DiagnosticStatus.OK, DiagnosticStatus.OK]
    assert [s.name for s in first.status] == ['sim: stepping', 'sim: pantograph p0']
    intake.dropped = 3
    act.receive(float('nan'), 0.0)
    gate.begin(1, 0.0, [0])
    gate.timed_out(1.0)
    second = _build(builder, parts, gate, pacer)
    assert [s.level for s in second.status] == [DiagnosticStatus.WARN, DiagnosticStatus.WARN]
    assert second.status[0].message == '1 lockstep timeout(s)'
    assert '3 command(s) dropped' in second.status[1].message
    assert '1 non-finite command(s) rejected' in second.status[1].message
    assert _values(second.status[1])['commands_dropped'] == '3' and warned == ['drop0']
    third = _build(builder, parts, gate, pacer)
    assert [s.level for s in third.status] == [DiagnosticStatus.OK, DiagnosticStatus.OK]
    assert _values(third.status[0])['lockstep_timeouts'] == '1'


def test_new_inputs_and_new_schedule_start_the_counts_again():
    builder = DiagnosticsBuilder('sim', lambda key, text: None)
    builder.new_inputs(1)
    intake = Intake()
    parts = [PantographParts('p0', '/p0/actuator', ActuatorInput(0.1, 300.0), RunBoundary(), Watch(), intake)]
    pacer = Pacer(1e-4, 1.0, 0.002)
    pacer.late_ticks = 4
    assert _values(_build(builder, parts, None, pacer).status[0])['late_ticks_since_last_report'] == '4'
    assert _values(_build(builder, parts, None, pacer).status[0])['late_ticks_since_last_report'] == '0'
    builder.new_schedule()
    assert _values(_build(builder, parts, None, pacer).status[0])['late_ticks_since_last_report'] == '4'
    intake.dropped = 2
    _build(builder, parts, None, pacer)
    builder.new_inputs(1)
    assert '2 command(s) dropped' in _build(builder, parts, None, pacer).status[1].message


def test_a_controller_or_a_vehicle_model_given_up_on_warns_and_the_roof_counts_are_shown():
    builder = DiagnosticsBuilder('sim', lambda key, text: None)
    builder.new_inputs(1)
    roofs = BaseMotionInputs(['p0'], 0.1, lambda key, text: None)
    roofs.receive(0, [0.01], [0.2], 0.0)
    parts = [PantographParts('p0', '/p0/actuator', ActuatorInput(0.1, 300.0), RunBoundary(), Watch(), Intake(),
                             roofs, Watch())]
    gate, pacer = LockstepGate(1, 0.5, missed_limit=1), Pacer(1e-4, 1.0, 0.002)
    status = _build(builder, parts, gate, pacer).status[1]
    assert status.level == DiagnosticStatus.OK
    values = _values(status)
    assert values['base_motion_received'] == '1' and values['base_motion_lockstep_ignored'] == '0'
    assert values['base_motion_publishers_connected'] == '1'
    gate.begin(1, 0.0, [LockstepInput(0, BASE_MOTION)])
    gate.timed_out(1.0)                       # one miss is the limit here: the vehicle model is given up on
    status = _build(builder, parts, gate, pacer).status[1]
    assert status.level == DiagnosticStatus.WARN
    assert status.message == 'lockstep: vehicle model given up on (no awaited answer)'
    gate.begin(2, 2.0, [0])
    gate.timed_out(3.0)
    assert _build(builder, parts, gate, pacer).status[1].message == (
        'lockstep: controller given up on (no awaited answer); lockstep: vehicle model given up on (no awaited '
        'answer)')


def test_pass_summary_has_a_line_per_pantograph_and_one_for_the_pass():
    from catenary_ros.nodes.diagnostics import pass_summary

    class Stats:
        def to_dict(self):
            return {'fm_n': 112.34, 'sigma_n': 20.0, 'max_n': 180.0, 'min_n': 40.0, 'contact_loss_pct': 0.0,
                    'max_support_uplift_m': 0.0421}

    lines = pass_summary(['front', 'rear'], [Stats(), None], 30000, 3.0, 0.98765)
    assert lines == ['pass finished: front: Fm 112.3 N, sigma 20.0 N, Fmax 180.0 N, Fmin 40.0 N, contact loss '
                     '0.00 %, max uplift at support 42.1 mm',
                     'pass finished: rear: not enough data for statistics',
                     'pass finished: 30000 steps, 3.000 s simulated, achieved real-time factor 0.988']
    assert pass_summary([], [], 10, 0.001, 0.0) == ['pass finished']
