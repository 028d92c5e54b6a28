"""CommandPort's poll: a callback requested from any thread runs in the port's own thread every
POLL_PERIOD_NS until withdrawn (the lockstep acknowledgement wait polls there, not on a timer made
from the port's thread), next to the messages it serves.

ROS_DOMAIN_ID 175.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import String

from walker_sim.nodes.command_port import CommandPort
from walker_sim.ros_contract import stream_qos


@pytest.fixture
def node() -> Iterator[Node]:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    context = Context()
    rclpy.init(context=context, domain_id=175)
    made = Node("port_test", context=context)
    try:
        yield made
    finally:
        made.destroy_node()
        rclpy.try_shutdown(context=context)


def _until(cond: Callable[[], bool], timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end and not cond():
        time.sleep(0.005)
    return cond()


def test_poll_runs_in_the_port_thread_until_withdrawn(node: Node) -> None:
    port = CommandPort(node)
    got: list[bytes] = []
    port.add("cmd", String, stream_qos(10), lambda data, gid: got.append(data))
    threads: list[str] = []
    port.start()
    try:
        time.sleep(0.3)
        assert threads == []  # nothing polls until asked
        port.poll(lambda: threads.append(threading.current_thread().name))
        # Asked from another thread while the port waits (0.1 s timeout): the guard condition
        # wakes it, so polls come every 2 ms, not every 0.1 s.
        assert _until(lambda: len(threads) >= 20, 1.0), len(threads)
        assert set(threads) == {"simulator-commands"}
        pub = node.create_publisher(String, "cmd", stream_qos(10))
        assert _until(lambda: pub.get_subscription_count() > 0)
        pub.publish(String(data="x"))
        assert _until(lambda: len(got) == 1)  # messages still served while polling
        port.poll(None)
        time.sleep(0.05)
        n = len(threads)
        time.sleep(0.3)
        assert len(threads) == n  # withdrawn: no more calls
    finally:
        port.close()
    assert port.error is None


def test_a_poll_that_raises_ends_the_thread_with_its_error(node: Node) -> None:
    port = CommandPort(node)
    port.start()

    def boom() -> None:
        raise RuntimeError("poll failed")

    try:
        port.poll(boom)
        assert _until(lambda: port.error is not None)
        assert isinstance(port.error, RuntimeError)
    finally:
        port.close()
