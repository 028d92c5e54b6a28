"""walker_sim.nodes.ack_gate without ROS: the spacing of acknowledgement points and the waits."""

from __future__ import annotations

from typing import Any

from walker_sim.nodes.ack_gate import ACK_EVERY, AckGate, ack_every
from walker_sim.ros_contract import QUEUE_DEPTH


class _Publisher:
    def __init__(self) -> None:
        self.acked = True
        self.calls = 0

    def wait_for_all_acked(self, timeout: Any) -> bool:
        self.calls += 1
        return self.acked


def test_acknowledgement_points_are_less_than_half_a_queue_apart() -> None:
    assert ack_every(QUEUE_DEPTH) == ACK_EVERY == 450
    assert 2 * ack_every(QUEUE_DEPTH) < QUEUE_DEPTH
    for depth in (1, 2, 3, 10, 100, 901, 5000):
        every = ack_every(depth)
        assert every >= 1 and (2 * every < depth or every == 1)


def test_ready_waits_only_at_acknowledgement_points_and_counts_deferrals() -> None:
    pub = _Publisher()
    gate = AckGate([pub], every=10)
    assert all(gate.ready(k) for k in range(1, 10)) and pub.calls == 0
    assert gate.ready(10) and pub.calls == 1 and gate.waits == 0
    pub.acked = False
    assert not gate.ready(20) and gate.waits == 1 and gate.waiting_for() >= 0.0
    assert not gate.ready(20)
    pub.acked = True
    assert gate.ready(20) and gate.waiting_since is None and gate.waited >= 0.0 and gate.blocked >= 0.0
