"""Lockstep over a run (nodes/lockstep.py, LockstepRun): the start wait, the re-sent first state, the log; the gate
waiting for a controller's command and a vehicle model's base motion."""
from catenary_ros.nodes.lockstep import (
    BASE_MOTION,
    REPUBLISH_S,
    SETTLE_S,
    LockstepGate,
    LockstepInput,
    LockstepRun,
    Miss,
    connected_inputs,
)


class Log:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', text))

    def error(self, text):
        self.lines.append(('error', text))


def _run(pantographs=('p0',)):
    log, warned = Log(), []
    run = LockstepRun(LockstepGate(1, 0.5), pantographs, log, lambda key, text: warned.append(key))
    run.restart(100.0)
    return run, log, warned


def test_start_waits_for_every_controller_or_the_settle_time_or_the_timeout():
    run, log, warned = _run(('p0', 'p1'))
    assert not run.ready_to_start(100.1, [], False, 5.0, ['/a', '/b']) and warned == ['lockstep_start']
    assert not run.ready_to_start(100.2, [0], False, 5.0, ['/a', '/b'])        # one of two: settling
    assert run.starting and not run.first_wait
    assert run.ready_to_start(100.2 + SETTLE_S + 0.01, [0], False, 5.0, ['/a', '/b'])
    assert not run.starting and run.first_wait and log.lines == []
    run.restart(200.0)
    assert run.starting and not run.ready_to_start(204.9, [], False, 5.0, ['/a'])
    assert run.ready_to_start(205.1, [], False, 5.0, ['/a'])
    assert log.lines[-1][0] == 'warning' and 'starting anyway' in log.lines[-1][1]


def test_first_state_is_sent_again_until_answered_then_waits_use_the_timeout():
    run, log, _ = _run()
    assert run.ready_to_start(100.0, [0], True, 5.0, ['/a'])
    sent = []
    run.begin_wait(7, 100.0, [0])
    run.check_wait(100.0 + REPUBLISH_S / 2, 30.0, lambda: sent.append(1))
    assert sent == []
    run.check_wait(100.0 + REPUBLISH_S * 1.5, 30.0, lambda: sent.append(1))
    assert sent == [1] and run.gate.counters.republished == 1
    assert run.gate.offer(0, 7) and run.answered(100.5)
    assert not run.first_wait and not run.gate.waiting
    run.begin_wait(8, 101.0, [0])
    run.check_wait(101.4, 30.0, lambda: sent.append(1))      # not the first wait: no re-send, within timeout
    assert sent == [1] and run.gate.waiting
    run.check_wait(101.6, 30.0, lambda: sent.append(1))
    assert not run.gate.waiting and run.gate.counters.timeouts == 1
    assert run.summary().startswith('lockstep: 2 waits, 1 answered, 1 timeouts, 0 without controller')


def test_a_controller_leaving_ends_the_first_wait_with_a_warning():
    run, log, _ = _run()
    run.ready_to_start(100.0, [0], True, 5.0, ['/a'])
    run.begin_wait(7, 100.0, [0])
    run.controller_changed(0, False, 100.1, 0.0007)
    assert not run.first_wait and not run.gate.waiting
    assert log.lines == [('warning', 'lockstep: p0: controller gone: not waiting for it (t = 0.000700 s)')]


def test_manual_step_drops_the_wait_and_the_start_wait():
    run, _, _ = _run()
    run.manual_step()
    assert not run.starting and not run.gate.waiting


# ---------------------------------------------------------------------------------------------- base motion
# A pantograph with a controller and a vehicle model: the gate waits for two inputs, its actuator and its roof.
ARM, ROOF = LockstepInput(0), LockstepInput(0, BASE_MOTION)


