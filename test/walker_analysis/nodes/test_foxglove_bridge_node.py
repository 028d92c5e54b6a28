"""foxglove_bridge, started as a user starts it (a subprocess with --ros-args), read by a real
WebSocket client (the ``websockets`` package, subprotocol ``foxglove.sdk.v1``) on an ephemeral port.

The test node plays the stack: a latched JSON model_description published before the bridge
exists, joint_states and analysis/markers streams. ROS_DOMAIN_ID from the ``ros`` fixture (test name
and pid), localhost-only discovery, topics under a unique prefix. Protocol: the foxglove ws-protocol
(``serverInfo``, ``advertise``, ``subscribe``; binary opcode 0x01 = message data: uint8 opcode,
uint32 subscription id, uint64 timestamp, payload, little endian).
"""

from __future__ import annotations

import asyncio
import json
import select
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any, cast

import pytest
import websockets
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from walker_analysis.bag.msgdefs import DELIMITER_LINE, MessageDefinitions, normalize_type_name

BRIDGE = [sys.executable, "-m", "walker_analysis.nodes.foxglove_bridge_node", "--ros-args"]
SUBPROTOCOL = "foxglove.sdk.v1"
qos: Any = cast(Any, QoSProfile)
MODEL = {"feet": "semicircular", "radius": 0.5, "slope": 0.0, "rate": 500.0, "nan_field": float("nan")}


def read_url(process: subprocess.Popen[str], timeout: float = 30.0) -> str:
    """The ws:// URL from the bridge's startup line."""
    assert process.stdout is not None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([process.stdout], [], [], 0.2)
        if ready:
            line = process.stdout.readline()
            if "serving" in line:
                return line.rsplit(" ", 1)[-1].strip()
        if process.poll() is not None:
            break
    err = process.stderr.read() if process.stderr is not None and process.poll() is not None else ""
    raise AssertionError(f"the bridge printed no URL (exit {process.poll()}): {err}")


def decode_with_schema(channel: dict[str, Any], payload: bytes) -> Any:
    """Decode CDR bytes with the types parsed from the channel's advertised ros2msg schema only
    (rosbags' .msg parser on an empty type store: nothing comes from the installed interfaces)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    first, *rest = channel["schema"].split(f"\n{DELIMITER_LINE}\n")
    types = dict(get_types_from_msg(first, channel["schemaName"]))
    for part in rest:
        header, _, body = part.partition("\n")
        assert header.startswith("MSG: "), header
        types.update(get_types_from_msg(body, normalize_type_name(header.removeprefix("MSG: "))))
    store.register(types)
    return store.deserialize_cdr(payload, channel["schemaName"])


class Client:
    """A minimal Foxglove WebSocket client: channels by topic, messages by subscription id."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.server_info: dict[str, Any] = {}
        self.channels: dict[str, dict[str, Any]] = {}
        self.messages: dict[int, list[tuple[int, bytes]]] = {}

    async def pump(
        self, until: Callable[[], bool], timeout: float, tick: Callable[[], None] | None = None
    ) -> bool:
        deadline = time.monotonic() + timeout
        while not until():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            if tick is not None:
                tick()
            try:
                raw = await asyncio.wait_for(self.ws.recv(), min(0.05, left))
            except TimeoutError:
                continue
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "serverInfo":
                    self.server_info = msg
                elif msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        self.channels[ch["topic"]] = ch
            else:
                assert raw[0] == 0x01, f"unexpected binary opcode {raw[0]}"
                sub, stamp = struct.unpack_from("<IQ", raw, 1)
                self.messages.setdefault(sub, []).append((stamp, bytes(raw[13:])))
        return True

    async def subscribe(self, topics: dict[int, str]) -> None:
        subs = [{"id": sid, "channelId": self.channels[t]["id"]} for sid, t in topics.items()]
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))


