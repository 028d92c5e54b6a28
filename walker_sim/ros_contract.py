"""The ROS contract of the stack: the one module every node imports for names, QoS and messages.

What a node of this package (or a user's own controller) has to agree on with the others:

* joint and topic names (:data:`JOINT_NAMES`, ``TOPIC_*``);
* QoS profiles (:func:`stream_qos`, :func:`latched_qos`, :func:`keep_all_qos`): every per-tick
  topic has the same depth, :data:`QUEUE_DEPTH`;
* command validation (:func:`validate_command`, :func:`saturate`, :data:`REJECT_REASONS`);
* controller names (:func:`controller_name_error`): ROS's own name rules and lengths, since a name
  arrives from anyone on ``select_controller``; the ``simulator`` parameter of the nodes that take
  the simulator's topics from it alone (:func:`simulator_parameter_error`, :func:`qualified`);
* the latched model description (:func:`parse_model_description`);
* /diagnostics (:class:`Diagnostics`).

It imports rclpy message and QoS types but no node; the pure layers never import it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import InvalidNamespaceException, InvalidNodeNameException, InvalidTopicNameException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.validate_full_topic_name import validate_full_topic_name
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name
from sensor_msgs.msg import JointState

from walker_sim.errors import ParameterError
from walker_sim.parameters import WalkerParameters
from walker_sim.payloads import JSON_ERRORS
from walker_sim.wire import JointStateLayout

# --- names ---------------------------------------------------------------------------------------
JOINT_NAMES = ("stance_ankle", "hip")
ANKLE, HIP = JOINT_NAMES
SIMULATOR_NODE = "simulator"
TOPIC_JOINT_STATES = "joint_states"
TOPIC_COM_POSE = "com_pose"
TOPIC_CLOCK = "/clock"
TOPIC_HEEL_STRIKE = "heel_strike"
TOPIC_STATUS = "status"
TOPIC_MODEL = "model_description"
TOPIC_ACTIVE = "active_controller"
TOPIC_SELECT = "select_controller"
TOPIC_DIAGNOSTICS = "/diagnostics"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
COMMAND_SUFFIX = "effort_command"  # a controller publishes <node name>/effort_command (~/effort_command)
SERVICE_RESET = "reset"

# --- QoS -----------------------------------------------------------------------------------------
# 2 s at 500 Hz. Every per-tick publisher (joint_states, com_pose, /clock, effort_command, the
# analysis outputs) has this depth; in lockstep the simulator never runs more than
# LOCKSTEP_AHEAD_LIMIT ticks ahead of a reliable subscriber, so this queue cannot overflow.
QUEUE_DEPTH = 1000
# analysis/steps (the analysis node's per-step records): transient_local with this many kept, so a
# late-matching subscriber gets them (history_qos)
STEPS_HISTORY = 100
# the analysis node's per-sample outputs (vectors, scalars, markers), transient_local too: 100
# publications, 1000 ticks at publish_every 10
OUTPUT_HISTORY = 100


def stream_qos(depth: int = QUEUE_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last(depth): every per-tick and event topic."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def state_qos(depth: int = QUEUE_DEPTH) -> QoSProfile:
    """joint_states as the simulator offers it: reliable, keep-last(depth), transient_local.

    transient_local lets a controller that (re)starts while a lockstep run waits for it get the
    state it has to answer (its bootstrap subscription, :func:`latched_input_qos`); volatile
    subscribers match it too.
    """
    return history_qos(depth)


def history_qos(depth: int) -> QoSProfile:
    """Reliable, transient_local, keep-last(depth): a late-matching subscriber that asks for
    transient_local gets the last ``depth`` messages (joint_states, analysis/steps)."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def input_qos() -> QoSProfile:
    """Reliable, volatile, keep-all: a subscription that hands on one node's messages only (the
    simulator's of each controller's effort_command, the controllers' joint_states, the analysis
    node's inputs, bringup's status and heel_strike). A keep-last(N) history is
    shared by every publisher: a stranger's burst of more than N before the node takes them
    pushed the owner's out (bringup's keep-last(100) status lost the simulator's ``finished``
    so). Keep-all loses none; Fast DDS's reader resource limits bound it, and a full history
    holds the writers back.
    """
    return keep_all_qos()


