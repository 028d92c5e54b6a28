"""The Foxglove side of the ``foxglove_bridge`` node: a foxglove-sdk WebSocket server (no rclpy).

Each ROS topic becomes one channel with encoding ``cdr`` and a ``ros2msg`` schema holding the
type's full definition with every dependency (:mod:`walker_analysis.bag.msgdefs`, the text the
bags carry), and the raw CDR bytes are logged as they came. A ``std_msgs/String`` topic whose
text is a JSON object (heel_strike, status, analysis/steps, model_description) is also offered as
``<topic>/json``, encoding ``json`` with a JSON schema of its first message's fields, so Foxglove
can plot ``/walker/heel_strike/json.speed`` directly (NaN/inf become null: JSON has none).

On demand: a topic added ``eager=False`` is advertised at once but its messages are wanted only
while some client subscribes to its channel: ``demand(topic, True)`` is called at the first
subscription and ``demand(topic, False)`` when the last one ends (the node subscribes to ROS and
unsubscribes then, so an unwatched 500 Hz topic costs nothing). The String topics are eager: the
bridge must read them to find the JSON ones.

Latched topics (every publisher transient_local): the SDK sends a message only to the clients
subscribed when it is logged, so the last message of each latched channel is kept and logged
again when a client subscribes (``on_subscribe``), to that client only (``sink_id`` = the
client's id: each WebSocket client is a sink of its own): a client that connects late gets the
model_description, the others do not get it twice. For an on-demand topic the first subscriber
gets the history from the new transient_local ROS subscription instead.
"""

from __future__ import annotations

import ipaddress
import json
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove import Channel, Schema
from foxglove.websocket import ChannelView, Client, ServerListener

from walker_analysis.codec import CdrError, decode_string
from walker_sim.payloads import JSON_ERRORS

STRING_TYPE = "std_msgs/msg/String"
JSON_SUFFIX = "/json"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
SERVER_NAME = "compass_walker"


class ForwardError(Exception):
    """The server cannot start (address, port) or a topic cannot be offered; the message says which."""


def address_error(address: Any) -> str | None:
    """Why ``address`` cannot be the server's bind address, or None (an IP literal or localhost)."""
    if not isinstance(address, str) or not address.strip():
        return "address must be an IP address to listen on, e.g. 127.0.0.1 (this machine only) or 0.0.0.0"
    if address == "localhost":
        return None
    try:
        ipaddress.ip_address(address)
    except ValueError:
        return f"address {address!r} is not an IP address (e.g. 127.0.0.1, ::1, 0.0.0.0)"
    return None


def port_error(port: Any) -> str | None:
    """Why ``port`` cannot be the server's TCP port, or None (0 = any free port)."""
    if isinstance(port, bool) or not isinstance(port, int):
        return f"port must be an integer TCP port, got {port!r}"
    if not 0 <= port <= 65535:
        return f"port {port} is out of range: expected 0 to 65535 (0 = any free port)"
    return None


