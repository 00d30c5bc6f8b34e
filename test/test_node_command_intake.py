"""The bounded intake (nodes/command_intake.py): fields read from CDR as rclpy writes them (commands, roof
states), the bound."""

import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from catenary_ros.nodes.command_intake import CommandIntake, decode_joint_state, decode_wrench_stamped  # noqa: E402


def _command(force_n: float, sec: int = 0, nanosec: int = 0, frame: str = '') -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 1.5, -2.5, force_n
    msg.wrench.torque.z = 7.0
    return msg


@pytest.mark.parametrize('frame', ['', 'a', 'ab', 'abc', 'abcd', 'pantograph', 'x' * 13])
@pytest.mark.parametrize('force_n', [0.0, -123.456, 1e300, float('inf')])
def test_stamp_and_force_are_read_from_the_bytes_rclpy_serializes(frame, force_n):
    data = serialize_message(_command(force_n, 1_234_567, 999_999_999, frame))
    cmd = decode_wrench_stamped(data, WrenchStamped)
    assert cmd.stamp_ns == 1_234_567 * 1_000_000_000 + 999_999_999
    assert cmd.force_n == force_n
    assert cmd.data is data


def test_bytes_that_are_not_cdr_are_refused_without_a_type_to_deserialize_them():
    with pytest.raises(ValueError):
        decode_wrench_stamped(b'\x00\x07\x00\x00' + bytes(60))


def _roof(frame: str, names, position, velocity, sec: int = 0) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, 999_999_999, frame
    msg.name, msg.position, msg.velocity, msg.effort = list(names), list(position), list(velocity), [3.0, 4.0]
    return msg


@pytest.mark.parametrize('frame', ['', 'a', 'abc', 'roof'])
@pytest.mark.parametrize('names', [[], ['base'], ['a', 'bb', 'ccc'], ['x' * 13]])
@pytest.mark.parametrize('position', [[], [0.0125], [-1e-3, 2.0, 3.0], [float('nan')]])
@pytest.mark.parametrize('velocity', [[], [0.5], [-2.5, 1.0]])
def test_stamp_position_and_velocity_are_read_from_the_bytes_rclpy_serializes(frame, names, position, velocity):
    data = serialize_message(_roof(frame, names, position, velocity, sec=1_234_567))
    state = decode_joint_state(data)     # no type given: read from the bytes, never deserialized
    assert state.stamp_ns == 1_234_567 * 1_000_000_000 + 999_999_999
    assert str(state.position) == str(tuple(position[:1])) and state.velocity == tuple(velocity[:1])
    assert state.data is data


def test_a_joint_state_cut_short_is_deserialized_or_refused():
    data = serialize_message(_roof('', ['base'], [0.5], [0.1]))
    with pytest.raises(ValueError):
        decode_joint_state(data[:20])
    with pytest.raises(ValueError):
        decode_joint_state(b'\x00\x07\x00\x00' + bytes(60))


class FakeSubscription:
    """What the intake uses of an rclpy Subscription: msg_type and handle.take_message(type, raw)."""
    msg_type = WrenchStamped

    def __init__(self, forces, messages=None):
        self.queue = [serialize_message(_command(f)) for f in forces] if messages is None else \
            [serialize_message(m) for m in messages]
        if messages:
            self.msg_type = type(messages[0])
        self.handle = self
        self.raw_takes = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def take_message(self, msg_type, raw):
        self.raw_takes.append(raw)
        return (self.queue.pop(0), {}) if self.queue else None


def test_a_few_waiting_commands_are_all_used_in_order():
    sub = FakeSubscription([1.0, 2.0, 3.0])
    intake = CommandIntake(limit=10, rest_s=0.002)
    commands, more = intake.take(sub, 0.0)
    assert [c.force_n for c in commands] == [1.0, 2.0, 3.0]
    assert not more and intake.dropped == 0 and sub.queue == []
    assert all(sub.raw_takes)                 # taken as bytes, never deserialized by rclpy


def test_a_flood_takes_one_batch_uses_its_newest_and_counts_the_rest_as_dropped():
    sub = FakeSubscription([float(k) for k in range(25)])
    intake = CommandIntake(limit=10, rest_s=0.002)
    commands, more = intake.take(sub, 0.0)
    assert [c.force_n for c in commands] == [9.0] and more
    assert intake.dropped == 9 and intake.floods == 1
    assert len(sub.queue) == 15               # the rest waits for the next intake
    assert intake.take(sub, 0.001) == ([], True)          # resting: nothing taken until rest_s has passed
    assert len(sub.queue) == 15
    commands, more = intake.take(sub, 0.002)
    assert [c.force_n for c in commands] == [19.0] and more and intake.dropped == 18
    commands, more = intake.take(sub, 0.004)
    assert [c.force_n for c in commands] == [20.0, 21.0, 22.0, 23.0, 24.0] and not more
    assert intake.dropped == 18


def test_the_same_intake_takes_roof_states_with_their_decoder():
    sub = FakeSubscription([], [_roof('', ['base'], [k / 8], [0.1]) for k in range(12)])
    intake = CommandIntake(limit=10, rest_s=0.002, decode=decode_joint_state)
    states, more = intake.take(sub, 0.0)
    assert [s.position for s in states] == [(9 / 8,)] and more and intake.dropped == 9     # a flood: the newest
    states, more = intake.take(sub, 0.002)
    assert [s.position for s in states] == [(10 / 8,), (11 / 8,)] and not more
