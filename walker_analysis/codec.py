"""CDR bytes <-> the few messages the analysis reads and writes, through ``rclpy.serialization``.

``rclpy.serialization`` is rclpy's serializer (the typesupport's CDR, the bytes rosbag2 and DDS
carry), not a node: it needs no context, no init and no graph, so the pure layer may use it here.
It replaced a hand-written XCDR1 codec after a benchmark (README, "Benchmarks"): the codec was
less than 3 times faster for ``walker analyze`` of a 60 s bag, so one serializer, the one every
ROS tool uses, is kept. The message modules are imported on first use (``walker gait`` and the
other ROS-free commands never load them).

Every decoder raises :class:`CdrError` (a ValueError) for bytes that are not the expected type.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

JOINT_STATE = "sensor_msgs/msg/JointState"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
STRING = "std_msgs/msg/String"
VECTOR3_STAMPED = "geometry_msgs/msg/Vector3Stamped"
JOINT_NAMES = ("stance_ankle", "hip")


class CdrError(ValueError):
    """A message's bytes do not decode as the expected type."""


@functools.cache
def _api() -> Any:
    """(serialize_message, deserialize_message, {type name: class}), imported once."""
    from geometry_msgs.msg import PoseStamped, Vector3Stamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    types = {
        JOINT_STATE: JointState,
        POSE_STAMPED: PoseStamped,
        STRING: String,
        VECTOR3_STAMPED: Vector3Stamped,
    }
    return serialize_message, deserialize_message, types


def decode(data: bytes, type_name: str) -> Any:
    """The message object of ``type_name`` in ``data``; CdrError if the bytes are not one."""
    _ser, deser, types = _api()
    try:
        return deser(bytes(data), types[type_name])
    except RuntimeError as exc:  # rclpy's RMWError: "failed to deserialize ROS message: ..."
        first = str(exc).split(",", 1)[0]
        raise CdrError(f"not a {type_name} ({len(data)} bytes): {first}") from None


def encode(msg: Any) -> bytes:
    ser, _deser, _types = _api()
    return bytes(ser(msg))


def _stamp(msg: Any, stamp_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


# --- JointState ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointStateMsg:
    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def encode_joint_state(
    stamp_ns: int,
    position: Sequence[float],
    velocity: Sequence[float],
    effort: Sequence[float],
    names: Sequence[str] = JOINT_NAMES,
    frame_id: str = "",
) -> bytes:
    msg = _api()[2][JOINT_STATE]()
    _stamp(msg, stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return encode(msg)


def decode_joint_state(data: bytes) -> JointStateMsg:
    m = decode(data, JOINT_STATE)
    return JointStateMsg(
        _stamp_ns(m),
        str(m.header.frame_id),
        tuple(m.name),
        tuple(m.position),
        tuple(m.velocity),
        tuple(m.effort),
    )


@functools.cache
def _simulator_joint_states() -> Any:
    """The simulator's joint_states layout, imported on first use (the ROS contract imports rclpy)."""
    from walker_sim.ros_contract import JOINT_STATES_LAYOUT

    return JOINT_STATES_LAYOUT


def decode_joint_row(data: bytes) -> tuple[float, float, float, float, float, float, float] | None:
    """(t [s], theta1, theta_H, theta1', theta_H', u1, u2) of a JointState, or None if it does not
    carry exactly two joints in each array. CdrError for bytes that are no JointState.

    The simulator's own layout is read at its fixed offsets (walker_sim.wire, about 10x cheaper
    than rclpy's deserializer, which was 40 % of `walker analyze`'s CPU); any other JointState
    goes through rclpy."""
    fast = _simulator_joint_states().parse(data)
    if fast is not None:
        sec, nanosec, v = fast
        return ((sec * 1_000_000_000 + nanosec) * 1e-9, v[0], v[1], v[2], v[3], v[4], v[5])
    m = decode(data, JOINT_STATE)
    p, v, e = m.position, m.velocity, m.effort
    if len(p) != 2 or len(v) != 2 or len(e) != 2:
        return None
    return (_stamp_ns(m) * 1e-9, p[0], p[1], v[0], v[1], e[0], e[1])


# --- PoseStamped, Vector3Stamped, String --------------------------------------------------------------
def encode_pose_stamped(
    stamp_ns: int,
    position: Sequence[float],
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    frame_id: str = "world",
) -> bytes:
    msg = _api()[2][POSE_STAMPED]()
    _stamp(msg, stamp_ns)
    msg.header.frame_id = frame_id
    p, q = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in position)
    q.x, q.y, q.z, q.w = (float(v) for v in orientation)
    return encode(msg)


def decode_pose_stamped(data: bytes) -> tuple[int, str, tuple[float, ...], tuple[float, ...]]:
    """(stamp_ns, frame_id, (x, y, z), (qx, qy, qz, qw))."""
    m = decode(data, POSE_STAMPED)
    p, q = m.pose.position, m.pose.orientation
    return _stamp_ns(m), str(m.header.frame_id), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)


def encode_vector3_stamped(stamp_ns: int, vector: Sequence[float], frame_id: str = "world") -> bytes:
    msg = _api()[2][VECTOR3_STAMPED]()
    _stamp(msg, stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in vector)
    return encode(msg)


def decode_vector3_stamped(data: bytes) -> tuple[int, str, tuple[float, ...]]:
    m = decode(data, VECTOR3_STAMPED)
    return _stamp_ns(m), str(m.header.frame_id), (m.vector.x, m.vector.y, m.vector.z)


def encode_string(text: str) -> bytes:
    msg = _api()[2][STRING]()
    msg.data = text
    return encode(msg)


def decode_string(data: bytes) -> str:
    return str(decode(data, STRING).data)