def latched_input_qos() -> QoSProfile:
    """Reliable + transient_local, keep-all: a subscription to a transient_local topic that anyone
    may also publish on, and which hands on one publisher's messages only: the controllers' and
    the analysis node's model_description, and a controller's bootstrap joint_states (on
    (re)start it gets the simulator's history, keeps the newest state and answers it).

    Keep-last(1) kept one sample for all publishers together: a stranger's message that arrived
    before the node took the simulator's replaced it (tests: a stranger's burst of 5 before the
    first take), and the node never had a model, or a restarted controller never answered the
    state a lockstep run waited on. Keep-all loses nothing: a full history refuses a sample, and
    its reliable writer sends it again.
    """
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def latched_qos() -> QoSProfile:
    """Reliable + transient_local, depth 1: model_description and active_controller.

    A subscriber must ask for transient_local too, or it never gets the message once published.
    """
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_LAST,
        depth=1,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def keep_all_qos() -> QoSProfile:
    """Reliable, volatile, KEEP_ALL: what a subscriber that must lose nothing uses."""
    return QoSProfile(  # type: ignore[no-untyped-call]
        history=HistoryPolicy.KEEP_ALL,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def lean_pub(node: Node, msg_type: Any, topic: str, qos: QoSProfile) -> Any:
    """A publisher without the default QoS event handlers (nothing for the executor to wait on)."""
    return node.create_publisher(
        msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False)
    )


def lean_sub(node: Node, msg_type: Any, topic: str, callback: Callable[[Any], None], qos: QoSProfile) -> Any:
    """A subscription without the default QoS event handlers."""
    return node.create_subscription(
        msg_type,
        topic,
        callback,
        qos,
        event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
    )


# --- stamps --------------------------------------------------------------------------------------
def stamp_to_ns(sec: int, nanosec: int) -> int:
    return sec * 1_000_000_000 + nanosec


