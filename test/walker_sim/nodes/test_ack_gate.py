"""walker_sim.nodes.ack_gate without ROS: the spacing of acknowledgement points and the waits."""

from __future__ import annotations

from typing import Any

import pytest

from walker_sim.nodes import ack_gate
from walker_sim.nodes.ack_gate import ACK_EVERY, FIRST_WAIT, AckGate, ack_every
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


class _Clock:
    """perf_counter for walker_sim.nodes.ack_gate: moved by hand, and by a blocking wait."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class _BlockingPublisher(_Publisher):
    """A publisher whose unacknowledged wait_for_all_acked blocks its whole timeout."""

    def __init__(self, clock: _Clock) -> None:
        super().__init__()
        self.clock = clock

    def wait_for_all_acked(self, timeout: Any) -> bool:
        if not self.acked:
            self.clock.now += timeout.nanoseconds * 1e-9
        return super().wait_for_all_acked(timeout)


def test_ready_waits_only_at_acknowledgement_points_and_counts_deferrals(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    clock = _Clock()
    monkeypatch.setattr(ack_gate.time, "perf_counter", clock)
    pub = _BlockingPublisher(clock)
    gate = AckGate([pub], every=10)
    assert all(gate.ready(k) for k in range(1, 10)) and pub.calls == 0
    assert gate.ready(10) and pub.calls == 1 and gate.waits == 0 and gate.blocked == 0.0
    pub.acked = False
    assert not gate.ready(20) and gate.waits == 1 and gate.waiting
    # the first call blocked FIRST_WAIT (20 ms) before it deferred the tick
    assert gate.blocked == pytest.approx(FIRST_WAIT, abs=1e-12)
    assert gate.waiting_for() == 0.0
    clock.now += 0.25
    assert gate.waiting_for() == pytest.approx(0.25, abs=1e-12)
    assert not gate.ready(20)  # a poll only looks: no blocking wait
    assert gate.blocked == pytest.approx(FIRST_WAIT, abs=1e-12)
    clock.now += 0.05
    pub.acked = True
    assert gate.ready(20) and gate.waiting_since is None and not gate.waiting
    assert gate.waited == pytest.approx(0.30, abs=1e-12) and gate.longest == pytest.approx(0.30, abs=1e-12)
    # a second, shorter deferral adds to waited; longest keeps the longer one
    pub.acked = False
    assert not gate.ready(30)
    clock.now += 0.1
    pub.acked = True
    assert gate.ready(30) and gate.waits == 2
    assert gate.waited == pytest.approx(0.40, abs=1e-12) and gate.longest == pytest.approx(0.30, abs=1e-12)
    assert gate.blocked == pytest.approx(2 * FIRST_WAIT, abs=1e-12)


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
