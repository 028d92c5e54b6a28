"""walker_sim.nodes.ack_gate without ROS: the spacing of acknowledgement points and the waits."""

from __future__ import annotations

from typing import Any

from walker_sim.nodes.ack_gate import ACK_EVERY, AckGate, ack_every
from walker_sim.ros_contract import QUEUE_DEPTH


class _Publisher:
    def __init__(self, topic_name: str = "/walker/joint_states") -> None:
        self.topic_name = topic_name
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
    assert not gate.ready(20) and gate.waits == 1 and gate.waiting_for() >= 0.0 and gate.waiting
    assert not gate.ready(20)
    pub.acked = True
    assert (
        gate.ready(20)
        and gate.waiting_since is None
        and not gate.waiting
        and gate.waited >= 0.0
        and gate.blocked >= 0.0
    )


def test_the_wait_names_the_topics_not_yet_acknowledged() -> None:
    js, clock = _Publisher(), _Publisher("/clock")
    gate = AckGate([js, clock], every=10)
    assert gate.unacknowledged() == []
    clock.acked = False
    assert gate.unacknowledged() == ["/clock"]


def test_one_unacknowledged_point_in_a_row_is_passed_after_resume_after() -> None:
    pub = _Publisher()
    pub.acked = False
    gate = AckGate([pub], every=10, resume_after=0.0)
    assert 2 * gate.every < QUEUE_DEPTH  # the queues hold two points' worth: nothing lost
    assert not gate.ready(10)  # the first call only starts the wait
    assert gate.ready(10) and gate.resumed == 1 and not gate.may_resume
    assert not gate.ready(20)
    assert not gate.ready(20) and not gate.ready(20)  # the next point waits for good
    pub.acked = True
    assert gate.ready(20) and gate.may_resume and gate.resumed == 1
    pub.acked = False
    assert not gate.ready(30) and gate.ready(30) and gate.resumed == 2  # acknowledged since: again


def test_an_unacknowledged_point_waits_resume_after_before_it_is_passed() -> None:
    pub = _Publisher()
    pub.acked = False
    gate = AckGate([pub], every=10, resume_after=3600.0)
    assert not gate.ready(10)
    assert not any(gate.ready(10) for _ in range(5)) and gate.resumed == 0
