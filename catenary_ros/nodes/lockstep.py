"""Lockstep bookkeeping: which answers the sim waits for, who has answered, when to give up.

Protocol (docs/controllers.md, "Lockstep step by step"): after every control step (a physics step whose index
is a multiple of control_period_steps) the sim publishes the state stamped with its simulated time t and waits.
Each input of a pantograph that has a publisher connected answers with header.stamp = t (copied from the state
it reacted to): the actuator input (a controller's command) and the base-motion input (a vehicle model's roof
state), each a LockstepInput. When every awaited input has answered t, the sim applies the answers and runs the
next control period. Answers with any other stamp are not applied (they would make the result depend on timing)
and are counted. If an answer does not come within the timeout, the held ones are used, the timeout is counted
and reported, and the sim goes on. After MISSED_IN_A_ROW_LIMIT control steps in a row without the awaited answer
on an input (silent, or answering other stamps), the sim stops waiting for it until its publisher reconnects or
the run restarts: a dead or wrong controller costs at most that many timeouts per run, not one per control step.

LockstepGate is one wait at a time; LockstepRun is a run of them (waiting for controllers or vehicle models
before the first step, the first wait's re-sent state, the log). Pure logic, no ROS; the wall clock is passed in.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable, Iterable, NamedTuple, Optional, Sequence, Union

#: Control steps in a row without the awaited answer after which an input is no longer waited for (until its
#: publisher reconnects or the run restarts).
MISSED_IN_A_ROW_LIMIT = 3

ACTUATOR = 'actuator'          # pantograph/actuator_force, answered by a controller
BASE_MOTION = 'base_motion'    # pantograph/base_motion, answered by a vehicle model

#: Who answers on an input and what an answer is called, for the log.
_ROLES = {ACTUATOR: ('controller', 'command'), BASE_MOTION: ('vehicle model', 'base-motion message')}


class LockstepInput(NamedTuple):
    """One input the sim may wait for: pantograph `pantograph`'s actuator or base-motion input."""
    pantograph: int
    kind: str = ACTUATOR

    @property
    def answerer(self) -> str:
        return _ROLES[self.kind][0]

    @property
    def answer(self) -> str:
        return _ROLES[self.kind][1]


#: An input, or a plain pantograph index for its actuator input.
InputKey = Union[LockstepInput, int]


def as_input(key: InputKey) -> LockstepInput:
    return key if isinstance(key, LockstepInput) else LockstepInput(key)


def connected_inputs(actuators: Sequence[bool], base_motions: Sequence[bool]) -> list[LockstepInput]:
    """The inputs with a publisher connected, given per pantograph whether its actuator input and its
    base-motion input have one."""
    return ([LockstepInput(i) for i, on in enumerate(actuators) if on]
            + [LockstepInput(i, BASE_MOTION) for i, on in enumerate(base_motions) if on])


@dataclass
class LockstepCounters:
    waits: int = 0               # control steps that waited for an answer
    answered: int = 0            # ... and got it
    timeouts: int = 0            # ... and gave up after the timeout
    withdrawn: int = 0           # ... and ended because the publisher left the graph
    unattended: int = 0          # control steps with no publisher connected (nothing to wait for)
    republished: int = 0         # first wait after start/reset: state published again (LockstepRun)
    other_stamps: int = 0        # answers received during a wait with another stamp than the awaited one
    given_up: int = 0            # inputs no longer waited for after MISSED_IN_A_ROW_LIMIT misses
    total_wait_s: float = 0.0
    max_wait_s: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Miss:
    """An input whose answer did not come in a wait: what arrived instead (None: nothing)."""
    input: LockstepInput
    expected_ns: int
    received_ns: Optional[int]
    in_a_row: int
    given_up: bool

    def describe(self, pantograph_name: str, timeouts: int) -> str:
        """The log line: what was expected, what came; once given up, why and what now."""
        answer, answerer = self.input.answer, self.input.answerer
        expected = f'stamp {self.expected_ns} ns (t = {self.expected_ns * 1e-9:.6f} s)'
        if self.received_ns is None:
            got = f'no {answer} at all'
        else:
            off_ms = (self.received_ns - self.expected_ns) * 1e-6
            got = f'a {answer} stamped {self.received_ns} ns ({off_ms:+.6g} ms off)'
        on = '' if self.input.kind == ACTUATOR else f' ({self.input.kind})'
        if not self.given_up:
            return (f'lockstep: {pantograph_name}{on}: no answer to the state t = {self.expected_ns * 1e-9:.6f} s: '
                    f'expected {expected}, received {got}; using the held {answer} ({timeouts} timeouts so far)')
        what = 'answers the wrong state' if self.received_ns is not None else 'does not answer'
        return (f'lockstep: the {answerer} of {pantograph_name} {what}: {self.in_a_row} control steps in a row '
                f'without the awaited answer (expected {expected}, received {got}). A {answer} must copy '
                f'header.stamp of the state it answers. Not waiting for it any more in this run: its {answer}s are '
                'not applied until it reconnects or the sim is reset')