def test_the_gate_waits_for_the_command_and_the_base_motion_with_the_awaited_stamp():
    gate = LockstepGate(1, 0.5)
    assert connected_inputs([True], [True]) == [ARM, ROOF]
    assert gate.begin(7, 10.0, connected_inputs([True], [True]))
    assert gate.offer(0, 7) and not gate.answered(10.1)         # a plain index is the actuator input
    assert not gate.offer(ROOF, 6) and gate.counters.other_stamps == 1      # another state's answer: ignored
    assert not gate.answered(10.2) and gate.waiting
    assert gate.offer(ROOF, 7) and gate.answered(10.3)
    assert not gate.offer(ROOF, 7)                               # the wait is over: a second answer is ignored
    assert gate.counters.answered == 1 and gate.counters.waits == 1
    # without a vehicle model the gate waits for the command alone, as before
    assert gate.begin(8, 11.0, connected_inputs([True], [False]))
    assert not gate.offer(ROOF, 8)                               # not awaited
    assert gate.offer(ARM, 8) and gate.answered(11.1)
    # a vehicle model alone
    assert gate.begin(9, 12.0, connected_inputs([False], [True]))
    assert gate.offer(ROOF, 9) and gate.answered(12.1)


def test_a_timeout_names_the_silent_input_and_a_wrong_vehicle_model_is_given_up_on_alone():
    run, log, warned = _run()
    run.ready_to_start(100.0, [ARM, ROOF], True, 5.0, ['/a', '/b'])
    run.first_wait = False
    for k in range(1, 4):                    # the controller answers; the vehicle model answers the wrong state
        t = 100.0 + k
        run.begin_wait(k, t, [ARM, ROOF])
        assert run.gate.offer(ARM, k) and not run.gate.offer(ROOF, k - 1) and not run.answered(t)
        run.check_wait(t + 0.6, 30.0, lambda: None)
        assert not run.gate.waiting and run.gate.counters.timeouts == k
    assert run.gate.given_up == frozenset({ROOF}) and run.gate.counters.given_up == 1
    assert warned.count('lockstep_miss0_base_motion') == 2
    (level, text), = log.lines
    assert level == 'error'
    assert text.startswith('lockstep: the vehicle model of p0 answers the wrong state: 3 control steps in a row')
    assert 'received a base-motion message stamped 2 ns (-1e-06 ms off)' in text
    assert 'A base-motion message must copy header.stamp' in text
    run.begin_wait(4, 104.0, [ARM, ROOF])    # from now on only the command is waited for
    assert run.gate.offer(ARM, 4) and run.answered(104.1)
    run.controller_changed(ROOF, True, 104.2, 0.004)     # it reconnects: waited for again
    run.begin_wait(5, 105.0, [ARM, ROOF])
    assert run.gate.offer(ARM, 5) and not run.answered(105.1)


def test_a_miss_of_the_base_motion_says_what_came_instead():
    miss = Miss(ROOF, 1_000_000, None, 1, False)
    assert miss.describe('front', 2) == (
        'lockstep: front (base_motion): no answer to the state t = 0.001000 s: expected stamp 1000000 ns '
        '(t = 0.001000 s), received no base-motion message at all; using the held base-motion message '
        '(2 timeouts so far)')
    assert Miss(ARM, 1_000_000, 0, 1, False).describe('front', 2) == (     # the controller's text as it was
        'lockstep: front: no answer to the state t = 0.001000 s: expected stamp 1000000 ns (t = 0.001000 s), '
        'received a command stamped 0 ns (-1 ms off); using the held command (2 timeouts so far)')


def test_a_vehicle_model_leaving_ends_the_wait_if_the_command_is_in():
    run, log, _ = _run()
    run.ready_to_start(100.0, [ROOF], True, 5.0, ['/a', '/b'])
    run.begin_wait(7, 100.0, [ARM, ROOF])
    assert run.gate.offer(ARM, 7) and not run.answered(100.05)
    run.controller_changed(ROOF, False, 100.1, 0.0007)
    assert not run.gate.waiting and run.gate.counters.withdrawn == 1
    assert log.lines == [('warning', 'lockstep: p0: vehicle model gone: not waiting for it (t = 0.000700 s)')]