def test_channels_schemas_messages_and_a_late_client_gets_the_latched_model(ros: Any) -> None:
    p = ros.prefix
    model_t, js_t, mk_t = (
        f"{p}/walker/model_description",
        f"{p}/walker/joint_states",
        f"{p}/walker/analysis/markers",
    )
    latched = ros.node.create_publisher(
        String,
        model_t,
        qos(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE),
    )
    latched.publish(String(data=json.dumps(MODEL)))  # before the bridge exists
    states = ros.node.create_publisher(
        JointState, js_t, qos(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    )
    markers = ros.node.create_publisher(MarkerArray, mk_t, qos(depth=10))
    bridge = ros.start([*BRIDGE, "-p", "port:=0", "-p", "discovery_period:=0.1"])
    url = read_url(bridge)
    assert url.startswith("ws://127.0.0.1:") and not url.endswith(":0")
    k = [0]

    def publish() -> None:
        k[0] += 1
        states.publish(
            JointState(
                name=["stance_ankle", "hip"],
                position=[0.1 * k[0], 0.2],
                velocity=[1.0, 2.0],
                effort=[0.0, 3.0],
            )
        )
        arr = MarkerArray()
        m = Marker()
        m.header.frame_id = "world"
        m.ns, m.id, m.type = "stick", k[0], Marker.LINE_STRIP
        arr.markers.append(m)
        markers.publish(arr)

    defs = MessageDefinitions()

    async def late_client() -> None:
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
            c = Client(ws)
            assert await c.pump(lambda: model_t + "/json" in c.channels, 20.0)
            await c.subscribe({7: model_t, 8: model_t + "/json"})
            assert await c.pump(lambda: 7 in c.messages and 8 in c.messages, 10.0), "no latched replay"
            msg = deserialize_message(c.messages[7][0][1], String)
            assert json.loads(msg.data)["radius"] == 0.5
            as_json = json.loads(c.messages[8][0][1])
            assert as_json["feet"] == "semicircular" and as_json["nan_field"] is None  # NaN is no JSON

    async def first_client() -> None:
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            c = Client(ws)
            wanted = (model_t, js_t, mk_t, model_t + "/json")
            assert await c.pump(lambda: all(t in c.channels for t in wanted), 20.0, publish), sorted(
                c.channels
            )
            assert c.server_info["name"] == "compass_walker"
            js = c.channels[js_t]
            assert (js["encoding"], js["schemaName"], js["schemaEncoding"]) == (
                "cdr",
                "sensor_msgs/msg/JointState",
                "ros2msg",
            )
            assert js["schema"] == defs.full_text(
                "sensor_msgs/msg/JointState"
            )  # the full dependent definitions
            assert "MSG: std_msgs/Header" in js["schema"] and "MSG: builtin_interfaces/Time" in js["schema"]
            mk = c.channels[mk_t]
            assert mk["schemaName"] == "visualization_msgs/msg/MarkerArray"
            assert (
                "MSG: visualization_msgs/Marker" in mk["schema"] and "MSG: geometry_msgs/Pose" in mk["schema"]
            )
            jc = c.channels[model_t + "/json"]
            assert jc["encoding"] == "json" and jc["schemaEncoding"] == "jsonschema"
            assert json.loads(jc["schema"])["properties"]["radius"] == {"type": "number"}
            # offered, not yet subscribed in ROS: nobody watches them (an unwatched topic costs nothing)
            assert states.get_subscription_count() == 0 and markers.get_subscription_count() == 0
            await c.subscribe({1: js_t, 2: mk_t})
            assert await c.pump(
                lambda: len(c.messages.get(1, [])) >= 3 and len(c.messages.get(2, [])) >= 3, 20.0, publish
            )
            seen = [deserialize_message(payload, JointState) for _stamp, payload in c.messages[1]]
            assert all(list(m.name) == ["stance_ankle", "hip"] and list(m.effort) == [0.0, 3.0] for m in seen)
            pos = [m.position[0] for m in seen]
            assert pos == sorted(pos) and len(set(pos)) == len(pos)  # in order, each once
            assert states.get_subscription_count() == 1  # subscribed while watched
            arrays = [deserialize_message(payload, MarkerArray) for _stamp, payload in c.messages[2]]
            assert all(a.markers[0].ns == "stick" and a.markers[0].header.frame_id == "world" for a in arrays)
            assert all(stamp > 0 for stamp, _ in c.messages[1])
            # the same bytes decoded from the advertised schema text alone
            for (_stamp, payload), expected in zip(c.messages[1], seen, strict=True):
                m = decode_with_schema(js, payload)
                assert list(m.name) == list(expected.name) and list(m.position) == list(expected.position)
                assert m.header.stamp.sec == expected.header.stamp.sec
            m = decode_with_schema(mk, c.messages[2][0][1])
            assert m.markers[0].ns == "stick" and m.markers[0].type == Marker.LINE_STRIP
            # a topic that appears later is discovered and advertised (with its JSON twin)
            late_t = f"{p}/walker/late_events"
            late = ros.node.create_publisher(String, late_t, qos(depth=10))

            def publish_late() -> None:
                late.publish(String(data='{"event": "late", "time": 1.5}'))

            assert await c.pump(lambda: late_t + "/json" in c.channels, 20.0, publish_late), sorted(
                c.channels
            )
            assert c.channels[late_t]["schemaName"] == "std_msgs/msg/String"
            # latched: this client subscribes and gets the model once; a client connecting now gets
            # it too (replayed to it alone: this one does not get it a second time)
            await c.subscribe({3: model_t})
            assert await c.pump(lambda: 3 in c.messages, 10.0), "no latched model_description"
            await late_client()
            await c.pump(lambda: False, 1.0)
            assert len(c.messages[3]) == 1

    asyncio.run(first_client())
    deadline = time.monotonic() + 10.0
    while states.get_subscription_count() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert states.get_subscription_count() == 0  # the clients left: the bridge unsubscribed
    assert bridge.poll() is None
    bridge.send_signal(2)
    assert bridge.wait(timeout=20) == 0


def test_topics_parameter_selects_what_is_forwarded(ros: Any) -> None:
    js_t, other_t = f"{ros.prefix}/joint_states", f"{ros.prefix}/other"
    states = ros.node.create_publisher(JointState, js_t, qos(depth=10))
    other = ros.node.create_publisher(String, other_t, qos(depth=10))
    bridge = ros.start([*BRIDGE, "-p", "port:=0", "-p", f"topics:=['{js_t}']", "-p", "discovery_period:=0.1"])
    url = read_url(bridge)

    async def client() -> set[str]:
        async with websockets.connect(url, subprotocols=[SUBPROTOCOL]) as ws:
            c = Client(ws)

            def publish() -> None:
                states.publish(JointState())
                other.publish(String(data="{}"))

            assert await c.pump(lambda: js_t in c.channels, 20.0, publish)
            await c.pump(lambda: False, 1.0, publish)  # time for more advertisements, if any came
            return set(c.channels)

    assert asyncio.run(client()) == {js_t}
    bridge.send_signal(2)
    assert bridge.wait(timeout=20) == 0


@pytest.mark.parametrize(
    ("params", "code", "needle"),
    [
        (["port:=70000"], 2, "port 70000 is out of range: expected 0 to 65535"),
        (["port:=-1"], 2, "out of range"),
        (["address:=not-an-ip"], 2, "address 'not-an-ip' is not an IP address"),
        (["address:=''"], 2, "address must be an IP address"),
        (["discovery_period:=0.0"], 2, "discovery_period must be a number of seconds > 0"),
        (["port:=abc"], 2, "port"),
        (["port:=TAKEN"], 1, "cannot serve on 127.0.0.1:"),
    ],
)
def test_bad_parameters_one_line(ros: Any, params: list[str], code: int, needle: str) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        args = [a for p in params for a in ("-p", p.replace("TAKEN", str(port)))]
        res = subprocess.run([*BRIDGE, *args], env=ros.env, capture_output=True, text=True, timeout=60)
    assert res.returncode == code, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("foxglove_bridge: error:"), res.stderr
    assert needle in lines[0]
    assert "serving" not in res.stdout