def _json_type(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    return "null"


def json_schema(sample: dict[str, Any], title: str) -> dict[str, Any]:
    """A JSON schema naming the fields of ``sample`` (more fields may come; none are required)."""
    return {
        "title": title,
        "type": "object",
        "properties": {k: {"type": _json_type(v)} for k, v in sample.items()},
    }


def json_object(data: bytes) -> dict[str, Any] | None:
    """The JSON object in a CDR std_msgs/String, NaN and inf turned into null; None if not one."""
    try:
        value = json.loads(decode_string(data), parse_constant=lambda _c: None)
    except (CdrError, *JSON_ERRORS):
        return None
    if not isinstance(value, dict):
        return None
    return value


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


@dataclass
class _Topic:
    name: str
    channel: Channel
    latched: bool
    is_string: bool
    eager: bool
    json: Channel | None = None


class FoxgloveForwarder(ServerListener):
    """Offers ROS topics on a Foxglove WebSocket server and forwards their raw messages.

    ``forward`` is called from the ROS executor; ``on_subscribe`` from the SDK's thread.
    """

    def __init__(self, address: str, port: int, name: str = SERVER_NAME) -> None:
        for reason in (address_error(address), port_error(port)):
            if reason is not None:
                raise ForwardError(reason)
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._by_id: dict[int, Channel] = {}
        self._topic_of: dict[int, _Topic] = {}  # channel id (CDR or JSON twin) -> its ROS topic
        self._subscribers: dict[int, int] = {}  # channel id -> clients subscribed
        self._last: dict[int, tuple[bytes, int]] = {}  # latched channel id -> (message, log time)
        self.demand: Callable[[str, bool], None] | None = None
        self.forwarded = 0
        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(
                name=name, host=address, port=port, context=self.context, server_listener=self
            )
        except Exception as exc:  # the SDK raises its own RuntimeError subclasses for bind failures
            raise ForwardError(f"cannot serve on {address}:{port}: {exc}") from None
        self.address = address

    @property
    def port(self) -> int:
        return int(self.server.port)

    @property
    def url(self) -> str:
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"ws://{host}:{self.port}"

    def topics(self) -> list[str]:
        return sorted(self._topics)

    def add_topic(
        self, topic: str, type_name: str, definition: str, latched: bool, eager: bool = True
    ) -> None:
        """Advertise ``topic`` (ROS type ``pkg/msg/Type``, its full .msg text) to every client."""
        if topic in self._topics:
            return
        schema = Schema(name=type_name, encoding=SCHEMA_ENCODING, data=definition.encode("utf-8"))
        entry = _Topic(
            topic,
            Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING, context=self.context),
            latched,
            type_name == STRING_TYPE,
            eager,
        )
        with self._lock:
            self._topics[topic] = entry
            self._by_id[entry.channel.id()] = entry.channel
            self._topic_of[entry.channel.id()] = entry

    def subscribers(self, topic: str) -> int:
        """Clients subscribed to ``topic``'s CDR channel."""
        with self._lock:
            return self._subscribers.get(self._topics[topic].channel.id(), 0)

    def forward(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Log one raw CDR message of ``topic`` (and its JSON twin for a JSON String)."""
        entry = self._topics[topic]
        self._log(entry.channel, entry.latched, data, log_time_ns)
        self.forwarded += 1
        if not entry.is_string:
            return
        obj = json_object(data)
        if obj is None:
            return
        if entry.json is None:
            twin = Channel(topic + JSON_SUFFIX, schema=json_schema(obj, topic), context=self.context)
            with self._lock:
                entry.json = twin
                self._by_id[twin.id()] = twin
                self._topic_of[twin.id()] = entry
        text = json.dumps(_finite(obj), allow_nan=False).encode("utf-8")
        self._log(entry.json, entry.latched, text, log_time_ns)

    def _log(self, channel: Channel, latched: bool, data: bytes, log_time_ns: int) -> None:
        if latched:
            with self._lock:
                self._last[channel.id()] = (data, log_time_ns)
        channel.log(data, log_time=log_time_ns)

    # -- foxglove.websocket.ServerListener -----------------------------------------------------------
    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """A client subscribed: start an on-demand topic, or send the client the last message of a
        latched channel (late joiners get it)."""
        cid = int(channel.id)
        with self._lock:
            count = self._subscribers[cid] = self._subscribers.get(cid, 0) + 1
            entry = self._topic_of.get(cid)
            last = self._last.get(cid)
            target = self._by_id.get(cid)
        if entry is None or target is None:
            return
        if not entry.eager and count == 1 and cid == entry.channel.id():
            if self.demand is not None:
                self.demand(entry.name, True)  # the new ROS subscription brings the history
        elif last is not None:
            target.log(last[0], log_time=last[1], sink_id=int(client.id))

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """A client unsubscribed (or left): stop an on-demand topic nobody watches any more."""
        cid = int(channel.id)
        with self._lock:
            count = self._subscribers[cid] = max(0, self._subscribers.get(cid, 0) - 1)
            entry = self._topic_of.get(cid)
        lazy = entry is not None and not entry.eager and cid == entry.channel.id()
        if lazy and count == 0 and entry is not None and self.demand is not None:
            self.demand(entry.name, False)

    def close(self) -> None:
        self.server.stop()
