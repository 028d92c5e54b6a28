"""Throws random messages at every topic the stack's nodes subscribe (run by test_fuzz.py).

``python fuzz_publisher.py --seconds S --rate HZ --seed N [--skip NODE ...] [--expect NODE ...]
[--tick-rate HZ] [--report PATH] --ros-args -r __ns:=/walker``

Finds, in the graph, every topic with a subscriber in the namespace (other than itself and the
``--skip`` nodes), and for each publishes, at about HZ messages per second in all:

* messages of the topic's own type with random content (introspected fields: NaN, inf, 1e308,
  -0.0, random integers over the whole range, random-length arrays, random unicode and byte
  strings, random JSON for std_msgs/String, random stamps), with the subscribers' durability;
* messages of a wrong type on the same name (a String on a JointState topic and the reverse):
  DDS does not match them with the subscribers, but the graph and the recorder see the names;
* on JointState topics, raw CDR bytes that are no valid message or a mutated one (random bytes,
  truncations, flipped bytes of a real message): the nodes read joint_states as raw bytes at fixed
  offsets (walker_sim.wire) and must refuse them without dying;
* on ``<controller>/effort_command``, now and then a burst of well-formed commands (hip torques
  within the limit) stamped at the ticks the simulator is about to run (from the latest /clock,
  ``--tick-rate``): what the controller would send. Only the sender is wrong; each must be
  refused as ``foreign_publisher``, and an accepted one would move the walker.

Before the first message, every publisher of the topic's own type must have matched every
subscription the graph lists for it (``Publisher.get_subscription_count()``, at most
``--match-timeout`` s; else exit 3 naming the topics not matched): a fuzz that reached nobody
proves nothing. After the last, every publisher waits (bounded) for its messages to be
acknowledged. Prints one line per topic fuzzed, then per topic what was sent; ``--report`` writes
the same as JSON, with the SHA-1 of every message of the topic's type as it went on the wire (the
test finds them in the recorder's bag, and tells the simulator's joint_states from the fuzz's).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import random
import sys
import time
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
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


AIM_BURST = 20  # commands in a burst stamped at the next ticks (one per tick)


def aimed_commands(clock_ns: int, period_ns: int, rng: random.Random) -> list[bytes]:
    """A controller's commands for the ticks from ``clock_ns`` on: hip torques, names right."""
    out = []
    for i in range(AIM_BURST):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(clock_ns + i * period_ns, 1_000_000_000)
        msg.name = ["hip"]
        msg.effort = [rng.uniform(-5.0, 5.0)]
        out.append(serialize_message(msg))
    return out


