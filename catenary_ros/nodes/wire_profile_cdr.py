"""Fast path for catenary/wire_profile: the serialized MarkerArray, patched in place instead of rebuilt.

Why: the seed line's profile has ~2,800 points (both wires at every FE node, two per dropper). Building the
geometry_msgs/Point objects and serializing them through rclpy costs ~6 ms per message (~2.5 us per point in
the serializer alone: three Python property reads per point), i.e. a 6 ms stall of the 1 kHz loop 20 times a
second. The message's layout only depends on the number of nodes and droppers, which is fixed for a
Simulation, so the bytes are serialized once by rclpy (the *template*) and each publication only writes the
new coordinates and stamps into a copy (~50 us): same message, same resolution, bytes from rclpy's serializer.

How the places are found: the template is serialized from a profile with distinctive coordinates and a
distinctive stamp; each marker's point array is then located as that exact block of little-endian doubles
(x, y, z per point, as CDR lays out a Point[] sequence), and each header stamp as its (int32 sec, uint32
nanosec) pair. Both must be found exactly where expected (once per block, three stamps), else the
constructor raises and the node falls back to the plain path (messages.wire_profile_markers + serialize).
test/test_node_fastpath.py checks that a patched message deserializes to the plainly built one.
"""
from __future__ import annotations

import struct
from typing import Optional

import numpy as np

from catenary_ros.nodes import messages as m

_CDR_LE = b'\x00\x01'                       # encapsulation header of little-endian CDR
_SENTINEL_SEC, _SENTINEL_NSEC = 0x5EED_1234, 987_654_321
_STAMP = struct.Struct('<iI')


class _Template:
    """Stand-in for core.results.WireProfile with distinctive values (no exact 0.0 other than y)."""

    def __init__(self, n_nodes: int, n_droppers: int):
        self.x_m = 1.0e6 + np.arange(n_nodes) * 0.123
        self.messenger_z_m = 2.0e6 + np.arange(n_nodes) * 0.321
        self.contact_z_m = 3.0e6 + np.arange(n_nodes) * 0.231
        self.dropper_x_m = 4.0e6 + np.arange(n_droppers) * 0.132
        self.dropper_top_z_m = 5.0e6 + np.arange(n_droppers) * 0.213
        self.dropper_bottom_z_m = 6.0e6 + np.arange(n_droppers) * 0.312


def _points_block(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    block = np.zeros((len(x), 3), dtype='<f8')
    block[:, 0], block[:, 2] = x, z
    return block


def _dropper_columns(profile) -> tuple[np.ndarray, np.ndarray]:
    """x and z of the droppers' LINE_LIST: top then bottom of each dropper (as messages.wire_profile_markers)."""
    xs = np.repeat(np.asarray(profile.dropper_x_m, float), 2)
    zs = np.empty(len(xs))
    zs[0::2] = profile.dropper_top_z_m
    zs[1::2] = profile.dropper_bottom_z_m
    return xs, zs


class WireProfileCdr:
    """Serialized wire-profile MarkerArrays for one (n_nodes, n_droppers) layout."""

    def __init__(self, n_nodes: int, n_droppers: int):
        from rclpy.serialization import serialize_message
        self.shape = (n_nodes, n_droppers)
        t = _Template(n_nodes, n_droppers)
        template = serialize_message(m.wire_profile_markers(m.stamp(_SENTINEL_SEC * 10**9 + _SENTINEL_NSEC), t))
        if template[:2] != _CDR_LE:
            raise ValueError('wire profile template: not little-endian CDR')
        dx, dz = _dropper_columns(t)
        blocks = (_points_block(t.x_m, t.messenger_z_m), _points_block(t.x_m, t.contact_z_m),
                  _points_block(dx, dz))
        self._offsets = [self._find_once(template, block.tobytes(), 'point block') for block in blocks]
        stamp = _STAMP.pack(_SENTINEL_SEC, _SENTINEL_NSEC)
        self._stamp_offsets = []
        at = template.find(stamp)
        while at >= 0:
            self._stamp_offsets.append(at)
            at = template.find(stamp, at + 1)
        if len(self._stamp_offsets) != 3:
            raise ValueError(f'wire profile template: {len(self._stamp_offsets)} header stamps found, expected 3')
        self._template = template

    @staticmethod
    def _find_once(data: bytes, block: bytes, what: str) -> int:
        first = data.find(block)
        if first < 0 or (block and data.find(block, first + 1) >= 0):
            raise ValueError(f'wire profile template: {what} not found exactly once')
        return first

    def serialize(self, time_ns: int, profile) -> bytes:
        """CDR bytes of messages.wire_profile_markers(messages.stamp(time_ns), profile)."""
        n_nodes, n_droppers = self.shape
        buf = bytearray(self._template)
        x = np.asarray(profile.x_m, float)
        dx, dz = _dropper_columns(profile)
        for offset, count, xs, zs in ((self._offsets[0], n_nodes, x, profile.messenger_z_m),
                                      (self._offsets[1], n_nodes, x, profile.contact_z_m),
                                      (self._offsets[2], 2 * n_droppers, dx, dz)):
            points = np.frombuffer(buf, dtype='<f8', count=3 * count, offset=offset).reshape(count, 3)
            points[:, 0] = xs
            points[:, 2] = zs
        sec, nsec = divmod(int(time_ns), 1_000_000_000)
        for offset in self._stamp_offsets:
            _STAMP.pack_into(buf, offset, sec, nsec)
        return bytes(buf)


class WireProfileSerializer:
    """Serialized profile for any profile: the patched template, rebuilt when the layout changes; the plain
    path (build the markers, serialize them) if the template cannot be made."""

    def __init__(self):
        self._cdr: Optional[WireProfileCdr] = None
        self.fast = True

    def serialize(self, time_ns: int, profile) -> bytes:
        shape = (len(profile.x_m), len(profile.dropper_x_m))
        if self.fast and (self._cdr is None or self._cdr.shape != shape):
            try:
                self._cdr = WireProfileCdr(*shape)
            except ValueError:
                self.fast = False
        if self.fast:
            return self._cdr.serialize(time_ns, profile)
        from rclpy.serialization import serialize_message
        return serialize_message(m.wire_profile_markers(m.stamp(time_ns), profile))
