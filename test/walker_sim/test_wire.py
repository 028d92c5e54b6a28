"""walker_sim.wire against rclpy.serialization: every layout the stack publishes or reads
round-trips both ways, and the strict parser never accepts bytes that rclpy reads differently."""

from __future__ import annotations

import math
import random
import struct

import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from walker_sim.ros_contract import ANKLE, HIP, JOINT_NAMES, parse_command
from walker_sim.wire import ClockLayout, JointStateLayout, PoseStampedLayout, Vector3StampedLayout

# (names, n_position, n_velocity, n_effort): the simulator's state, the two commands, the
# analysis node's scalars-like named vector, and an empty message.
SHAPES = [
    (JOINT_NAMES, 2, 2, 2),
    ((HIP,), 0, 0, 1),
    ((ANKLE, HIP), 0, 0, 2),
    (tuple(f"scalar_{i}" for i in range(21)), 21, 0, 0),
    ((), 0, 0, 0),
    (("a", "bc", "def", "ghij"), 4, 0, 4),
]
SPECIAL = [0.0, -0.0, 1.5, -1e308, 5e-324, math.inf, -math.inf, math.nan]


def _values(rng: random.Random, n: int) -> list[float]:
    return [rng.choice(SPECIAL) if rng.random() < 0.2 else rng.uniform(-10, 10) for _ in range(n)]


def _stamp(rng: random.Random) -> tuple[int, int]:
    return rng.randrange(-(2**31), 2**31), rng.randrange(0, 2**32)


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def _message(
    names: tuple[str, ...], sec: int, nsec: int, pos: list[float], vel: list[float], eff: list[float]
) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
    msg.name, msg.position, msg.velocity, msg.effort = list(names), pos, vel, eff
    return msg


