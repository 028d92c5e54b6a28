"""Command gate benchmark (issue 9): what a message on a command topic costs the simulator.

In one process, a publisher sends bursts of 1000 sensor_msgs/JointState commands to one
subscription, spun by a SingleThreadedExecutor; the figure is the CPU time (process_time) to take
the burst, per message, median of 7 bursts:

* ``rclpy``: an ordinary rclpy subscription with an empty callback (what every stranger's message
  cost the simulator before the gate: rclpy's take, deserialization and callback dispatch);
* ``refused``: walker_sim.ros_gid_subscription.GidSubscription refusing every message by its
  publisher GID (a stranger's flood: taken, never deserialized);
* ``accepted``: the same subscription accepting and deserializing every message (the owner's).

Then a flood from another process (about 3 kHz, as the process manages on this machine) at an
otherwise idle subscriber for 3 s: messages taken per second and the subscriber's CPU fraction
(wake-ups included), rclpy callback vs refused by GID.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from walker_sim.ros_contract import lean_sub, stream_qos  # noqa: E402
from walker_sim.ros_gid_subscription import GidSubscription  # noqa: E402

BURST = 1000
BURSTS = 7


def measure(kind: str, index: int) -> float:
    """Median CPU seconds per message for one kind of subscription."""
    a = Node(f"bench_pub_{index}")
    b = Node(f"bench_sub_{index}")
    topic = f"/bench_gate_{index}/effort_command"
    taken = [0]

    def count(*_: Any) -> None:
        taken[0] += 1

    def refuse(_: bytes) -> bool:
        taken[0] += 1
        return False

    if kind == "rclpy":
        sub: Any = lean_sub(b, JointState, topic, count, stream_qos(BURST))
    elif kind == "refused":
        sub = GidSubscription(b, JointState, topic, stream_qos(BURST), refuse, count)
    else:
        sub = GidSubscription(b, JointState, topic, stream_qos(BURST), lambda _: True, count)
    pub = a.create_publisher(JointState, topic, stream_qos(BURST))
    executor = SingleThreadedExecutor()
    executor.add_node(b)
    while pub.get_subscription_count() == 0:
        executor.spin_once(timeout_sec=0.05)
    msg = JointState(name=["hip"], effort=[1.5])
    per_message = []
    for _ in range(BURSTS):
        taken[0] = 0
        for _ in range(BURST):
            pub.publish(msg)
        time.sleep(0.2)  # all delivered into the subscription's queue
        c0 = time.process_time()
        while taken[0] < BURST:
            executor.spin_once(timeout_sec=0.1)
        per_message.append((time.process_time() - c0) / BURST)
    executor.shutdown()
    if isinstance(sub, GidSubscription):
        sub.destroy()
    b.destroy_node()
    a.destroy_node()
    return statistics.median(per_message)


FLOOD_TOPIC = "/bench_gate_flood/effort_command"


def flood_publisher(seconds: float, rate: float = 3000.0) -> None:
    """The flooding process: bursts every 10 ms at about ``rate`` messages per second."""
    node = Node("bench_flooder")
    pub = node.create_publisher(JointState, FLOOD_TOPIC, stream_qos(1000))
    msg = JointState(name=["hip"], effort=[float("nan")])
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t0 = time.monotonic()
        for _ in range(int(rate / 100)):
            pub.publish(msg)
        time.sleep(max(0.0, 0.01 - (time.monotonic() - t0)))
    node.destroy_node()


def measure_flood(kind: str) -> tuple[float, float]:
    """(messages taken per second, CPU fraction of the subscriber) under a flood for 3 s."""
    node = Node(f"bench_flooded_{kind}")
    taken = [0]

    def count(*_: Any) -> None:
        taken[0] += 1

    def refuse(_: bytes) -> bool:
        taken[0] += 1
        return False

    if kind == "rclpy":
        sub: Any = lean_sub(node, JointState, FLOOD_TOPIC, count, stream_qos(1000))
    else:
        sub = GidSubscription(node, JointState, FLOOD_TOPIC, stream_qos(1000), refuse, count)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    flooder = subprocess.Popen([sys.executable, __file__, "--flood-publisher"], env=dict(os.environ))
    try:
        settle = time.monotonic() + 2.0
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        taken[0] = 0
        c0, t0 = time.process_time(), time.monotonic()
        while time.monotonic() < t0 + 3.0:
            executor.spin_once(timeout_sec=0.05)
        c1, t1 = time.process_time(), time.monotonic()
    finally:
        flooder.kill()
        flooder.wait()
    executor.shutdown()
    if isinstance(sub, GidSubscription):
        sub.destroy()
    node.destroy_node()
    return taken[0] / (t1 - t0), (c1 - c0) / (t1 - t0)


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    try:
        if sys.argv[1:] == ["--flood-publisher"]:
            flood_publisher(8.0)
            return 0
        cost = {kind: measure(kind, i) for i, kind in enumerate(("rclpy", "refused", "accepted"))}
        flood = {kind: measure_flood(kind) for kind in ("rclpy", "refused")}
    finally:
        rclpy.try_shutdown()
    for kind, seconds in cost.items():
        print(f"command topic, {kind:8s} CPU per message {seconds * 1e6:7.1f} us (burst of {BURST})")
    print(f"a stranger's message costs {cost['rclpy'] / cost['refused']:.0f}x less than an rclpy callback")
    for kind, (rate, cpu) in flood.items():
        print(f"flood from another process, {kind:8s} {rate:6.0f} msg/s taken, {cpu * 100:5.1f} % of a core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
