"""Fixtures of the recorder and player node tests: an rclpy context on a private ROS_DOMAIN_ID
(from the test's name and the pid, localhost-only discovery), a test node, and the subprocesses a
test starts, killed whatever happens."""

from __future__ import annotations

import os
import uuid
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from ros_harness import Ros

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def ros(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[Ros]:
    domain = 1 + zlib.crc32(f"{request.node.nodeid}:{os.getpid()}".encode()) % 100
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node(f"test_{uuid.uuid4().hex[:8]}", context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    harness = Ros(context, node, executor, env, f"/t{uuid.uuid4().hex[:10]}")
    try:
        yield harness
    finally:
        for process in harness.processes:
            if process.poll() is None:
                process.kill()
            process.wait(timeout=10)
            if process.stdout is not None:
                process.stdout.close()
            if process.stderr is not None:
                process.stderr.close()
        executor.shutdown()
        cast(Any, node).destroy_node()
        rclpy.shutdown(context=context)
