"""Pre-serialized CDR for the stack's per-tick messages: build once, patch stamp and values.

Pure (struct only, no rclpy). rclpy costs about 150 us a message here, most of it converting a
Python message to its C struct and back; the per-tick messages have a fixed shape (fixed joint
names and array lengths, only the stamp and the values change), so their CDR bytes are a template
with a few fields at fixed offsets. ``Publisher.publish`` takes ``bytes`` (``publish_raw``) and a
``raw=True`` subscription hands its callback the CDR bytes.

Encoding: OMG CDR (XCDR1) little endian, as rmw_fastrtps writes it: a 4-byte encapsulation header
(0x00 0x01 0x00 0x00), then the fields, each aligned to its size relative to the end of the
header (an empty sequence's elements are not aligned); a string is a uint32 length that counts a
trailing NUL, the bytes and the NUL; a sequence is a uint32 count and its elements. Alignment
padding is never compared when reading (rclpy's serializer leaves it uninitialised).

Reading is strict: :meth:`JointStateLayout.parse` returns None for anything that is not exactly
the layout (another shape, other names, a truncation); the caller then falls back
to ``rclpy.serialization.deserialize_message``, so a message of any other valid shape still works
and malformed bytes are judged by rclpy as before. test/walker_sim/test_wire.py round-trips every
layout against rclpy.serialization and fuzzes the parser.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_HEADER = len(ENCAPSULATION)
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")


class _Writer:
    """A tiny CDR writer, used to build templates (alignment relative to the body's start)."""

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)
        self.fixed: list[tuple[int, int]] = [(0, _HEADER)]  # (start, end) of bytes that are not padding

    def _align(self, n: int) -> None:
        while (len(self.buf) - _HEADER) % n:
            self.buf.append(0)

    def _put(self, data: bytes) -> int:
        start = len(self.buf)
        self.buf += data
        self.fixed.append((start, len(self.buf)))
        return start

    def u32(self, value: int) -> int:
        self._align(4)
        return self._put(_U32.pack(value))

    def stamp(self, sec: int, nanosec: int) -> int:
        self._align(4)
        return self._put(_STAMP.pack(sec, nanosec))

    def string(self, text: str) -> None:
        raw = text.encode()
        self.u32(len(raw) + 1)
        self._put(raw + b"\x00")

    def doubles(self, values: Sequence[float]) -> int:
        """A sequence<double>; returns the offset of its first element."""
        self.u32(len(values))
        if not values:  # Fast CDR aligns the elements only when there are some
            return len(self.buf)
        self._align(8)
        return self._put(struct.pack(f"<{len(values)}d", *values))

    def double_array(self, values: Sequence[float]) -> int:
        """Fixed-size doubles (struct fields); returns the offset of the first."""
        self._align(8)
        return self._put(struct.pack(f"<{len(values)}d", *values))


class _Template:
    """Fixed bytes with a few fields patched per message; ``check`` compares the fixed bytes."""

    def __init__(self, w: _Writer, stamp: int, values: Sequence[tuple[int, int]]) -> None:
        self.template = bytes(w.buf)
        self.size = len(self.template)
        self.stamp_offset = stamp
        # What a reader compares: every non-padding byte outside the stamp and the values.
        variable = [(stamp, stamp + 8), *((o, o + 8 * n) for o, n in values)]
        pieces: list[tuple[int, int]] = []
        for start, end in w.fixed:
            if any(vs <= start and end <= ve for vs, ve in variable):
                continue
            if pieces and pieces[-1][1] == start:
                pieces[-1] = (pieces[-1][0], end)
            else:
                pieces.append((start, end))
        self.checks = tuple((s, e, self.template[s:e]) for s, e in pieces)

    def matches(self, data: bytes) -> bool:
        """The fixed bytes are there. Trailing bytes are ignored, as rclpy's deserializer does
        (its own serializer leaves a few: a command it serializes is 60 bytes, 52 of them CDR)."""
        if len(data) < self.size:
            return False
        for s, e, fixed in self.checks:  # noqa: SIM110 (a loop: faster than all() of a generator)
            if data[s:e] != fixed:
                return False
        return True


