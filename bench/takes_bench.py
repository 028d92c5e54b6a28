"""What the analysis node's publisher gate costs per message on its batched takes.

In one process, a node ``simulator`` publishes bursts of BURST joint states (the simulator's CDR
layout) on ``joint_states``; three BatchedTakes (walker_analysis.nodes.batched_takes) subscribe
it and each takes every burst with one ``take_all``; the figure is the CPU time (process_time) of
that call per message, median over BURSTS bursts, the variants interleaved burst by burst:

* ``ungated``: ``add(topic, ...)`` without an owner: the take loop as before the gate;
* ``accepted``: gated, owner = the publishing node (the analysis node's path for the simulator);
* ``refused``: gated, owner = another node (a stranger's messages: taken, counted, not handed on).

Usage: ``python bench/takes_bench.py [--bursts 15] [--burst 500]`` (under ``isolated``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from walker_analysis.nodes.batched_takes import BatchedTakes  # noqa: E402
from walker_sim.ros_contract import JOINT_STATES_LAYOUT, stream_qos  # noqa: E402

VARIANTS = {"ungated": None, "accepted": "/simulator", "refused": "/someone_else"}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bursts", type=int, default=15)
    p.add_argument("--burst", type=int, default=500, help="messages per burst (the reader keeps all)")
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    sim = Node("simulator")
    reader = Node("analysis")
    qos = stream_qos(args.burst + 100)
    pub: Any = sim.create_publisher(JointState, "joint_states", qos)
    takes = {name: BatchedTakes(reader) for name in VARIANTS}
    for name, owner in VARIANTS.items():
        takes[name].add("joint_states", JointState, qos, owner)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() < len(VARIANTS) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)  # the graph knows the publisher's node: no message waits for discovery
    per: dict[str, list[float]] = {name: [] for name in VARIANTS}
    handed: dict[str, int] = dict.fromkeys(VARIANTS, 0)
    values = [0.1, -0.2, 1.0, 0.5, 0.0, 0.3]
    for b in range(args.bursts + 1):
        for k in range(args.burst):
            ns = (b * args.burst + k) * 2_000_000
            pub.publish(JOINT_STATES_LAYOUT.pack(ns // 1_000_000_000, ns % 1_000_000_000, values))
        time.sleep(0.3)  # every sample in every reader's history
        for name in VARIANTS:
            t0 = time.process_time()
            got = takes[name].take_all()
            used = time.process_time() - t0
            if b:  # the first burst warms up (and lets a late graph update land)
                per[name].append(used / args.burst)
                handed[name] += len(got)
            else:
                takes[name].refused.clear()
    print(f"BatchedTakes.take_all, CPU per message (bursts of {args.burst}, median of {args.bursts}):")
    for name in VARIANTS:
        us = [x * 1e6 for x in per[name]]
        refused = sum(takes[name].refused.values())
        print(
            f"  {name:9s} {statistics.median(us):5.2f} us  (min {min(us):.2f}, max {max(us):.2f}; "
            f"handed on {handed[name]}, refused {refused})"
        )
    for t in takes.values():
        t.close()
    reader.destroy_node()
    sim.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