def wire_sha1(data: bytes) -> str:
    """SHA-1 of a message as a subscriber takes it: Fast DDS pads the payload to 4 bytes with 0s."""
    return hashlib.sha1(data + bytes(-len(data) % 4)).hexdigest()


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
    parser.add_argument("--match-timeout", type=float, default=15.0, help="s for every publisher to match")
    parser.add_argument("--report", default="", help="write the per-topic report (JSON) here")
    parser.add_argument("--tick-rate", type=float, default=500.0, help="the simulator's rate [Hz]")
    args, ros_args = parser.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = Node("fuzzer")
    # A participant may not create a topic name with two types: wrong types from a second one.
    wrong_context = Context()
    rclpy.init(args=[sys.argv[0], *ros_args], context=wrong_context)
    wrong_node = Node("fuzzer_types", context=wrong_context)
    # The simulator's /clock (the tick it is at), on a third participant: the fuzzer's own
    # participant publishes a Clock there, the second a String. Best effort: the lockstep
    # simulator does not wait for it.
    clock_context = Context()
    rclpy.init(args=[sys.argv[0], *ros_args], context=clock_context)
    clock_node = Node("fuzzer_clock", context=clock_context)
    clock = {"ns": -1}
    own_clocks: set[int] = set()  # the fuzz's own /clock stamps

    def on_clock(msg: Clock) -> None:
        stamp = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        if stamp not in own_clocks and stamp > clock["ns"]:
            clock["ns"] = stamp

    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    clock_node.create_subscription(Clock, "/clock", on_clock, best_effort)
    clock_executor = SingleThreadedExecutor(context=clock_context)
    clock_executor.add_node(clock_node)
    period_ns = round(1e9 / args.tick_rate)
    ns = node.get_namespace().rstrip("/")
    own = {f"{ns}/fuzzer", f"{ns}/fuzzer_types", f"{ns}/fuzzer_clock"}
    skip = {*own, *(f"{ns}/{s}" for s in args.skip)}
    fuzz = Fuzz(args.seed)
    # (report entry, publisher, type to generate, of the topic's own type)
    publishers: list[tuple[dict[str, Any], Any, Any, bool]] = []
    report: dict[str, dict[str, Any]] = {}  # topic (+ type if it has two) -> what was fuzzed there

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

    def endpoints(topic: str, type_name: str) -> int:
        """Subscriptions of ``topic`` with ``type_name`` in the graph, any node's but the fuzzer's."""
        return sum(
            1
            for i in node.get_subscriptions_info_by_topic(topic)
            if i.topic_type == type_name and f"{i.node_namespace.rstrip('/')}/{i.node_name}" not in own
        )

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
        pub = node.create_publisher(msg_type, topic, qos)
        entry: dict[str, Any] = {
            "type": type_name,
            "subscribers": list(who),
            "pub": pub,
            "expected": 0,
            "matched": 0,
            "sent": 0,
            "wrong_type_sent": 0,
            "aimed": 0,
            "acked": False,
            "sha1": [],
        }
        report[topic if topic not in report else f"{topic} [{type_name}]"] = entry
        publishers.append((entry, pub, msg_type, True))
        wrong = JointState if msg_type is String else String
        publishers.append((entry, wrong_node.create_publisher(wrong, topic, qos), wrong, False))
        print(f"fuzzing {topic} [{type_name}] subscribed by {', '.join(who)}", flush=True)
    # Matching: every publisher of the right type has matched every subscription the graph lists
    # (the fuzz's wrong types match none, by design). Counted again each round: the graph may
    # learn of a subscription after the publisher matched it.
    deadline = time.monotonic() + args.match_timeout
    while True:
        for entry in report.values():
            entry["expected"] = endpoints(entry["pub"].topic_name, entry["type"])
            entry["matched"] = entry["pub"].get_subscription_count()
        missing = {t: e for t, e in report.items() if e["matched"] < max(e["expected"], 1)}
        if not missing or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    if missing:
        for topic, e in sorted(missing.items()):
            print(
                f"NOT MATCHED after {args.match_timeout:g} s: {topic} [{e['type']}]: "
                f"{e['matched']} of {e['expected']} subscriptions ({', '.join(e['subscribers'])})",
                flush=True,
            )
        return 3
    end = time.monotonic() + args.seconds
    period = 1.0 / args.rate
    next_t = time.monotonic()
    while time.monotonic() < end and publishers:
        clock_executor.spin_once(timeout_sec=0.0)
        entry, pub, msg_type, own_type = fuzz.rng.choice(publishers)
        topic = pub.topic_name
        if own_type and topic.endswith("/effort_command") and clock["ns"] >= 0 and fuzz.rng.random() < 0.3:
            for data in aimed_commands(clock["ns"], period_ns, fuzz.rng):
                pub.publish(data)
                entry["sent"] += 1
                entry["aimed"] += 1
                entry["sha1"].append(wire_sha1(data))
        else:
            msg = disarm(topic, fuzz.message(msg_type), fuzz.rng)
            if isinstance(msg, Clock):
                own_clocks.add(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
            bad = msg_type is JointState and fuzz.rng.random() < 0.5
            data = garbage(msg, fuzz.rng) if bad else serialize_message(msg)
            pub.publish(data)  # serialized: what goes on the wire is what is hashed
            if own_type:
                entry["sent"] += 1
                entry["sha1"].append(wire_sha1(data))
            else:
                entry["wrong_type_sent"] += 1
        next_t += period
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    for entry in report.values():  # reliable: the last ones may still be in flight
        entry["acked"] = entry["pub"].wait_for_all_acked(Duration(seconds=5.0))
    for topic, e in sorted(report.items()):
        print(
            f"sent {e['sent']} on {topic} ({e['aimed']} aimed, {e['wrong_type_sent']} of a wrong "
            f"type), matched {e['matched']} of {e['expected']} subscriptions, acknowledged: {e['acked']}",
            flush=True,
        )
        del e["pub"]
    total = sum(e["sent"] + e["wrong_type_sent"] for e in report.values())
    print(f"sent {total} messages on {len(report)} topics", flush=True)
    if args.report:
        with open(args.report, "w") as f:
            json.dump(report, f)
    clock_executor.shutdown()
    node.destroy_node()
    wrong_node.destroy_node()
    clock_node.destroy_node()
    rclpy.try_shutdown()
    rclpy.try_shutdown(context=wrong_context)
    rclpy.try_shutdown(context=clock_context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
