"""Bounded intake of the inputs the sim takes at step boundaries (actuator commands, base motion): no sender on
the domain can stall the sim node's loop.

Each intake takes at most `limit` messages off a subscription's queue, as CDR bytes (rclpy's take without
deserializing costs ~4 us a message on the 2-core machine of bench/, with deserializing ~45 us), and reads the
fields the node uses straight from the bytes (`decode`: the header stamp and force.z of a command, the stamp,
position[0] and velocity[0] of a roof state). The bytes are what the recording stores. An intake that fills up
means a sender outruns the physics (a message acts in the next step at the earliest, so all but the newest
would be superseded unused): only the newest is used, the others are dropped and counted, and the intake rests
for `rest_s` (a tick), so that a flood costs one intake per tick. The input queues hold ACTUATOR_QUEUE_DEPTH =
the limit: a full intake empties one and ends with the newest message; DDS discards older ones without telling,
so `dropped` is a lower bound.
"""
from __future__ import annotations

import struct
from typing import Callable

#: Messages taken per intake, and the depth of the input queues: a 1 kHz controller has one or two waiting
#: per tick; ten is a flood (or a loop stalled for 10 ms, after which the older ones are superseded anyway).
INTAKE_LIMIT = ACTUATOR_QUEUE_DEPTH = 10

_STAMP_LE, _STAMP_BE = struct.Struct('<iIL'), struct.Struct('>iIL')
_F64_LE, _F64_BE = struct.Struct('<d'), struct.Struct('>d')
_U32_LE, _U32_BE = struct.Struct('<I'), struct.Struct('>I')
_CDR_BE, _CDR_LE = b'\x00\x00', b'\x00\x01'     # XCDR1 encapsulation ids (what rmw_fastrtps writes)


class Command:
    """One actuator command as taken: its stamp, the force it asks for, and its CDR bytes (for the recording)."""
    __slots__ = ('stamp_ns', 'force_n', 'data')

    def __init__(self, stamp_ns: int, force_n: float, data: bytes):
        self.stamp_ns, self.force_n, self.data = stamp_ns, force_n, data


def decode_wrench_stamped(data: bytes, msg_type=None) -> Command:
    """stamp and wrench.force.z of a serialized geometry_msgs/WrenchStamped (rclpy's deserializer for other
    encodings, given msg_type)."""
    kind = bytes(data[:2])
    if kind in (_CDR_LE, _CDR_BE) and len(data) >= 16:
        stamp_s, f64 = (_STAMP_LE, _F64_LE) if kind == _CDR_LE else (_STAMP_BE, _F64_BE)
        sec, nanosec, frame_len = stamp_s.unpack_from(data, 4)
        # (CDR aligns each double to 8 bytes from the start of the payload, i.e. after the 4-byte header)
        force_at = (12 + frame_len + 7) & ~7
        z_at = 4 + force_at + 16           # force.x, force.y, force.z
        if z_at + 8 <= len(data):
            return Command(sec * 1_000_000_000 + nanosec, f64.unpack_from(data, z_at)[0], data)
    if msg_type is None:
        raise ValueError(f'not a CDR-encoded WrenchStamped ({len(data)} bytes, encapsulation {kind.hex()})')
    from rclpy.serialization import deserialize_message
    msg = deserialize_message(data, msg_type)
    return Command(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, msg.wrench.force.z, data)


class RoofState:
    """One base-motion message as taken: its stamp, position[:1] and velocity[:1] (z_b [m], z_b' [m/s]; empty
    where the message has none), and its CDR bytes (for the recording)."""
    __slots__ = ('stamp_ns', 'position', 'velocity', 'data')

    def __init__(self, stamp_ns: int, position: tuple, velocity: tuple, data: bytes):
        self.stamp_ns, self.position, self.velocity, self.data = stamp_ns, position, velocity, data


def _first_doubles(data: bytes, at: int, u32, f64) -> tuple[tuple, int]:
    """((first element,) or (), offset after the sequence) of a CDR sequence<double> whose length is at payload
    offset `at` (aligned to 4 there; its elements to 8, when there are any)."""
    at = (at + 3) & ~3
    (count,) = u32.unpack_from(data, 4 + at)
    at += 4
    if count == 0:
        return (), at
    at = (at + 7) & ~7
    first = f64.unpack_from(data, 4 + at)
    return first, at + 8 * count


def decode_joint_state(data: bytes, msg_type=None) -> RoofState:
    """stamp, position[0] and velocity[0] of a serialized sensor_msgs/JointState (rclpy's deserializer for other
    encodings or a message the bytes cannot hold, given msg_type)."""
    kind = bytes(data[:2])
    if kind in (_CDR_LE, _CDR_BE) and len(data) >= 16:
        stamp_s, u32, f64 = ((_STAMP_LE, _U32_LE, _F64_LE) if kind == _CDR_LE else (_STAMP_BE, _U32_BE, _F64_BE))
        try:
            sec, nanosec, frame_len = stamp_s.unpack_from(data, 4)
            at = 12 + frame_len
            at = (at + 3) & ~3
            (names,) = u32.unpack_from(data, 4 + at)
            at += 4
            for _ in range(names):          # each name: its length (aligned to 4), then its characters
                at = (at + 3) & ~3
                (length,) = u32.unpack_from(data, 4 + at)
                at += 4 + length
            position, at = _first_doubles(data, at, u32, f64)
            velocity, _ = _first_doubles(data, at, u32, f64)
            return RoofState(sec * 1_000_000_000 + nanosec, position, velocity, data)
        except struct.error:    # lengths that run past the end: not what a serializer writes
            pass
    if msg_type is None:
        raise ValueError(f'not a CDR-encoded JointState ({len(data)} bytes, encapsulation {kind.hex()})')
    from rclpy.serialization import deserialize_message
    msg = deserialize_message(data, msg_type)
    return RoofState(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, tuple(msg.position[:1]),
                     tuple(msg.velocity[:1]), data)


def take_raw(subscription, limit: int) -> list:
    """Up to `limit` messages waiting on `subscription`, as CDR bytes, oldest first (see messages.take_waiting
    for why the loop takes them itself)."""
    out = []
    with subscription.handle:
        take = subscription.handle.take_message
        msg_type = subscription.msg_type
        while len(out) < limit:
            info = take(msg_type, True)
            if info is None:
                break
            out.append(info[0])
    return out


class CommandIntake:
    """The bounded intake of one input subscription, with the count of what a flood made it drop. `decode(data,
    msg_type)` reads a message's bytes (decode_wrench_stamped for an actuator, decode_joint_state for base
    motion)."""

    def __init__(self, limit: int = INTAKE_LIMIT, rest_s: float = 0.002,
                 decode: Callable[..., object] = decode_wrench_stamped):
        if limit < 1:
            raise ValueError('limit must be >= 1')
        self.limit = limit
        self.rest_s = rest_s
        self.decode = decode
        self.dropped = 0           # taken and discarded unused (a newer one was taken at the same time)
        self.floods = 0            # intakes that filled up
        self._resume_s = -float('inf')

    def take(self, subscription, now_s: float) -> tuple[list, bool]:
        """(messages to use, decoded, oldest first; whether this is a flood: the caller need not look again before
        `rest_s` has passed)."""
        if now_s < self._resume_s:
            return [], True
        datas = take_raw(subscription, self.limit)
        msg_type, decode = subscription.msg_type, self.decode
        if len(datas) < self.limit:
            return [decode(d, msg_type) for d in datas], False
        self.floods += 1
        self._resume_s = now_s + self.rest_s
        self.dropped += len(datas) - 1
        return [decode(datas[-1], msg_type)], True
