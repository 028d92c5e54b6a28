"""AckPoints (the player's flow control) against stand-in publishers: where it waits, how long,
what it gives up. No ROS: the publishers only answer wait_for_all_acked."""

from __future__ import annotations

from typing import Any, cast

import pytest

from walker_analysis.nodes.ack_points import AckPoints, points_every


class FakePublisher:
    """Acknowledged once ``acked_after`` wait calls have been made (never with None)."""

    def __init__(self, acked_after: int | None = 0) -> None:
        self.acked_after = acked_after
        self.waits = 0

    def wait_for_all_acked(self, timeout: Any) -> bool:
        self.waits += 1
        return self.acked_after is not None and self.waits > self.acked_after


def _never() -> bool:
    return False


def test_points_every_half_history() -> None:
    assert [points_every(d) for d in (1, 2, 3, 1000)] == [1, 1, 1, 500]
    with pytest.raises(ValueError, match="depth must be >= 1, got 0"):
        points_every(0)


def test_a_point_before_the_message_that_could_overwrite_an_unacknowledged_one() -> None:
    acks = AckPoints(stall_s=10.0)
    pub = FakePublisher()
    acks.add("/s", cast(Any, pub), depth=4)  # a point every 2 messages
    waits = []
    for _ in range(7):
        assert acks.before_publish("/s", _never, lambda: None)
        waits.append(pub.waits)
    # messages 1, 2 unchecked; before 3, 5, 7 all earlier ones are acknowledged: never more than
    # 2 (half the depth) in flight
    assert waits == [0, 0, 1, 1, 2, 2, 3]
    assert acks.points == 3 and acks.stalls == 0


def test_a_lagging_subscriber_holds_the_point_and_the_caller_stays_responsive() -> None:
    acks = AckPoints(stall_s=10.0)
    pub = FakePublisher(acked_after=5)
    acks.add("/s", cast(Any, pub), depth=2)
    idle: list[str | None] = []

    def tick() -> None:  # what the player's diagnostics see meanwhile
        idle.append(None if acks.holding is None else acks.holding[0])

    assert acks.before_publish("/s", _never, tick)
    assert acks.before_publish("/s", _never, tick)  # the point: 6 waits
    assert pub.waits == 6 and idle == ["/s"] * 5  # diagnostics ticked between two waits
    assert acks.holding is None and acks.stalls == 0


class _Clock:
    """time.monotonic for walker_analysis.nodes.ack_points: moved only by a blocking wait."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class BlockingPublisher(FakePublisher):
    """Never acknowledged: each wait_for_all_acked blocks its whole timeout on ``clock``."""

    def __init__(self, clock: _Clock) -> None:
        super().__init__(acked_after=None)
        self.clock = clock

    def wait_for_all_acked(self, timeout: Any) -> bool:
        self.clock.now += timeout.nanoseconds / 1e9
        return super().wait_for_all_acked(timeout)


def test_a_point_held_past_the_stall_time_is_given_up_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    clock = _Clock()
    monkeypatch.setattr("walker_analysis.nodes.ack_points.time.monotonic", clock)
    stall_s = 0.03125  # less than one WAIT_SLICE_S, a binary fraction: the sums below are exact
    acks = AckPoints(stall_s=stall_s)
    pub = BlockingPublisher(clock)
    acks.add("/s", cast(Any, pub), depth=1)
    assert acks.before_publish("/s", _never, lambda: None)
    assert not acks.before_publish("/s", _never, lambda: None)
    # one wait of the whole stall time, then given up
    assert pub.waits == 1 and clock.now == 100.0 + stall_s
    assert acks.stalls == 1 and acks.waited_s == stall_s and acks.holding is None


def test_a_stop_ends_the_wait_without_counting_a_stall() -> None:
    acks = AckPoints(stall_s=10.0)
    acks.add("/s", cast(Any, FakePublisher(acked_after=None)), depth=1)
    acks.before_publish("/s", lambda: True, lambda: None)
    assert not acks.before_publish("/s", lambda: True, lambda: None)
    assert acks.stalls == 0


def test_keep_all_and_unknown_topics_have_no_points_but_the_end_waits_for_every_one() -> None:
    acks = AckPoints(stall_s=10.0)
    keep_all, slow, done = FakePublisher(acked_after=None), FakePublisher(acked_after=None), FakePublisher()
    acks.add("/all", cast(Any, keep_all), depth=None)
    acks.add("/slow", cast(Any, slow), depth=10)
    acks.add("/done", cast(Any, done), depth=10)
    for _ in range(100):
        assert acks.before_publish("/all", _never, lambda: None)
        assert acks.before_publish("/best_effort", _never, lambda: None)
    assert keep_all.waits == 0
    assert acks.wait_all(0.02, _never, lambda: None) == ["/all", "/slow"]
    assert done.waits == 1


def test_bad_stall_time() -> None:
    with pytest.raises(ValueError, match="stall_s must be > 0 s, got 0"):
        AckPoints(stall_s=0.0)
