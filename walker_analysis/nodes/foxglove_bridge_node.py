"""foxglove_bridge: the running stack, live in Foxglove, over the Foxglove WebSocket protocol.

Parameters (read-only once started; a bad startup value: one line ``foxglove_bridge: error: ...``
on stderr, exit 2):
  address           IP address to listen on (default 127.0.0.1: this machine only; 0.0.0.0 = all)
  port              TCP port (default 8765; 0 = any free port, printed at startup)
  topics            topics to forward; empty = every topic, also ones that appear later
  discovery_period  s between graph polls for new topics (default 0.5)

Every topic is advertised as soon as it is discovered; it is subscribed raw (no deserialization)
while at least one client watches its channel (std_msgs/String topics always, to find the JSON
ones), with the publishers' QoS: reliable when every publisher is, transient_local when every
publisher is (so latched topics such as model_description arrive), keep-last 100. The bytes go to
:class:`walker_analysis.foxglove_server.FoxgloveForwarder` (the foxglove-sdk server: ``cdr``
channels with full ``ros2msg`` schemas; JSON Strings also as ``<topic>/json``; the last message of a
latched topic replayed to each client that subscribes). /clock, /diagnostics and /rosout are
forwarded like any topic; the bridge reports itself on /diagnostics too (URL, topics, messages).
On startup it prints ``foxglove_bridge: serving N topics on ws://...``;
in the Foxglove app: Open connection -> Foxglove WebSocket -> that URL. Port taken: exit 1.
"""

from __future__ import annotations

import queue
import sys
from collections.abc import Sequence
from functools import partial
from typing import Any, cast

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo

from walker_analysis import param_rules
from walker_analysis.bag.errors import MessageDefinitionError
from walker_analysis.bag.msgdefs import MessageDefinitions
from walker_analysis.foxglove_server import (
    STRING_TYPE,
    ForwardError,
    FoxgloveForwarder,
    address_error,
    port_error,
)
from walker_sim.ros_contract import OK, WARN, Diagnostics
from walker_sim.ros_runtime import (
    RosArgumentsError,
    RosSession,
    import_message_type,
    parameter_validator,
    warn_undeclared_overrides,
)

EXIT_OK = 0
EXIT_SERVER = 1
EXIT_BAD_PARAMETERS = 2
DEFAULT_ADDRESS = "127.0.0.1"
DEFAULT_PORT = 8765
QUEUE_DEPTH = 100
DEMAND_PERIOD = 0.02  # s: how soon a client's (un)subscription reaches ROS


