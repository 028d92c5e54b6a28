"""The rclpy harness of the recorder and player node tests (importable: pytest puts test/ on
sys.path, see pyproject.toml): a context on a private domain, a test node, the subprocesses."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState


@dataclass
class Ros:
    """An rclpy context on a private domain, a test node, and the subprocesses started."""

    context: Context
    node: Node
    executor: Any
    env: dict[str, str]
    prefix: str
    processes: list[subprocess.Popen[str]] = field(default_factory=list)

    def start(self, command: list[str]) -> subprocess.Popen[str]:
        process = subprocess.Popen(
            command, env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.processes.append(process)
        return process

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()


def joint_state(k: int) -> JointState:
    """A small JointState whose first position is k (to check order and identity)."""
    msg = JointState()
    msg.name = ["theta1", "theta2"]
    msg.position = [float(k), 0.5]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]
    return msg
