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