class LockstepGate:
    """One wait at a time for the answers of a set of inputs (LockstepInput; a plain index i stands for
    pantograph i's actuator input)."""

    def __init__(self, control_period_steps: int, timeout_s: float,
                 missed_limit: int = MISSED_IN_A_ROW_LIMIT):
        if control_period_steps < 1:
            raise ValueError('control_period_steps must be >= 1')
        self.control_period_steps = control_period_steps
        self.timeout_s = timeout_s
        self.missed_limit = missed_limit
        self.counters = LockstepCounters()
        self._stamp_ns: Optional[int] = None
        self._pending: set[LockstepInput] = set()
        self._since_s = 0.0
        self._seen: dict[LockstepInput, int] = {}     # input -> last other stamp received in this wait
        self._missed: dict[LockstepInput, int] = {}   # input -> waits in a row without the awaited answer
        self._given_up: set[LockstepInput] = set()

    def is_control_step(self, step_index: int) -> bool:
        return step_index % self.control_period_steps == 0

    # -- one wait ------------------------------------------------------------------------------------------------
    def begin(self, stamp_ns: int, now_s: float, pantographs: Iterable[InputKey]) -> bool:
        """Start waiting for the answers to the state stamped `stamp_ns` on `pantographs` (the inputs with a
        publisher connected; those given up on are left out). Returns False (and counts it) when there is no
        one to wait for."""
        pending = {as_input(key) for key in pantographs} - self._given_up
        self._seen = {}
        if not pending:
            self.counters.unattended += 1
            self._stamp_ns = None
            return False
        self.counters.waits += 1
        self._stamp_ns = stamp_ns
        self._pending = pending
        self._since_s = now_s
        return True

    @property
    def waiting(self) -> bool:
        return self._stamp_ns is not None

    @property
    def awaited_stamp_ns(self) -> Optional[int]:
        return self._stamp_ns

    @property
    def given_up(self) -> frozenset:
        """The inputs given up on in this run."""
        return frozenset(self._given_up)

    def offer(self, key: InputKey, stamp_ns: int) -> bool:
        """An answer arrived on an input. True if it is an awaited one (the caller applies it), False if it must
        be ignored (another stamp, nothing awaited, or a duplicate)."""
        key = as_input(key)
        if self._stamp_ns is None or key not in self._pending:
            return False
        if stamp_ns != self._stamp_ns:
            self._seen[key] = stamp_ns
            self.counters.other_stamps += 1
            return False
        self._pending.discard(key)
        self._missed.pop(key, None)
        return True

    def answered(self, now_s: float) -> bool:
        """All awaited answers are in: ends the wait (counted) and returns True."""
        if self._stamp_ns is None or self._pending:
            return False
        self.counters.answered += 1
        self._end(now_s)
        return True

    def timed_out(self, now_s: float, timeout_s: Optional[float] = None) -> Optional[list[Miss]]:
        """The wait has lasted longer than the timeout: ends it (counted) and returns who missed it (a list,
        empty never), else None."""
        limit = self.timeout_s if timeout_s is None else timeout_s
        if self._stamp_ns is None or now_s - self._since_s <= limit:
            return None
        self.counters.timeouts += 1
        misses = [self._miss(i) for i in sorted(self._pending)]
        self._end(now_s)
        return misses

    def check_answers(self) -> list[Miss]:
        """While a state is being re-sent (first wait): every input that answered it with another stamp
        since the last call has missed once more (returned); the wait ends if none is left to wait for."""
        misses = [self._miss(i) for i in sorted(self._pending) if i in self._seen]
        self._seen = {}
        for miss in misses:
            if miss.given_up:
                self._pending.discard(miss.input)
        if self._stamp_ns is not None and not self._pending:
            self._stamp_ns = None
        return misses

    def _miss(self, key: LockstepInput) -> Miss:
        in_a_row = self._missed.get(key, 0) + 1
        self._missed[key] = in_a_row
        give_up = in_a_row >= self.missed_limit
        if give_up and key not in self._given_up:
            self._given_up.add(key)
            self.counters.given_up += 1
        return Miss(key, self._stamp_ns, self._seen.get(key), in_a_row, give_up)

    def withdraw(self, key: InputKey, now_s: float) -> bool:
        """The input's publisher has left (none on its topic any more): stop waiting for it. True if that ended
        the wait."""
        key = as_input(key)
        self._missed.pop(key, None)
        if self._stamp_ns is None or key not in self._pending:
            return False
        self._pending.discard(key)
        if self._pending:
            return False
        self.counters.withdrawn += 1
        self._end(now_s)
        return True

    def readmit(self, key: InputKey) -> None:
        """A publisher connected (again) on the input: wait for it from the next control step on."""
        key = as_input(key)
        self._given_up.discard(key)
        self._missed.pop(key, None)

    def waited_s(self, now_s: float) -> float:
        return now_s - self._since_s if self._stamp_ns is not None else 0.0

    def cancel(self) -> None:
        """Drop the current wait without counting it (a manual step)."""
        self._stamp_ns = None
        self._pending = set()
        self._seen = {}

    def restart(self) -> None:
        """A new run: no wait, and every input is waited for again."""
        self.cancel()
        self._missed.clear()
        self._given_up.clear()

    def _end(self, now_s: float) -> None:
        waited = now_s - self._since_s
        self.counters.total_wait_s += waited
        self.counters.max_wait_s = max(self.counters.max_wait_s, waited)
        self._stamp_ns = None
        self._pending = set()
        self._seen = {}