@pytest.mark.parametrize("shape", SHAPES, ids=lambda s: f"{len(s[0])}names-{s[1]}-{s[2]}-{s[3]}")
def test_joint_state_layout_round_trips_with_rclpy(shape: tuple[tuple[str, ...], int, int, int]) -> None:
    names, n_p, n_v, n_e = shape
    layout = JointStateLayout(names, n_p, n_v, n_e)
    rng = random.Random(len(names) * 7 + n_p)
    for _ in range(200):
        sec, nsec = _stamp(rng)
        pos, vel, eff = _values(rng, n_p), _values(rng, n_v), _values(rng, n_e)
        data = layout.pack(sec, nsec, [*pos, *vel, *eff])
        assert len(data) == layout.size
        # ours -> rclpy
        msg = deserialize_message(data, JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (sec, nsec, "")
        assert tuple(msg.name) == names
        for got, want in ((msg.position, pos), (msg.velocity, vel), (msg.effort, eff)):
            assert len(got) == len(want) and all(_same(g, w) for g, w in zip(got, want, strict=True))
        # rclpy -> ours (rclpy's own bytes, with whatever it leaves in the padding and after the end)
        parsed = layout.parse(serialize_message(_message(names, sec, nsec, pos, vel, eff)))
        assert parsed is not None
        assert parsed[:2] == (sec, nsec)
        assert all(_same(g, w) for g, w in zip(parsed[2], [*pos, *vel, *eff], strict=True))


def test_parse_refuses_other_shapes_names_frames_and_truncations() -> None:
    layout = JointStateLayout(JOINT_NAMES, 2, 2, 2)
    good = layout.pack(1, 2, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    others = [
        _message(("stance_ankle", "hop"), 1, 2, [0.1, 0.2], [0.3, 0.4], [0.5, 0.6]),
        _message(("hip", "stance_ankle"), 1, 2, [0.1, 0.2], [0.3, 0.4], [0.5, 0.6]),
        _message(JOINT_NAMES, 1, 2, [0.1, 0.2], [0.3, 0.4], [0.5]),
        _message(JOINT_NAMES, 1, 2, [0.1, 0.2, 0.3], [0.3, 0.4], [0.5, 0.6]),
        _message(JOINT_NAMES, 1, 2, [], [], []),
    ]
    framed = _message(JOINT_NAMES, 1, 2, [0.1, 0.2], [0.3, 0.4], [0.5, 0.6])
    framed.header.frame_id = "w"
    for msg in [*others, framed]:
        assert layout.parse(serialize_message(msg)) is None
    for n in range(len(good)):
        assert layout.parse(good[:n]) is None
    assert layout.parse(b"\x00\x00\x00\x00" + good[4:]) is None  # big-endian / other encapsulation


def test_parse_agrees_with_rclpy_on_mutated_and_random_bytes() -> None:
    """Whatever bytes the fast parser accepts, rclpy reads as the same message; a mutation in a
    fixed field (names, counts, lengths) is refused. Nothing raises."""
    layout = JointStateLayout(JOINT_NAMES, 2, 2, 2)
    rng = random.Random(3)
    good = layout.pack(5, 6, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    accepted = refused = 0
    for i in range(3000):
        data = bytearray(good)
        for _ in range(rng.randrange(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        if i % 3 == 0:
            data = bytearray(rng.randbytes(rng.randrange(0, 200)))
        elif i % 3 == 1:
            data = data[: rng.randrange(len(data) + 1)] + rng.randbytes(rng.randrange(0, 8))
        raw = bytes(data)
        parsed = layout.parse(raw)
        if parsed is None:
            refused += 1
            continue
        accepted += 1
        msg = deserialize_message(raw, JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == parsed[:2]
        assert tuple(msg.name) == JOINT_NAMES and msg.header.frame_id == ""
        values = [*msg.position, *msg.velocity, *msg.effort]
        assert all(_same(g, w) for g, w in zip(values, parsed[2], strict=True))
    assert accepted > 100 and refused > 1000, (accepted, refused)


def test_pose_and_clock_layouts_round_trip_with_rclpy() -> None:
    rng = random.Random(11)
    pose_layout, clock_layout = PoseStampedLayout("world"), ClockLayout()
    for _ in range(200):
        sec, nsec = _stamp(rng)
        xyz, q = _values(rng, 3), _values(rng, 4)
        msg = deserialize_message(pose_layout.pack(sec, nsec, xyz, q), PoseStamped)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (sec, nsec, "world")
        p, o = msg.pose.position, msg.pose.orientation
        assert all(_same(g, w) for g, w in zip((p.x, p.y, p.z, o.x, o.y, o.z, o.w), [*xyz, *q], strict=True))
        clock = deserialize_message(clock_layout.pack(sec, nsec), Clock)
        assert (clock.clock.sec, clock.clock.nanosec) == (sec, nsec)
        # and rclpy's bytes carry the same fixed parts
        ours = pose_layout.pack(sec, nsec, xyz, q)
        theirs = serialize_message(msg)
        assert pose_layout.matches(theirs)
        assert struct.unpack_from("<iI", theirs, pose_layout.stamp_offset) == (sec, nsec)
        assert len(ours) == pose_layout.size


def test_vector3_stamped_and_value_only_joint_state_round_trip_with_rclpy() -> None:
    """The analysis node's outputs: Vector3Stamped (virtual gravity) and a JointState with
    positions only (analysis/scalars), packed here, read by rclpy, and rclpy's bytes alike."""
    from geometry_msgs.msg import Vector3Stamped

    rng = random.Random(13)
    vec = Vector3StampedLayout("world")
    names = ("a", "bb", "speed")
    scalars = JointStateLayout(names, len(names), 0, 0)
    for _ in range(200):
        sec, nsec = _stamp(rng)
        xyz = _values(rng, 3)
        msg = deserialize_message(vec.pack(sec, nsec, *xyz), Vector3Stamped)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (sec, nsec, "world")
        assert all(_same(g, w) for g, w in zip((msg.vector.x, msg.vector.y, msg.vector.z), xyz, strict=True))
        theirs = serialize_message(msg)
        assert vec.matches(theirs)  # the fixed bytes (rclpy leaves its padding uninitialised)
        got = struct.unpack_from("<3d", theirs, vec.values_offset)
        assert all(_same(g, w) for g, w in zip(got, xyz, strict=True))
        values = _values(rng, 3)
        js = deserialize_message(scalars.pack(sec, nsec, values), JointState)
        assert tuple(js.name) == names and len(js.velocity) == 0 and len(js.effort) == 0
        assert all(_same(g, w) for g, w in zip(js.position, values, strict=True))


def test_pack_refuses_a_wrong_number_of_values() -> None:
    with pytest.raises(ValueError, match="expected 6 values"):
        JointStateLayout(JOINT_NAMES, 2, 2, 2).pack(0, 0, [0.0] * 5)


def test_parse_command_reads_both_command_shapes_and_falls_back_to_rclpy() -> None:
    hip_only = _message((HIP,), 0, 4_000_000, [], [], [0.25])
    both = _message((ANKLE, HIP), 1, 2_000_000, [], [], [0.0, -0.5])
    other = _message((HIP, ANKLE), 1, 2, [0.3, 0.1], [], [0.5, 0.0])  # another shape: rclpy reads it
    assert parse_command(serialize_message(hip_only)) == (4_000_000, (HIP,), (0.25,))
    assert parse_command(serialize_message(both)) == (1_002_000_000, (ANKLE, HIP), (0.0, -0.5))
    ns, names, efforts = parse_command(serialize_message(other)) or (0, [], [])
    assert (ns, list(names), list(efforts)) == (1_000_000_002, [HIP, ANKLE], [0.5, 0.0])


def test_parse_command_returns_none_for_bytes_that_are_no_joint_state() -> None:
    rng = random.Random(5)
    good = serialize_message(_message((HIP,), 0, 2_000_000, [], [], [0.25]))
    bad = [b"", b"\x00\x01", b"\x00\x01\x00\x00" + b"\xff" * 60, good[:20]]
    bad += [rng.randbytes(rng.randrange(0, 120)) for _ in range(300)]
    for data in bad:
        out = parse_command(data)  # never raises
        if out is not None:  # random bytes that happen to be a JointState: rclpy's reading
            msg = deserialize_message(data, JointState)
            assert list(out[1]) == list(msg.name)
    assert parse_command(b"\x00\x01\x00\x00" + b"\xff" * 60) is None
    assert parse_command(good[:20]) is None
