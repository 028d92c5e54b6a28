"""walker_analysis.codec: the messages of the analysis through rclpy.serialization, round trips
and one CdrError for bytes that are not the type."""

from __future__ import annotations

import pytest

from walker_analysis import codec


def test_round_trips_and_rclpy_bytes() -> None:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    data = codec.encode_joint_state(1_500_000_123, (0.1, -0.2), (1.0, 2.0), (0.0, 0.5), frame_id="w")
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == ["stance_ankle", "hip"] and msg.header.frame_id == "w"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
    m = codec.decode_joint_state(data)
    assert (m.stamp_ns, m.position, m.velocity, m.effort) == (
        1_500_000_123,
        (0.1, -0.2),
        (1.0, 2.0),
        (0.0, 0.5),
    )
    assert codec.decode_joint_row(data) == (1_500_000_123 * 1e-9, 0.1, -0.2, 1.0, 2.0, 0.0, 0.5)
    assert codec.decode_joint_row(codec.encode_joint_state(5, (0.3,), (), (1.0,), names=("a",))) is None
    pose = codec.encode_pose_stamped(7, (1.25, 0.0, 0.75))
    assert codec.decode_pose_stamped(pose) == (7, "world", (1.25, 0.0, 0.75), (0.0, 0.0, 0.0, 1.0))
    vec = codec.encode_vector3_stamped(2_000_000_001, (1.0, -2.0, 3.5), frame_id="f")
    assert codec.decode_vector3_stamped(vec) == (2_000_000_001, "f", (1.0, -2.0, 3.5))
    assert codec.decode_string(codec.encode_string("héllo")) == "héllo"


@pytest.mark.parametrize("bad", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 12])
def test_bad_bytes_raise_one_error(bad: bytes) -> None:
    with pytest.raises(codec.CdrError, match="not a sensor_msgs/msg/JointState"):
        codec.decode_joint_state(bad)
    with pytest.raises(codec.CdrError, match="not a std_msgs/msg/String"):
        codec.decode_string(bad[:3])


def test_truncated_message() -> None:
    data = codec.encode_joint_state(1, (0.1, -0.2), (1.0, 2.0), (0.0, 0.5))
    with pytest.raises(codec.CdrError):
        codec.decode_joint_state(data[:20])


def _rclpy_row(data: bytes) -> tuple[float, ...] | None:
    """decode_joint_row through rclpy's deserializer only (the fast path's reference)."""
    m = codec.decode(data, codec.JOINT_STATE)
    p, v, e = m.position, m.velocity, m.effort
    if len(p) != 2 or len(v) != 2 or len(e) != 2:
        return None
    stamp = int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)
    return (stamp * 1e-9, p[0], p[1], v[0], v[1], e[0], e[1])


def test_joint_row_fast_path_equals_rclpy() -> None:
    """The simulator's layout is read at fixed offsets: the same row as rclpy's for any stamp and
    values (inf, NaN, -0.0 kept), and other layouts (frame, names, lengths) still go through rclpy."""
    import math
    import random

    rng = random.Random(11)
    specials = [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308]
    for k in range(500):
        stamp = rng.choice([0, 1, 2_000_000_001, rng.randrange(2**31 * 10**9)])
        vals = [rng.choice(specials) if rng.random() < 0.2 else rng.uniform(-30, 30) for _ in range(6)]
        names = ("stance_ankle", "hip") if k % 5 else rng.choice([("a", "b"), ("hip", "stance_ankle")])
        frame = "" if k % 7 else "w"
        data = codec.encode_joint_state(stamp, vals[0:2], vals[2:4], vals[4:6], names=names, frame_id=frame)
        got, want = codec.decode_joint_row(data), _rclpy_row(data)
        assert got is not None and want is not None
        assert [repr(x) for x in got] == [repr(x) for x in want], (k, names, frame)
    assert codec._simulator_joint_states().parse(
        codec.encode_joint_state(3, (0.1, 0.2), (1.0, 2.0), (0.0, 0.5))
    )
    # a third joint, a missing effort: no row, by either path
    three = codec.encode_joint_state(
        3, (0.1, 0.2, 0.3), (1.0, 2.0, 3.0), (0.0, 0.5, 1.0), names=("a", "b", "c")
    )
    assert codec.decode_joint_row(three) is None
    no_effort = codec.encode_joint_state(3, (0.1, 0.2), (1.0, 2.0), ())
    assert codec.decode_joint_row(no_effort) is None