def format_stamp(ns: int) -> str:
    """A stamp as ``sec.nanosec`` (exact, for messages that compare stamps)."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return f"{sec}.{nsec:09d}"


# --- command validation --------------------------------------------------------------------------
REJECT_REASONS = (
    "non_finite",  # NaN or inf effort
    "wrong_length",  # len(effort) != len(name)
    "unknown_joint",  # a name other than stance_ankle / hip, or a repeated name
    "ankle_torque",  # non-zero ankle torque for feet without an ankle actuator
    "stale",  # stamp older than accepted (lockstep: not the current tick)
    "future",  # stamp of a tick not published yet
    "bad_stamp",  # stamp that is not on the tick grid
    "flood",  # more than one command for the same stamp from the same controller
    "foreign_publisher",  # published on a controller's topic by another node than the controller
    "malformed",  # bytes that do not deserialize as a sensor_msgs/JointState
)

# The commands this package's controllers send (walker_sim.wire): hip only, or ankle and hip,
# effort only. Read at fixed offsets; a command of any other shape is deserialized by rclpy.
COMMAND_LAYOUTS = (JointStateLayout((HIP,), 0, 0, 1), JointStateLayout((ANKLE, HIP), 0, 0, 2))
# The simulator's joint_states: both joints, positions, velocities and efforts, frame_id empty.
# Written at fixed offsets by the simulator; read so by the controllers, the analysis node and
# the bag readers (anything else through rclpy).
JOINT_STATES_LAYOUT = JointStateLayout(JOINT_NAMES, 2, 2, 2)


def parse_command(data: bytes) -> tuple[int, Sequence[str], Sequence[float]] | None:
    """(stamp in ns, joint names, efforts) of a serialized JointState command; None if the bytes
    do not deserialize. Validate the result with :func:`validate_command`."""
    for layout in COMMAND_LAYOUTS:
        parsed = layout.parse(data)
        if parsed is not None:
            return parsed[0] * 1_000_000_000 + parsed[1], layout.names, parsed[2]
    try:
        msg = deserialize_message(data, JointState)
    except Exception:  # rclpy raises _rclpy.RMWError (a RuntimeError) for bytes that are no message
        return None
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec), msg.name, msg.effort


def validate_command(
    names: Sequence[str], efforts: Sequence[float], has_ankle: bool
) -> tuple[float, float] | str:
    """(u1, u2) from a JointState command's name/effort, or the rejection reason.

    Joints are matched by name; a joint that is not named gets zero torque. Zero ankle torque is
    accepted for feet without an ankle actuator (a controller may always send both joints).
    """
    n = len(names)
    if n == 0 or n > 2 or len(efforts) != n:
        return "wrong_length"
    u1 = u2 = 0.0
    seen_ankle = seen_hip = False
    for i in range(n):
        name = names[i]
        value = efforts[i]
        if not math.isfinite(value):
            return "non_finite"
        if name == HIP and not seen_hip:
            u2, seen_hip = value, True
        elif name == ANKLE and not seen_ankle:
            u1, seen_ankle = value, True
        else:
            return "unknown_joint"
    if u1 != 0.0 and not has_ankle:
        return "ankle_torque"
    return (u1, u2)


def saturate(u: tuple[float, float], limit: float) -> tuple[tuple[float, float], bool]:
    """Clip both torques to [-limit, limit]; the flag says whether either was clipped."""
    u1, u2 = u
    sat = False
    if u1 > limit or u1 < -limit:
        u1, sat = math.copysign(limit, u1), True
    if u2 > limit or u2 < -limit:
        u2, sat = math.copysign(limit, u2), True
    return (u1, u2), sat


# --- controller names ----------------------------------------------------------------------------
MAX_NAME_SHOWN = 60  # characters of an invalid name echoed in a message


def shorten(text: str, limit: int = MAX_NAME_SHOWN) -> str:
    """``text`` cut for a log line (a name from the graph may be of any length)."""
    return text if len(text) <= limit else f"{text[:limit]}...({len(text)} characters)"


def command_topic(controller: str, namespace: str) -> str:
    """The fully qualified effort_command topic of ``controller`` seen from ``namespace``."""
    if controller.startswith("/"):
        return f"{controller}/{COMMAND_SUFFIX}"
    return f"{namespace.rstrip('/')}/{controller}/{COMMAND_SUFFIX}"


def controller_name_error(name: str, namespace: str = "/") -> str | None:
    """Why ``name`` cannot be a controller node reference (None if it can).

    Checked with ROS's own rules (rcl's validators: ASCII letters, digits and '_', not starting
    with a digit, node name <= 255 characters, the resolved ``<name>/effort_command`` topic within
    the RMW's length limit), never by resolving it through rcl, which raises on a bad name.
    """
    if not name:
        return "empty name"
    if not name.isascii():
        return "only ASCII letters, digits, '_' and '/' are allowed in a ROS name"
    basename = name.rstrip("/").rsplit("/", 1)[-1]
    try:
        validate_node_name(basename)
        validate_full_topic_name(command_topic(name, namespace))
    except (InvalidNodeNameException, InvalidTopicNameException) as exc:
        first = str(exc).splitlines()[0].rstrip(":")
        return first.replace("Invalid node name: ", "").replace("Invalid topic name: ", "")
    return None


def qualified(name: str, namespace: str) -> str:
    """The fully qualified node name ``name`` refers to from a node in ``namespace``."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


