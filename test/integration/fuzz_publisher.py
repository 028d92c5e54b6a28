"""Throws random messages at every topic the stack's nodes subscribe (run by test_fuzz.py).

``python fuzz_publisher.py --seconds S --rate HZ --seed N [--skip NODE ...] --ros-args -r __ns:=/walker``

Finds, in the graph, every topic with a subscriber in the namespace (other than itself and the
``--skip`` nodes), and for each publishes, at about HZ messages per second in all:

* messages of the topic's own type with random content (introspected fields: NaN, inf, 1e308,
  -0.0, random integers over the whole range, random-length arrays, random unicode and byte
  strings, random JSON for std_msgs/String, random stamps), with the subscribers' durability;
* messages of a wrong type on the same name (a String on a JointState topic and the reverse):
  DDS does not match them with the subscribers, but the graph and the recorder see the names;
* on JointState topics, raw CDR bytes that are no valid message or a mutated one (random bytes,
  truncations, flipped bytes of a real message): the nodes read joint_states as raw bytes at fixed
  offsets (walker_sim.wire) and must refuse them without dying.

Prints one line per topic fuzzed, then the counts.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import random
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.ros_runtime import import_message_type

FLOATS = [float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 5e-324, -0.0, 0.0, 1e300, 3.4e38]
INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
    "octet": (0, 255),
    "byte": (0, 255),
    "char": (0, 255),
}
NAME_POOL = ["hip", "stance_ankle", "knee", "", "uvpdw_controller", "simulator", "ünïcødé_控制器", "c" * 300]
JSON_KEYS = ["event", "time", "t", "stamp", "sec", "nanosec", "radius", "feet", "speed", "com_x", "period"]


class Fuzz:
    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def text(self) -> str:
        r = self.rng
        kind = r.randrange(6)
        if kind == 0:
            return r.choice(NAME_POOL)
        if kind == 1:
            return "".join(chr(r.randrange(0x20, 0x7F)) for _ in range(r.randrange(0, 300)))
        if kind == 2:  # any code point but surrogates (not encodable as UTF-8)
            return "".join(
                chr(r.choice([r.randrange(0, 0xD800), r.randrange(0xE000, 0x110000)]))
                for _ in range(r.randrange(0, 80))
            )
        if kind == 3:
            return json.dumps(self.json_value(3))
        if kind == 4:
            return bytes(r.randrange(256) for _ in range(r.randrange(0, 200))).decode("latin-1")
        return "x" * r.choice([0, 1, 255, 256, 4096])

    def json_value(self, depth: int) -> Any:
        r = self.rng
        kind = r.randrange(8 if depth > 0 else 5)
        if kind == 0:
            return r.choice([None, True, False])
        if kind == 1:
            return r.choice([10**400, -(10**30), r.randrange(-(2**70), 2**70)])
        if kind == 2:
            return r.choice([1e308, -1e308, 0.5, -3.0, 1e-300])
        if kind == 3:
            return r.choice(NAME_POOL)
        if kind == 4:
            return r.random() * 100.0
        if kind in (5, 6):
            return {r.choice(JSON_KEYS): self.json_value(depth - 1) for _ in range(r.randrange(0, 6))}
        return [self.json_value(depth - 1) for _ in range(r.randrange(0, 5))]

    def scalar(self, kind: str) -> Any:
        r = self.rng
        if kind in ("double", "float"):
            value = r.choice(FLOATS) if r.random() < 0.6 else r.gauss(0.0, 10.0 ** r.randrange(-3, 6))
            return value if kind == "double" or abs(value) <= 3.4e38 or value != value else 3.4e38
        if kind == "boolean":
            return r.random() < 0.5
        if kind in INT_RANGES:
            lo, hi = INT_RANGES[kind]
            value = r.choice([lo, hi, 0, r.randrange(lo, hi + 1)])
            return bytes([value]) if kind in ("octet", "byte") else value
        if kind.startswith(("string", "wstring")):
            text = self.text()
            if "<=" in kind:
                text = text[: int(kind.split("<=")[1])]
            return text
        return None

    def length(self, bound: int | None, nested: bool) -> int:
        """Sizes stay small enough (~100 kB) that a message costs its subscribers microseconds."""
        if nested:
            n = self.rng.choice([0, 1, 2, 3])
        else:
            n = self.rng.choice([0, 1, 2, 2, 3, self.rng.randrange(0, 20), 1000])
        return min(n, bound) if bound is not None else n

    def value(self, kind: str) -> Any:
        if kind.startswith("sequence<"):
            inner = kind[len("sequence<") : kind.rindex(">")]
            bound = None
            if "," in inner and not inner.startswith("string"):
                inner, b = inner.rsplit(",", 1)
                bound = int(b.strip().lstrip("<="))
            nested = "/" in inner or inner.startswith(("string", "wstring"))
            return [self.value(inner) for _ in range(self.length(bound, nested))]
        if kind.endswith("]") and "[" in kind:
            inner, n = kind[: kind.rindex("[")], kind[kind.rindex("[") + 1 : -1]
            return [self.value(inner) for _ in range(int(n))]
        if "/" in kind:
            return self.message(
                import_message_type(kind if "/msg/" in kind else kind.replace("/", "/msg/", 1))
            )
        return self.scalar(kind)

    def message(self, msg_type: Any) -> Any:
        msg = msg_type()
        for name, kind in msg_type.get_fields_and_field_types().items():
            value = self.value(kind)
            if kind in ("octet", "byte") or (
                kind.startswith("sequence<") and ("octet" in kind or "byte" in kind)
            ):
                value = (
                    value
                    if not isinstance(value, list)
                    else [v if isinstance(v, bytes) else bytes([v]) for v in value]
                )
            # a value the Python type refuses: leave the field as it is
            with contextlib.suppress(AssertionError, TypeError, ValueError, OverflowError):
                setattr(msg, name, value)
        return msg


# A valid push or ground step is meant to move the walker (any node may send one: an experimenter's
# input, protected by validation only): on those topics the fuzz sends only values out of range.
OUT_OF_RANGE = (math.nan, math.inf, -math.inf, 1e308, -1e308, 7.5, -3.0)


def garbage(msg: Any, rng: random.Random) -> bytes:
    """Bytes that are at most almost a message: random, a truncation or a mutation of ``msg``."""
    data = bytearray(serialize_message(msg))
    kind = rng.randrange(3)
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 160))
    if kind == 1:
        return bytes(data[: rng.randrange(len(data))])
    for _ in range(rng.randrange(1, 6)):
        data[rng.randrange(len(data))] = rng.randrange(256)
    return bytes(data)


def disarm(topic: str, msg: Any, rng: Any) -> Any:
    if topic.endswith("/ground_step") and hasattr(msg, "data") and isinstance(msg.data, float):
        msg.data = rng.choice(OUT_OF_RANGE)
    elif topic.endswith("/push") and hasattr(msg, "vector"):
        msg.vector.x = rng.choice(OUT_OF_RANGE[:5])
    return msg


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--rate", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--skip", nargs="*", default=[])
    parser.add_argument("--expect", nargs="*", default=[], help="nodes whose subscriptions must be found")
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = Node("fuzzer")
    # A participant may not create a topic name with two types: wrong types from a second one.
    wrong_context = Context()
    rclpy.init(args=[sys.argv[0], *ros_args], context=wrong_context)
    wrong_node = Node("fuzzer_types", context=wrong_context)
    ns = node.get_namespace().rstrip("/")
    skip = {f"{ns}/fuzzer", f"{ns}/fuzzer_types", *(f"{ns}/{s}" for s in args.skip)}
    fuzz = Fuzz(args.seed)
    publishers: list[tuple[str, Any, Any]] = []  # (topic, publisher, type to generate)

    def targets() -> dict[tuple[str, str], tuple[bool, tuple[str, ...]]]:
        """(topic, type) -> (a subscriber is transient_local, the subscribing nodes)."""
        found: dict[tuple[str, str], tuple[bool, tuple[str, ...]]] = {}
        for topic, types in node.get_topic_names_and_types():
            subs = [
                i
                for i in node.get_subscriptions_info_by_topic(topic)
                if i.node_namespace.rstrip("/") == ns and f"{ns}/{i.node_name}" not in skip
            ]
            for type_name in types:
                mine = [i for i in subs if i.topic_type == type_name]
                if mine:
                    latched = any(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in mine)
                    found[(topic, type_name)] = (
                        latched,
                        tuple(sorted({f"{ns}/{i.node_name}" for i in mine})),
                    )
        return found

    # Discovery: wait until every --expect node subscribes something and the graph stood still 1 s.
    deadline = time.monotonic() + 15.0
    seen, since = targets(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.2)
        now_seen = targets()
        if now_seen != seen:
            seen, since = now_seen, time.monotonic()
        nodes = {n for _, who in seen.values() for n in who}
        if all(f"{ns}/{e}" in nodes for e in args.expect) and time.monotonic() - since > 1.0:
            break
    for (topic, type_name), (latched, who) in sorted(seen.items()):
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=100,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        msg_type = import_message_type(type_name)
        publishers.append((topic, node.create_publisher(msg_type, topic, qos), msg_type))
        wrong = JointState if msg_type is String else String
        publishers.append((topic, wrong_node.create_publisher(wrong, topic, qos), wrong))
        print(f"fuzzing {topic} [{type_name}] subscribed by {', '.join(who)}", flush=True)
    time.sleep(0.5)  # matching
    sent = 0
    end = time.monotonic() + args.seconds
    period = 1.0 / args.rate
    next_t = time.monotonic()
    while time.monotonic() < end and publishers:
        topic, pub, msg_type = fuzz.rng.choice(publishers)
        msg = disarm(topic, fuzz.message(msg_type), fuzz.rng)
        if msg_type is JointState and fuzz.rng.random() < 0.5:
            pub.publish(garbage(msg, fuzz.rng))
        else:
            pub.publish(msg)
        sent += 1
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    print(f"sent {sent} messages on {len({p[0] for p in publishers})} topics", flush=True)
    node.destroy_node()
    wrong_node.destroy_node()
    rclpy.try_shutdown()
    rclpy.try_shutdown(context=wrong_context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
