"""walker_analysis/bringup_run.py: bringup's gated subscriptions (status, heel_strike, the analysis
node's steps) keep every message until bringup takes them, so a stranger's burst on the topic
cannot push the owner's message out first.

Deterministic: bringup's own node is not spun until the owner's one message and the stranger's
burst after it are acknowledged, i.e. in its history. With the keep-last subscriptions of before
(100 status events, 1,000 heel strikes, 100 steps), a burst of 1,200 left only the stranger's,
and bringup never saw the simulator's ``finished`` (such a run ends only at its timeout).
ROS_DOMAIN_ID 196; localhost discovery only.
"""

from __future__ import annotations

import json
import time
from typing import Any

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from walker_analysis.bringup_run import gated_topics
from walker_sim.ros_contract import stream_qos

NS = "/walker"
SIMULATOR = f"{NS}/simulator"
BURST = 1200  # more than the 1,000 (heel_strike) and 100 (status, steps) keep-last held before


def test_every_gated_subscription_is_reliable_and_keeps_all() -> None:
    gates = gated_topics(SIMULATOR, NS)
    assert set(gates) == {"status", "heel_strike", "analysis/steps"}
    for topic, (qos, owner) in gates.items():
        assert qos.history == HistoryPolicy.KEEP_ALL, topic
        assert qos.reliability == ReliabilityPolicy.RELIABLE, topic
        assert owner == (f"{NS}/analysis" if topic == "analysis/steps" else SIMULATOR)
    # analysis/steps matched late still gets the analysis node's history
    assert gates["analysis/steps"][0].durability == DurabilityPolicy.TRANSIENT_LOCAL


@pytest.mark.parametrize("topic", ["status", "heel_strike", "analysis/steps"])
def test_a_strangers_burst_does_not_push_out_the_owners_message(ros_domain: Any, topic: str) -> None:
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from walker_sim.ros_contract import history_qos
    from walker_sim.ros_gid_subscription import subscribe_from

    ctx = ros_domain(196)
    qos, owner = gated_topics(SIMULATOR, NS)[topic]
    got: list[str] = []
    bringup = Node("walker_bringup", namespace=NS, context=ctx)
    gate = subscribe_from(bringup, String, topic, qos, owner, lambda m: got.append(m.data))
    # as the owner and a stranger publish it: transient_local for the steps, volatile otherwise
    offered = history_qos(100) if topic == "analysis/steps" else stream_qos(1000)
    pubs = [  # each its own participant, as another process
        Node(name, namespace=NS, context=ros_domain(196)).create_publisher(String, topic, offered)
        for name in (owner.rsplit("/", 1)[1], "stranger")
    ]
    ex = SingleThreadedExecutor(context=ctx)
    try:
        deadline = time.monotonic() + 20.0
        while not all(p.get_subscription_count() for p in pubs):  # DDS matching: no spin needed
            assert time.monotonic() < deadline, "no match"
            time.sleep(0.02)
        mine, theirs = pubs
        owners = String(data=json.dumps({"event": "finished", "time": 4.0, "ticks": 2000}))
        mine.publish(owners)
        fake = String(data=json.dumps({"event": "fall", "time": 1.0}))
        for _ in range(BURST):
            theirs.publish(fake)
        assert all(p.wait_for_all_acked(Duration(seconds=10)) for p in pubs)
        assert got == []  # nothing taken yet
        ex.add_node(bringup)
        deadline = time.monotonic() + 20.0
        while got != [owners.data]:
            assert time.monotonic() < deadline, got[:3]
            ex.spin_once(timeout_sec=0.02)  # the graph places the GIDs (held until it does)
        ex.spin_once(timeout_sec=0.1)
        assert got == [owners.data]  # the stranger's refused
    finally:
        gate.destroy()
        ex.shutdown()
        bringup.destroy_node()