class JointStateLayout(_Template):
    """sensor_msgs/JointState with frame_id ``frame_id``, joints ``names`` and ``n_position``,
    ``n_velocity``, ``n_effort`` values (each 0 or len(names) in practice)."""

    def __init__(
        self, names: Sequence[str], n_position: int, n_velocity: int, n_effort: int, frame_id: str = ""
    ) -> None:
        self.names = tuple(names)
        self.frame_id = frame_id
        self.counts = (n_position, n_velocity, n_effort)
        w = _Writer()
        stamp = w.stamp(0, 0)
        w.string(frame_id)
        w.u32(len(names))
        for name in names:
            w.string(name)
        offsets = [w.doubles([0.0] * n) for n in self.counts]
        super().__init__(w, stamp, list(zip(offsets, self.counts, strict=True)))
        self.offsets = tuple(offsets)
        self.n_values = sum(self.counts)
        # (offset, Struct of the block, first and end index in the values): non-empty blocks only
        blocks = []
        first = 0
        for off, count in zip(offsets, self.counts, strict=True):
            if count:
                blocks.append((off, struct.Struct(f"<{count}d"), first, first + count))
            first += count
        self._blocks = tuple(blocks)

    def pack(self, sec: int, nanosec: int, values: Sequence[float]) -> bytes:
        """The message's CDR bytes; ``values`` = positions, then velocities, then efforts."""
        if len(values) != self.n_values:
            raise ValueError(f"expected {self.n_values} values, got {len(values)}")
        buf = bytearray(self.template)
        _STAMP.pack_into(buf, self.stamp_offset, sec, nanosec)
        for off, block, a, b in self._blocks:
            block.pack_into(buf, off, *values[a:b])
        return bytes(buf)

    def parse(self, data: bytes) -> tuple[int, int, tuple[float, ...]] | None:
        """(sec, nanosec, positions + velocities + efforts) if ``data`` is exactly this layout."""
        if not self.matches(data):
            return None
        sec, nanosec = _STAMP.unpack_from(data, self.stamp_offset)
        values: tuple[float, ...] = ()
        for off, block, _, _ in self._blocks:
            values += block.unpack_from(data, off)
        return sec, nanosec, values


class _StampedDoubles(_Template):
    """A std_msgs/Header (stamp, frame_id ``frame_id``) then ``n`` fixed doubles, all patched."""

    def __init__(self, frame_id: str, n: int) -> None:
        w = _Writer()
        stamp = w.stamp(0, 0)
        w.string(frame_id)
        first = w.double_array([0.0] * n)
        super().__init__(w, stamp, [(first, n)])
        self.values_offset = first
        head = self.template[stamp + 8 : first]
        self._struct = struct.Struct(f"<{stamp}siI{len(head)}s{n}d")
        self._prefix = self.template[:stamp]
        self._head = head


class PoseStampedLayout(_StampedDoubles):
    """geometry_msgs/PoseStamped with frame_id ``frame_id``: stamp, position, orientation patched."""

    def __init__(self, frame_id: str = "world") -> None:
        super().__init__(frame_id, 7)
        self.pose_offset = self.values_offset

    def pack(
        self, sec: int, nanosec: int, position: Sequence[float], orientation: Sequence[float] = (0, 0, 0, 1)
    ) -> bytes:
        return self._struct.pack(self._prefix, sec, nanosec, self._head, *position, *orientation)


class Vector3StampedLayout(_StampedDoubles):
    """geometry_msgs/Vector3Stamped with frame_id ``frame_id``: stamp and vector patched (the
    analysis node's virtual-gravity outputs)."""

    def __init__(self, frame_id: str = "world") -> None:
        super().__init__(frame_id, 3)

    def pack(self, sec: int, nanosec: int, x: float, y: float, z: float) -> bytes:
        return self._struct.pack(self._prefix, sec, nanosec, self._head, x, y, z)


class ClockLayout(_Template):
    """rosgraph_msgs/Clock: just the stamp."""

    def __init__(self) -> None:
        w = _Writer()
        stamp = w.stamp(0, 0)
        super().__init__(w, stamp, [])
        self._struct = struct.Struct(f"<{stamp}siI")
        self._prefix = self.template[:stamp]

    def pack(self, sec: int, nanosec: int) -> bytes:
        return self._struct.pack(self._prefix, sec, nanosec)
