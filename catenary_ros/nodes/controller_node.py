"""The example active pantograph `controller` (`ros2 run catenary_ros controller`).

Subscribes to `contact/force` (and, when panhead damping is on, `pantograph/joint_states`), answers every state
with an actuator command on `pantograph/actuator_force` whose header.stamp is the stamp of the state it reacted
to. That one rule makes it work in both modes of `sim`: free-running (the sim holds the latest command) and
lockstep (the sim waits for exactly that stamp). The control law (control.py) only uses the stamps for time,
so the same states give the same commands, bit for bit.

For a train with several pantographs run one controller per pantograph in its namespace:
`controller --ros-args -r __ns:=/leading` (then `contact/force` is `/leading/contact/force`).
"""
from __future__ import annotations

import sys
from typing import Optional

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from catenary_ros.nodes import messages as m
from catenary_ros.nodes.control import ContactForceController, ControllerGains
from catenary_ros.nodes.parameters import ParamSpec, ParameterError, spec_table, check_values, declare

NODE_NAME = 'controller'
_DEFAULTS = ControllerGains()

CONTROLLER_PARAMETERS = spec_table([
    ParamSpec('setpoint_n', float, _DEFAULTS.setpoint_n, 'Contact force to hold.', low=0.0, high=1000.0,
              unit='N'),
    ParamSpec('kp', float, _DEFAULTS.kp, 'Proportional gain [N of actuator force per N of force error].',
              low=0.0, high=100.0),
    ParamSpec('ki', float, _DEFAULTS.ki, 'Integral gain.', low=0.0, high=10000.0, unit='1/s'),
    ParamSpec('kd', float, _DEFAULTS.kd, 'Derivative gain (on the filtered error).', low=0.0, high=10.0,
              unit='s'),
    ParamSpec('lowpass_hz', float, _DEFAULTS.lowpass_hz,
              'Cutoff of the first-order low-pass on the measured contact force; 0 = unfiltered.',
              low=0.0, high=10000.0, unit='Hz'),
    ParamSpec('max_force_n', float, _DEFAULTS.max_force_n, 'Saturation of the command (anti-windup).',
              low=0.0, low_exclusive=True, high=1.0e5, unit='N'),
    ParamSpec('panhead_damping_ns_m', float, _DEFAULTS.panhead_damping_ns_m,
              'Extra damping on the panhead velocity (from pantograph/joint_states, paired by stamp); 0 = off.',
              low=0.0, high=1.0e5, unit='N s/m'),
])

#: States kept while waiting for their partner message (force <-> joint state with the same stamp).
_PAIRING_BUFFER = 1000


class ControllerNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        values = {name: declare(self, spec) for name, spec in CONTROLLER_PARAMETERS.items()}
        self.law = ContactForceController(ControllerGains(**values))
        qos = m.qos(m.FAST_QOS_DEPTH)
        self._pub = self.create_publisher(WrenchStamped, m.ACTUATOR_FORCE, qos)
        self.create_subscription(WrenchStamped, m.CONTACT_FORCE, self._on_force, qos)
        self.create_subscription(JointState, m.JOINT_STATES, self._on_joints, qos)
        self._forces: dict[int, WrenchStamped] = {}
        self._velocities: dict[int, float] = {}
        self.commands_sent = 0
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)
        g = self.law.gains
        self.get_logger().info(f'set-point {g.setpoint_n:g} N, kp {g.kp:g}, ki {g.ki:g} 1/s, kd {g.kd:g} s, '
                               f'low-pass {g.lowpass_hz:g} Hz, limit +/-{g.max_force_n:g} N; answering '
                               f'{self.resolve_topic_name(m.CONTACT_FORCE)} on {self._pub.topic_name}')

    @property
    def _uses_velocity(self) -> bool:
        return self.law.gains.panhead_damping_ns_m > 0.0

    def _on_force(self, msg: WrenchStamped) -> None:
        stamp_ns = m.stamp_to_ns(msg.header.stamp)
        if not self._uses_velocity:
            self._answer(msg, stamp_ns, 0.0)
            return
        velocity = self._velocities.pop(stamp_ns, None)
        if velocity is None:
            self._remember(self._forces, stamp_ns, msg)
        else:
            self._answer(msg, stamp_ns, velocity)

    def _on_joints(self, msg: JointState) -> None:
        if not self._uses_velocity or not msg.velocity:
            return
        stamp_ns = m.stamp_to_ns(msg.header.stamp)
        velocity = float(msg.velocity[-1])          # top mass = panhead
        force = self._forces.pop(stamp_ns, None)
        if force is None:
            self._remember(self._velocities, stamp_ns, velocity)
        else:
            self._answer(force, stamp_ns, velocity)

    @staticmethod
    def _remember(buffer: dict, stamp_ns: int, value) -> None:
        buffer[stamp_ns] = value
        while len(buffer) > _PAIRING_BUFFER:          # a partner that never comes must not grow memory
            buffer.pop(next(iter(buffer)))

    def _answer(self, state: WrenchStamped, stamp_ns: int, velocity: float) -> None:
        command = WrenchStamped()
        command.header.stamp = state.header.stamp        # the stamp of the state this command answers
        command.header.frame_id = state.header.frame_id
        command.wrench.force.z = self.law.update(stamp_ns, state.wrench.force.z, velocity)
        self._pub.publish(command)
        self.commands_sent += 1

    def _validate(self, params) -> SetParametersResult:
        reason = check_values(CONTROLLER_PARAMETERS, {p.name: p.value for p in params})
        return SetParametersResult(successful=reason is None, reason=reason or '')

    def _apply(self, params) -> None:
        for param in params:
            if param.name in CONTROLLER_PARAMETERS:
                setattr(self.law.gains, param.name, param.value)
                self.get_logger().info(f'{param.name} = {param.value!r}')


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = ControllerNode()
    except ParameterError as exc:
        print(f'[controller] error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
