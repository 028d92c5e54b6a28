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

from walker_sim.nodes import command_port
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


def test_poll_runs_in_the_port_thread_until_withdrawn(node: Node, monkeypatch: pytest.MonkeyPatch) -> None:
    # Counted, not timed: the idle wait's timeout is an hour here, so nothing but the guard
    # condition can end it, and polls can only come one after another if every wait while a poll
    # is requested is a short one (POLL_PERIOD_NS): a port that kept the idle timeout would
    # poll at most once. The deadlines below only bound a hang.
    monkeypatch.setattr(command_port, "WAIT_TIMEOUT_NS", 3600 * 1_000_000_000)
    port = CommandPort(node)
    got: list[bytes] = []
    port.add("cmd", String, stream_qos(10), lambda data, gid: got.append(data))
    threads: list[str] = []
    port.start()
    try:
        time.sleep(0.3)
        assert threads == []  # nothing polls until asked
        port.poll(lambda: threads.append(threading.current_thread().name))
        # Asked from another thread while the port waits: the guard condition wakes it, and it
        # polls every POLL_PERIOD_NS from then on, with no message to wake it.
        assert _until(lambda: len(threads) >= 20, 30.0), len(threads)
        assert set(threads) == {"simulator-commands"}
        assert got == []  # no message woke it
        pub = node.create_publisher(String, "cmd", stream_qos(10))
        assert _until(lambda: pub.get_subscription_count() > 0)
        pub.publish(String(data="x"))
        assert _until(lambda: len(got) == 1)  # messages still served while polling
        port.poll(None)
        # A message handled after the withdrawal: the port's loop went round since, so a poll
        # that was running when it was withdrawn has returned.
        pub.publish(String(data="y"))
        assert _until(lambda: len(got) == 2)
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