def node_name_error(name: Any) -> str | None:
    """Why ``name`` cannot name a node (None if it can), by rcl's own rules (rclpy's validators)."""
    if not isinstance(name, str):
        return f"a {type(name).__name__}, not a string"
    if not name:
        return "empty"
    if not name.isascii():
        return "only ASCII letters, digits, '_' and '/' are allowed in a ROS name"
    namespace, _, base = qualified(name, "/x").rpartition("/")
    try:
        validate_node_name(base)
        validate_namespace(namespace or "/")
    except (InvalidNodeNameException, InvalidNamespaceException) as exc:
        return (
            str(exc)
            .splitlines()[0]
            .rstrip(":")
            .replace("Invalid node name: ", "")
            .replace("Invalid namespace: ", "")
        )
    return None


def simulator_parameter_error(value: Any) -> str | None:
    """Why ``value`` cannot be a node's read-only ``simulator`` parameter (the node whose topics
    it takes; the analysis node, the controllers), or None."""
    why = node_name_error(value)
    if why is None:
        return None
    return f"simulator={value!r}: expected a node name ({SIMULATOR_NODE}, /walker/{SIMULATOR_NODE}): {why}"


# --- model description ---------------------------------------------------------------------------
class ModelDescriptionError(ValueError):
    """A model_description message that does not describe a model."""


def parse_model_description(text: str) -> tuple[WalkerParameters, dict[str, Any]]:
    """(WalkerParameters, the whole JSON object) from the simulator's latched description."""
    try:
        desc = json.loads(text)
    except JSON_ERRORS as exc:
        raise ModelDescriptionError(f"model_description is not JSON: {exc}") from None
    if not isinstance(desc, dict):
        raise ModelDescriptionError(f"model_description is a JSON {type(desc).__name__}, expected an object")
    missing = [k for k in WalkerParameters.__dataclass_fields__ if k not in desc]
    if missing:
        raise ModelDescriptionError(f"model_description lacks {', '.join(missing)}")
    try:
        params = WalkerParameters.from_dict({k: desc[k] for k in WalkerParameters.__dataclass_fields__})
    except (ParameterError, TypeError, ValueError, ArithmeticError) as exc:
        raise ModelDescriptionError(f"model_description: {exc}") from None
    return params, desc


# --- /diagnostics --------------------------------------------------------------------------------
OK: bytes = DiagnosticStatus.OK
WARN: bytes = DiagnosticStatus.WARN
ERROR: bytes = DiagnosticStatus.ERROR
STALE: bytes = DiagnosticStatus.STALE
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
DIAGNOSTICS_PERIOD = 1.0  # s: the rate ROS tools (rqt_robot_monitor, Foxglove) expect


def _kv(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value)
    return str(value)


def diagnostic_status(
    name: str, hardware_id: str, level: bytes, message: str, values: Mapping[str, Any]
) -> DiagnosticStatus:
    status = DiagnosticStatus()
    status.name = name
    status.hardware_id = hardware_id
    status.level = level
    status.message = message
    status.values = [KeyValue(key=str(k), value=_kv(v)) for k, v in values.items()]
    return status


class Diagnostics:
    """Publishes one DiagnosticStatus for ``node`` on /diagnostics every second.

    ``report()`` returns (level, message, key values); it runs in the node's executor, like any
    timer callback. Name: ``<fully qualified node name>``; hardware_id: ``compass_walker``.
    """

    def __init__(
        self,
        node: Node,
        report: Callable[[], tuple[bytes, str, Mapping[str, Any]]],
        period: float = DIAGNOSTICS_PERIOD,
    ) -> None:
        self._node = node
        self._report = report
        self._pub = lean_pub(node, DiagnosticArray, TOPIC_DIAGNOSTICS, stream_qos(10))
        self._name = node.get_fully_qualified_name()
        self._timer = node.create_timer(period, self.publish)

    def publish(self) -> None:
        level, message, values = self._report()
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [diagnostic_status(self._name, "compass_walker", level, message, values)]
        self._pub.publish(msg)
