"""Per-message cost of the per-tick path's pre-serialized CDR (walker_sim.wire) against rclpy.

In-process, CPU time per call (medians of 5 batches of 20,000): rclpy.serialization's
serialize_message / deserialize_message of the simulator's JointState against
``JointStateLayout.pack`` / ``parse``, and ``Publisher.publish`` of the message against its bytes
(no subscriber: what the call itself costs, not the delivery).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from walker_sim.ros_contract import JOINT_NAMES, lean_pub, state_qos
from walker_sim.wire import JointStateLayout

N = 20_000


def cost(f: Callable[[], object]) -> float:
    f()
    runs = []
    for _ in range(5):
        t0 = time.process_time()
        for _ in range(N):
            f()
        runs.append((time.process_time() - t0) / N * 1e6)
    return statistics.median(runs)


def main() -> int:
    os.environ.setdefault("ROS_DOMAIN_ID", "98")
    rclpy.init()
    node = Node("wire_bench")
    msg = JointState()
    msg.name = list(JOINT_NAMES)
    msg.position, msg.velocity, msg.effort = [0.1, 0.2], [0.3, 0.4], [0.0, 0.5]
    layout = JointStateLayout(JOINT_NAMES, 2, 2, 2)
    data = serialize_message(msg)
    values = (0.1, 0.2, 0.3, 0.4, 0.0, 0.5)
    pub = lean_pub(node, JointState, "wire_bench_joint_states", state_qos())
    rows = [
        ("serialize_message(JointState)", cost(lambda: serialize_message(msg))),
        ("JointStateLayout.pack", cost(lambda: layout.pack(1, 2, values))),
        ("deserialize_message(JointState)", cost(lambda: deserialize_message(data, JointState))),
        ("JointStateLayout.parse", cost(lambda: layout.parse(data))),
        ("publish(JointState), no subscriber", cost(lambda: pub.publish(msg))),
        ("publish(bytes), no subscriber", cost(lambda: pub.publish(data))),
    ]
    print(f"per message, CPU (load average {os.getloadavg()[0]:.1f}):")
    for what, us in rows:
        print(f"  {what:38s} {us:6.2f} us")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
