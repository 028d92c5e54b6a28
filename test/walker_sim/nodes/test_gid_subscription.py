"""GidSubscription (the publisher GID of every message, from rcl's take) and subscribe_from, in one
process: the GID is the graph's endpoint GID of the publisher that sent it, a refused message is
never deserialized, a burst is drained in one wake-up, and destroy() leaves the node usable.

ROS_DOMAIN_ID 156.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_sim.ros_contract import stream_qos
from walker_sim.ros_gid_subscription import (
    MAX_TAKE_PER_WAKE,
    GidSubscription,
    publisher_endpoints,
    subscribe_from,
)


@pytest.fixture
def nodes() -> Iterator[tuple[Node, Node, Node, Any]]:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = Context()
    rclpy.init(context=context, domain_id=156)
    made = [Node(n, namespace="/walker", context=context) for n in ("listener", "ctl", "rogue")]
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(made[0])
    try:
        yield made[0], made[1], made[2], executor
    finally:
        executor.shutdown()
        for n in made:
            n.destroy_node()
        rclpy.try_shutdown(context=context)


def _spin_until(executor: Any, cond: Callable[[], bool], timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():
        executor.spin_once(timeout_sec=0.02)
    return cond()


def _command(k: int) -> JointState:
    msg = JointState(name=["hip"], effort=[float(k)])
    msg.header.stamp.sec = k
    return msg


def test_each_message_comes_with_its_publishers_graph_gid(nodes: Any) -> None:
    listener, ctl, rogue, executor = nodes
    topic = "/walker/ctl/effort_command"
    got: list[tuple[int, bytes]] = []
    seen: list[bytes] = []
    allowed: set[bytes] = set()

    def accept(gid: bytes) -> bool:
        seen.append(gid)
        return not allowed or gid in allowed

    sub = GidSubscription(
        listener,
        JointState,
        topic,
        stream_qos(1000),
        accept,
        lambda m, g: got.append((m.header.stamp.sec, g)),
    )
    p_ctl = ctl.create_publisher(JointState, topic, stream_qos(10))
    p_rogue = rogue.create_publisher(JointState, topic, stream_qos(10))
    assert _spin_until(
        executor, lambda: sub.get_publisher_count() == 2 and len(publisher_endpoints(listener, topic)) == 2
    )
    graph = dict((gid, name) for name, gid in publisher_endpoints(listener, topic))
    assert sorted(graph.values()) == ["/walker/ctl", "/walker/rogue"]
    p_ctl.publish(_command(1))
    p_rogue.publish(_command(2))
    assert _spin_until(executor, lambda: len(got) == 2)
    assert {graph[g]: k for k, g in got} == {"/walker/ctl": 1, "/walker/rogue": 2}
    # Refused messages are counted, never handed on; the owner's get through a burst of strangers.
    allowed.add(next(g for g, n in graph.items() if n == "/walker/ctl"))
    got.clear()
    for k in range(300):
        p_rogue.publish(_command(1000 + k))
    p_ctl.publish(_command(7))
    assert _spin_until(executor, lambda: len(got) == 1 and sub.taken >= 302)
    assert got[0][0] == 7 and sub.refused >= 300
    sub.destroy()
    sub.destroy()  # idempotent
    assert sub not in list(listener.waitables)
    executor.spin_once(timeout_sec=0.05)  # the executor copes with the removed waitable


def test_a_burst_is_drained_in_one_wake_up(nodes: Any) -> None:
    listener, ctl, _, executor = nodes
    topic = "/walker/ctl/burst"
    got: list[int] = []
    GidSubscription(
        listener,
        JointState,
        topic,
        stream_qos(1000),
        lambda g: True,
        lambda m, g: got.append(m.header.stamp.sec),
    )
    pub = ctl.create_publisher(JointState, topic, stream_qos(1000))
    assert _spin_until(executor, lambda: pub.get_subscription_count() == 1)
    for k in range(MAX_TAKE_PER_WAKE):
        pub.publish(_command(k))
    # all of them in the reader's queue before the one wake-up (not a wall-clock wait for them)
    assert pub.wait_for_all_acked(Duration(seconds=10))
    executor.spin_once(timeout_sec=1.0)
    assert got == list(range(MAX_TAKE_PER_WAKE))


def test_subscribe_from_hands_on_only_the_owners_messages(nodes: Any) -> None:
    listener, ctl, rogue, executor = nodes
    got: list[str] = []
    refused: list[str] = []
    subscribe_from(
        listener,
        String,
        "status",
        stream_qos(10),
        "/walker/ctl",
        lambda m: got.append(m.data),
        refused.append,
    )
    p_ctl = ctl.create_publisher(String, "status", stream_qos(10))
    p_rogue = rogue.create_publisher(String, "status", stream_qos(10))
    assert _spin_until(executor, lambda: len(publisher_endpoints(listener, "/walker/status")) == 2)
    assert _spin_until(
        executor, lambda: p_ctl.get_subscription_count() == 1 and p_rogue.get_subscription_count() == 1
    )
    p_rogue.publish(String(data='{"event": "fall"}'))
    p_ctl.publish(String(data="real"))
    assert _spin_until(executor, lambda: got == ["real"] and refused == ["/walker/rogue"])


def test_subscribe_from_holds_what_comes_before_the_graph_knows_its_publisher(
    nodes: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first records of a stream can arrive before this process's graph cache has their
    publisher's node (at 6x real time walker bringup lost the analysis node's first steps so):
    they are held and handed on in order once the graph places the publisher, a stranger's still
    refused. The lag is made certain here: the graph answers nothing until the messages are taken."""
    import walker_sim.ros_gid_subscription as gs

    listener, ctl, rogue, executor = nodes
    blind = [True]
    real = gs.publisher_endpoints
    monkeypatch.setattr(gs, "publisher_endpoints", lambda n, t: [] if blind[0] else real(n, t))
    got: list[str] = []
    refused: list[str] = []
    subscribe_from(
        listener,
        String,
        "steps",
        stream_qos(100),
        "/walker/ctl",
        lambda m: got.append(m.data),
        refused.append,
    )
    p_ctl = ctl.create_publisher(String, "steps", stream_qos(100))
    p_rogue = rogue.create_publisher(String, "steps", stream_qos(100))
    assert _spin_until(
        executor, lambda: p_ctl.get_subscription_count() == 1 and p_rogue.get_subscription_count() == 1
    )
    for k in range(20):
        p_ctl.publish(String(data=f"step {k}"))
    p_rogue.publish(String(data='{"event": "finished"}'))
    end = time.monotonic() + 0.5
    while time.monotonic() < end:  # taken, but held: the graph cannot place their publishers
        executor.spin_once(timeout_sec=0.02)
    assert got == [] and refused == []
    blind[0] = False  # the graph catches up
    assert _spin_until(
        executor, lambda: got == [f"step {k}" for k in range(20)] and refused == ["/walker/rogue"]
    )
    p_ctl.publish(String(data="after"))
    assert _spin_until(executor, lambda: got[-1:] == ["after"])
