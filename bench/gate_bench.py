"""Command gate benchmark (issue 9): what a message on a command topic costs the simulator.

In one process, a publisher sends bursts of 1000 sensor_msgs/JointState commands to one
subscription, spun by a SingleThreadedExecutor; the figure is the CPU time (process_time) to take
the burst, per message, median of 7 bursts:

* ``rclpy``: an ordinary rclpy subscription with an empty callback (what every stranger's message
  cost the simulator before the gate: rclpy's take, deserialization and callback dispatch);
* ``refused``: walker_sim.ros_gid_subscription.GidSubscription refusing every message by its
  publisher GID (a stranger's flood: taken, never deserialized);
* ``accepted``: the same subscription accepting and deserializing every message (the owner's).
"""

from __future__ import annotations

import os
import statistics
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


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    try:
        cost = {kind: measure(kind, i) for i, kind in enumerate(("rclpy", "refused", "accepted"))}
    finally:
        rclpy.try_shutdown()
    for kind, seconds in cost.items():
        print(f"command topic, {kind:8s} CPU per message {seconds * 1e6:7.1f} us")
    print(f"a stranger's message costs {cost['rclpy'] / cost['refused']:.0f}x less than an rclpy callback")
    return 0


if __name__ == "__main__":
    sys.exit(main())