def normalize_topic(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def validate_parameter(name: str, value: Any) -> str | None:
    """The reason ``value`` is not acceptable for parameter ``name``, or None."""
    if name == "address":
        return address_error(value)
    if name == "port":
        return port_error(value)
    if name == "topics":
        return param_rules.topics_error(value, "/walker/joint_states")
    if name == "discovery_period":
        period = param_rules.number(value)
        if period is None or not period > 0.0:
            return f"discovery_period must be a number of seconds > 0, got {value!r}"
    return None


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """Matches every publisher (reliable / transient_local only when all of them are)."""
    reliable = all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    profile: QoSProfile = cast(Any, QoSProfile)(
        history=HistoryPolicy.KEEP_LAST,
        depth=QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
    return profile


class FoxgloveBridgeNode(Node):
    """Discovers topics, subscribes raw, hands every message to the Foxglove server."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("foxglove_bridge", **kwargs)
        self.log: Any = cast(Any, self).get_logger()  # rclpy's logger API is untyped
        self.add_on_set_parameters_callback(parameter_validator(validate_parameter))
        fixed = ParameterDescriptor(read_only=True)
        self.declare_parameter("address", DEFAULT_ADDRESS, fixed)
        self.declare_parameter("port", DEFAULT_PORT, fixed)
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, fixed)
        self.declare_parameter(
            "discovery_period", 0.5, ParameterDescriptor(read_only=True, dynamic_typing=True)
        )
        address = str(self.get_parameter("address").value)
        port = int(self.get_parameter("port").value)
        try:
            topics = tuple(self.get_parameter("topics").value or ())
        except ParameterUninitializedException:
            topics = ()
        for name, value in (("address", address), ("port", port), ("topics", list(topics))):
            reason = validate_parameter(name, value)
            if reason is not None:
                raise InvalidParameterValueException(name, value, reason)
        self._wanted = {normalize_topic(t) for t in topics}
        self._forwarded: dict[str, Subscription] = {}
        self._on_demand: dict[str, tuple[Any, QoSProfile]] = {}  # advertised, subscribed while watched
        self._requests: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()  # from the SDK thread
        self._skipped: set[str] = set()
        self._definitions = MessageDefinitions()
        self.forwarder = FoxgloveForwarder(address, port)
        self.forwarder.demand = lambda topic, wanted: self._requests.put((topic, wanted))
        self._discover()
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # sim time may stand still
        self.create_timer(DEMAND_PERIOD, self._serve_requests, clock=steady)
        self.create_timer(float(self.get_parameter("discovery_period").value), self._discover, clock=steady)
        self.diagnostics = Diagnostics(self, self._report)

    def _report(self) -> tuple[bytes, str, dict[str, Any]]:
        """Its own /diagnostics status: the URL, the topics and the messages forwarded so far."""
        n = len(self.forwarder.topics())
        values = {
            "url": self.forwarder.url,
            "topics": n,
            "subscribed": len(self._forwarded),
            "forwarded": self.forwarder.forwarded,
        }
        if not n:
            return WARN, f"no topic to offer yet on {self.forwarder.url}", values
        return OK, f"offering {n} topics on {self.forwarder.url} ({len(self._forwarded)} subscribed)", values

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._forwarded or topic in self._on_demand or topic in self._skipped:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher to know its QoS
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic: str, type_name: str, publishers: list[TopicEndpointInfo]) -> None:
        try:
            message_type = import_message_type(type_name)
        except (ImportError, AttributeError, ValueError):
            self.log.warning(f"not forwarding {topic}: type {type_name} is not installed")
            self._skipped.add(topic)
            return
        try:
            definition = self._definitions.full_text(type_name)
        except MessageDefinitionError as error:
            self.log.warning(f"{topic}: {error}; offering it without a message definition")
            definition = ""
        qos = subscription_qos(publishers)
        latched = qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        eager = type_name == STRING_TYPE  # read to find the JSON ones; the rest while watched
        self.forwarder.add_topic(topic, type_name, definition, latched, eager=eager)
        if eager:
            self._start(topic, message_type, qos)
        else:
            self._on_demand[topic] = (message_type, qos)
        self.log.info(f"offering {topic} [{type_name}]{' (latched)' if latched else ''}")

    def _start(self, topic: str, message_type: Any, qos: QoSProfile) -> None:
        self._forwarded[topic] = self.create_subscription(
            message_type, topic, partial(self._on_message, topic), qos, raw=True
        )

    def _serve_requests(self) -> None:
        """Subscribe an on-demand topic when a client starts watching it, drop it when none does."""
        while True:
            try:
                topic, wanted = self._requests.get_nowait()
            except queue.Empty:
                return
            if topic not in self._on_demand:
                continue
            wanted = self.forwarder.subscribers(topic) > 0  # the latest state, not the request's
            if wanted and topic not in self._forwarded:
                self._start(topic, *self._on_demand[topic])
                self.log.info(f"forwarding {topic}")
            elif not wanted and topic in self._forwarded:
                self.destroy_subscription(self._forwarded.pop(topic))
                self.log.info(f"stopped forwarding {topic}: no client watches it")

    def _on_message(self, topic: str, data: bytes) -> None:
        self.forwarder.forward(topic, data, self.get_clock().now().nanoseconds)

    def close(self) -> None:
        self.forwarder.close()


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    try:
        with RosSession(args) as stop:
            node: FoxgloveBridgeNode | None = None
            executor: Any = None
            try:
                try:
                    node = FoxgloveBridgeNode()
                except (InvalidParameterValueException, InvalidParameterTypeException) as error:
                    print(f"foxglove_bridge: error: {error}", file=sys.stderr)
                    return EXIT_BAD_PARAMETERS
                except ForwardError as error:
                    print(f"foxglove_bridge: error: {error}", file=sys.stderr)
                    return EXIT_SERVER
                warn_undeclared_overrides(node)
                print(
                    f"foxglove_bridge: serving {len(node.forwarder.topics())} topics on {node.forwarder.url}",
                    flush=True,
                )
                executor = EventsExecutor()
                executor.add_node(node)
                while not stop.requested:
                    executor.spin_once(timeout_sec=0.1)
                return EXIT_OK
            finally:
                if executor is not None:
                    executor.shutdown()
                if node is not None:
                    node.close()
                    cast(Any, node).destroy_node()
    except RosArgumentsError as exc:
        print(f"foxglove_bridge: error: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS


if __name__ == "__main__":
    sys.exit(main())
