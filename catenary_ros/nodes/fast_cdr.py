"""Fast path for the per-step topics: their CDR bytes patched into templates instead of built and serialized.

Why: at 1 kHz the node publishes 7 messages per step (/clock and the six fast topics). Building them as rclpy
message objects and serializing them costs ~80 us per step (~25 % of the loop; profiled with py-spy), more
than half the cost of the physics step itself. Their layout is fixed for a node's lifetime (same frame ids,
joint names and array lengths), so each is serialized once by rclpy from a sample with distinctive values (the
template), the byte offset of every numeric field and of the header stamp is located by those values, and each
step only writes its numbers into a copy (~10 us for all). The bytes are rclpy's, the values exactly the ones
messages.SampleMessages would put in (test/test_node_fastpath.py decodes and compares).

A template that cannot be located unambiguously raises ValueError; the node then uses the plain path.
"""
from __future__ import annotations

import struct
from types import SimpleNamespace
from typing import Callable, Sequence

from catenary_ros.nodes import messages as m

_CDR_LE = b'\x00\x01'
_STAMP = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_SENTINEL_SEC, _SENTINEL_NSEC = 0x5EED_4321, 912_345_678


def _sentinel(k: int) -> float:
    """Distinct doubles whose bytes do not occur by chance in a small message."""
    return -1.234567891e300 * (1.0 + 1e-6 * k)


def _fields(n_masses: int) -> dict[str, list[Callable]]:
    """Per topic, the numeric fields written each step (as functions of a PantographSample)."""
    joint = ([lambda s, j=j: s.positions_m[j] for j in range(n_masses)]
             + [lambda s, j=j: s.velocities_mps[j] for j in range(n_masses)]
             + [lambda s: s.actuator_force_n])
    return {
        m.CONTACT_FORCE: [lambda s: s.contact_force_n],
        m.JOINT_STATES: joint,
        m.PANHEAD_HEIGHT: [lambda s: s.position_m, lambda s: s.positions_m[-1]],
        m.UPLIFT: [lambda s: s.position_m, lambda s: s.uplift_m],
        m.SUPPORT_UPLIFT: [lambda s: s.nearest_support_x_m, lambda s: s.nearest_support_uplift_m],
    }


def _sentinel_sample(n_masses: int):
    ks = iter(range(1000))
    return SimpleNamespace(
        contact_force_n=_sentinel(next(ks)), in_contact=True,
        positions_m=[_sentinel(next(ks)) for _ in range(n_masses)],
        velocities_mps=[_sentinel(next(ks)) for _ in range(n_masses)],
        actuator_force_n=_sentinel(next(ks)), position_m=_sentinel(next(ks)), uplift_m=_sentinel(next(ks)),
        nearest_support_x_m=_sentinel(next(ks)), nearest_support_uplift_m=_sentinel(next(ks)))


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:
        raise ValueError(f'CDR template: {what} not found exactly once')
    return at


class _Template:
    def __init__(self, data: bytes, what: str, getters: Sequence[Callable] = (), sentinel_sample=None):
        if data[:2] != _CDR_LE:
            raise ValueError(f'CDR template {what}: not little-endian CDR')
        self.data = data
        self.stamp_at = _find_once(data, _STAMP.pack(_SENTINEL_SEC, _SENTINEL_NSEC), f'{what} stamp')
        self.fields = [(_find_once(data, _F64.pack(get(sentinel_sample)), f'{what} field {i}'), get)
                       for i, get in enumerate(getters)]

    def fill(self, sec: int, nsec: int, sample=None) -> bytes:
        buf = bytearray(self.data)
        _STAMP.pack_into(buf, self.stamp_at, sec, nsec)
        pack = _F64.pack_into
        for offset, get in self.fields:
            pack(buf, offset, get(sample))
        return bytes(buf)


class SampleCdr:
    """CDR bytes of SampleMessages(pantograph_name, mass_names).build(stamp(t_ns), sample), per topic."""

    def __init__(self, pantograph_name: str, mass_names: Sequence[str]):
        from rclpy.serialization import serialize_message
        n = len(mass_names)
        sentinel = _sentinel_sample(n)
        stamp = m.stamp(_SENTINEL_SEC * 1_000_000_000 + _SENTINEL_NSEC)
        built = m.SampleMessages(pantograph_name, mass_names).build(stamp, sentinel)
        fields = _fields(n)
        self._templates = {topic: _Template(serialize_message(built[topic]), topic, fields[topic], sentinel)
                           for topic in fields}
        self._in_contact = {flag: serialize_message(m.Bool(data=flag)) for flag in (False, True)}
        if set(self._templates) | {m.IN_CONTACT} != set(built):
            raise ValueError('CDR template: the fast topics changed; update fast_cdr._fields')

    def serialize(self, time_ns: int, sample) -> dict[str, bytes]:
        sec, nsec = divmod(time_ns, 1_000_000_000)
        out = {topic: t.fill(sec, nsec, sample) for topic, t in self._templates.items()}
        out[m.IN_CONTACT] = self._in_contact[bool(sample.in_contact)]
        return out


class ClockCdr:
    """CDR bytes of rosgraph_msgs/Clock(clock=stamp(t_ns))."""

    def __init__(self):
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock
        stamp = m.stamp(_SENTINEL_SEC * 1_000_000_000 + _SENTINEL_NSEC)
        self._template = _Template(serialize_message(Clock(clock=stamp)), '/clock')

    def serialize(self, time_ns: int) -> bytes:
        sec, nsec = divmod(time_ns, 1_000_000_000)
        return self._template.fill(sec, nsec)
