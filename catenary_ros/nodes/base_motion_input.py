"""The roof state of one pantograph from `pantograph/base_motion` (sensor_msgs/JointState: position [z_b] m,
velocity [z_b'] m/s): the actuator command's rules (actuator.py): the latest message held, a non-finite one
rejected, stale after `timeout_s` of simulated time, and then the roof back to the model's motion (or rest). The
messages are taken at step boundaries as the commands are (command_intake.py), so one taken before step k acts
in step k; in lockstep only the answer to the awaited state is held (lockstep.py, a BASE_MOTION input).

Pure logic, no ROS: the sim node feeds BaseMotionInputs the messages and asks it, before every step, to give
the core the held states."""
from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

from catenary_ros.nodes.lockstep import BASE_MOTION, LockstepInput


class BaseMotionInput:
    def __init__(self, timeout_s: float):
        self.timeout_s = timeout_s        # 0 = never stale
        self.received = self.rejected = self.stale_events = 0
        self.lockstep_ignored = 0         # lockstep: messages whose stamp is not the awaited one (not applied)
        self._state: Optional[tuple[float, float]] = None
        self._received_at_s = 0.0
        self._stale = False

    def receive(self, z_m: float, z_dot_mps: float, sim_time_s: float) -> bool:
        """Take a message; False (and nothing changes) for a non-finite one."""
        self.received += 1
        if not (math.isfinite(z_m) and math.isfinite(z_dot_mps)):
            self.rejected += 1
            return False
        self._state, self._received_at_s, self._stale = (float(z_m), float(z_dot_mps)), sim_time_s, False
        return True

    def clear(self) -> None:
        self._state, self._stale = None, False

    def state_for_step(self, sim_time_s: float) -> tuple[Optional[tuple[float, float]], bool]:
        """(z_b, z_b') for the step at `sim_time_s` (None: none held, or stale), and whether it just went stale."""
        if self._state is None or self._stale:
            return None, False
        if self.timeout_s > 0.0 and sim_time_s - self._received_at_s > self.timeout_s + 1e-9:
            self._stale = True
            self.stale_events += 1
            return None, True
        return self._state, False


class BaseMotionInputs:
    """The roof inputs of every pantograph of a model: messages in (with the warnings), the held states handed
    to the simulation before a step. `warn(key, text)` is the node's throttled warning."""

    def __init__(self, pantograph_names, timeout_s: float, warn: Callable[[str, str], None]):
        self.names = list(pantograph_names)
        self.inputs = [BaseMotionInput(timeout_s) for _ in self.names]
        self._warn = warn

    def take(self, i: int, msg, sim_time_s: float, gate=None) -> bool:
        """A message (command_intake.RoofState) taken for pantograph i before the step at `sim_time_s`. With a
        lockstep gate only the awaited answer is held: False (counted, neither applied nor to be recorded) for
        any other; True when it was handed on (held, or warned about and ignored)."""
        if gate is not None and not gate.offer(LockstepInput(i, BASE_MOTION), msg.stamp_ns):
            self.inputs[i].lockstep_ignored += 1
            return False
        self.receive(i, msg.position, msg.velocity, sim_time_s)
        return True

    def counters(self, i: int) -> dict:
        """Pantograph i's counts, for /diagnostics."""
        base = self.inputs[i]
        return {'base_motion_received': base.received, 'base_motion_rejected_nonfinite': base.rejected,
                'base_motion_stale_events': base.stale_events, 'base_motion_lockstep_ignored': base.lockstep_ignored}

    def receive(self, i: int, position: Sequence[float], velocity: Sequence[float], sim_time_s: float) -> bool:
        """A base_motion message for pantograph i; False for one without a position (ignored)."""
        if len(position) < 1:
            self._warn(f'base{i}', f'{self.names[i]}: base_motion message without a position: ignored')
            return False
        z_dot = velocity[0] if len(velocity) else 0.0
        if not self.inputs[i].receive(position[0], z_dot, sim_time_s):
            self._warn(f'base{i}', f'{self.names[i]}: non-finite base_motion rejected; holding the previous one')
        return True

    def clear(self, sim) -> None:
        """A new run: nothing held, every roof back to the model's motion."""
        for i, base in enumerate(self.inputs):
            base.clear()
            sim.set_base_state(i, None)

    def apply(self, sim, t_s: float) -> None:
        """Before the step at `t_s`: each pantograph's held roof state (or the model's motion once stale)."""
        for i, base in enumerate(self.inputs):
            state, went_stale = base.state_for_step(t_s)
            if went_stale:
                self._warn(f'base_stale{i}', f'{self.names[i]}: base_motion is stale (none for more than '
                           f'{base.timeout_s:g} s of simulated time): the roof back to the model\'s motion')
            if state is None:
                sim.set_base_state(i, None)
            else:
                sim.set_base_state(i, *state)