#: First wait after start/reset: the state is sent again this often until it is answered, in case the first
#: answer got lost while DDS endpoints were still being matched.
REPUBLISH_S = 0.2
#: With several pantographs: after the first one has a publisher connected, give the others this long.
SETTLE_S = 1.0


class LockstepRun:
    """Lockstep over one run of the sim: before the first step, wait for controllers (or vehicle models) to
    connect; the first wait re-sends the state until it is answered; then each control step waits through the
    gate.

    The node hands in what is ROS: `log` (a logger), `warn(key, text)` (throttled warning) and, per call, the
    graph's answers (which inputs have a publisher) and `republish()` (send the kept state again)."""

    def __init__(self, gate: LockstepGate, pantograph_names: Sequence[str], log, warn):
        self.gate = gate
        self.names = list(pantograph_names)
        self._log = log
        self._warn = warn
        self.restart(0.0)

    def restart(self, now_s: float) -> None:
        """A new run at t = 0: wait for controllers again before the first step."""
        self.gate.restart()
        self.starting = True        # no step until a controller is connected (or the start timeout)
        self.first_wait = False     # the first wait: the state is re-sent until answered
        self._started_s = now_s
        self._connected_at_s: Optional[float] = None
        self._last_republish_s = 0.0

    def ready_to_start(self, now_s: float, ready: Sequence[InputKey], everyone: bool, start_timeout_s: float,
                       topics: Sequence[str]) -> bool:
        """Before the first step: True once a controller (or vehicle model) is connected both ways for every
        pantograph, or for one and SETTLE_S has passed, or the start timeout is over (`ready`: the inputs
        connected both ways; `everyone`: every pantograph has one)."""
        if ready and self._connected_at_s is None:
            self._connected_at_s = now_s
        settled = self._connected_at_s is not None and now_s - self._connected_at_s > SETTLE_S
        waited = now_s - self._started_s
        if not (everyone or settled):
            if waited <= start_timeout_s:
                self._warn('lockstep_start',
                           'lockstep: waiting for a controller or vehicle model on ' + ', '.join(topics))
                return False
            self._log.warning(f'lockstep: no controller connected after {waited:.1f} s: starting anyway')
        self.starting = False
        self.first_wait = True
        return True

    def manual_step(self) -> None:
        """A manual step (paused): it uses the held commands, nothing is waited for."""
        self.gate.cancel()
        self.starting = False

    def begin_wait(self, stamp_ns: int, now_s: float, controlled: Iterable[InputKey]) -> None:
        """A control step was published: wait for the answers on the inputs with a publisher."""
        if self.gate.begin(stamp_ns, now_s, controlled):
            self._last_republish_s = now_s

    def answered(self, now_s: float) -> bool:
        """An awaited answer was applied: True if that ended the wait."""
        if self.gate.answered(now_s):
            self.first_wait = False
            return True
        return False

    def controller_changed(self, i: InputKey, connected: bool, now_s: float, sim_time_s: float) -> None:
        """The last publisher on input i (a plain index: pantograph i's actuator) left, or one came
        (publisher_watch.py)."""
        i = as_input(i)
        if connected:
            self.gate.readmit(i)
        elif self.gate.withdraw(i, now_s):
            self.first_wait = False
            self._log.warning(f'lockstep: {self.names[i.pantograph]}: {i.answerer} gone: not waiting for it '
                              f'(t = {sim_time_s:.6f} s)')

    def check_wait(self, now_s: float, start_timeout_s: float, republish: Callable[[], None]) -> None:
        """While waiting (each tick): the timeouts; in the first wait, the state re-sent every REPUBLISH_S."""
        gate = self.gate
        if self.first_wait:
            # The first answer may have been lost while DDS was matching endpoints: send the state again (not
            # recorded; the example controller answers a repeated stamp with the same command, stateless).
            misses = gate.timed_out(now_s, start_timeout_s)
            if misses is not None:
                self.first_wait = False
                self._log.warning('lockstep: no answer to the first state: going on without')
                self._report(misses)
            elif now_s - self._last_republish_s > REPUBLISH_S:
                # each re-send answered with another stamp is a miss: a wrong controller is given up on quickly
                self._report(gate.check_answers())
                if not gate.waiting:
                    self.first_wait = False
                    return
                republish()
                gate.counters.republished += 1
                self._last_republish_s = now_s
            return
        misses = gate.timed_out(now_s)
        if misses is not None:
            self._report(misses)

    def _report(self, misses: Iterable[Miss]) -> None:
        """Say what arrived instead of the awaited answer; once, loudly, when an input is given up on."""
        for miss in misses:
            text = miss.describe(self.names[miss.input.pantograph], self.gate.counters.timeouts)
            if miss.given_up:
                self._log.error(text)
            else:
                self._warn(f'lockstep_miss{miss.input.pantograph}_{miss.input.kind}', text)

    def summary(self) -> str:
        """The end-of-pass log line."""
        c = self.gate.counters
        mean_ms = 1000.0 * c.total_wait_s / c.waits if c.waits else 0.0
        return (f'lockstep: {c.waits} waits, {c.answered} answered, {c.timeouts} timeouts, '
                f'{c.unattended} without controller, mean wait {mean_ms:.3f} ms, max {1000.0 * c.max_wait_s:.1f} ms')
