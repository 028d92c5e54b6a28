"""The player's flow control: a reliable KEEP_LAST(depth) publisher never overwrites a sample that a
matched subscriber has not acknowledged.

A reliable keep-last writer makes room for a new sample by dropping its oldest, acknowledged or
not (Fast DDS); a subscriber that lags by more than ``depth`` samples (a busy host, SIGSTOP) is
then told those samples are gone ("message lost") and never gets them. That is how a paced replay
lost joint states: the bag records joint_states as transient_local with an unknown depth, the
player offered it with depth 1, and any lag of two samples lost one (README, Known limits).

Every ``every`` messages on a publisher (half its depth), :meth:`AckPoints.before_publish` waits
until every matched reliable reader has acknowledged everything published so far
(``Publisher.wait_for_all_acked``), so at most ``every`` samples are ever unacknowledged. When
everyone keeps up a point costs about a round trip plus a heartbeat period (5 ms:
walker_sim/data/fastdds_profile.xml); a lagging subscriber holds the player there instead of
losing messages. A point held ``stall_s`` (a subscriber that never catches up, or a dead one until
its lease ends) is given up: the player goes on, counted in ``stalls`` and warned about by the
caller, and the subscriber may then lose messages.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from rclpy.duration import Duration
from rclpy.publisher import Publisher

WAIT_SLICE_S = 0.05  # one wait_for_all_acked call: between two, the caller's idle() runs


@dataclass
class _Tracked:
    publisher: Publisher
    every: int | None  # None: KEEP_ALL (flow-controlled by DDS), waited for at the end only
    since_point: int = 0  # messages published since the last acknowledgement point


def points_every(depth: int) -> int:
    """Messages between two acknowledgement points of a KEEP_LAST(depth) publisher."""
    if depth < 1:
        raise ValueError(f"a publisher's history depth must be >= 1, got {depth}")
    return max(1, depth // 2)


class AckPoints:
    """``add(topic, publisher, depth)``; ``before_publish(topic, ...)`` before each publication;
    ``wait_all(...)`` at the end. ``waited_s`` (s waiting in all), ``points``, ``stalls``, and
    ``holding`` (the topic and monotonic start of the wait in progress, for the caller's idle())."""

    def __init__(self, stall_s: float) -> None:
        if not stall_s > 0.0:
            raise ValueError(f"stall_s must be > 0 s, got {stall_s}")
        self.stall_s = stall_s
        self._tracked: dict[str, _Tracked] = {}
        self.waited_s = 0.0
        self.points = 0
        self.stalls = 0
        self.holding: tuple[str, float] | None = None

    def add(self, topic: str, publisher: Publisher, depth: int | None) -> None:
        """A reliable publisher: KEEP_LAST(depth), or KEEP_ALL with depth None."""
        self._tracked[topic] = _Tracked(publisher, None if depth is None else points_every(depth))

    def before_publish(self, topic: str, stopped: Callable[[], bool], idle: Callable[[], None]) -> bool:
        """Count a message about to be published on ``topic``; at a point, wait for the acks first.
        False when the point was given up (stalled, or ``stopped()``) with samples unacknowledged."""
        tracked = self._tracked.get(topic)
        if tracked is None or tracked.every is None:  # best effort or KEEP_ALL: nothing to overwrite
            return True
        if tracked.since_point < tracked.every:
            tracked.since_point += 1
            return True
        tracked.since_point = 1
        self.points += 1
        acked = self._wait(topic, tracked.publisher, self.stall_s, stopped, idle)
        if not acked and not stopped():
            self.stalls += 1
        return acked

    def wait_all(self, timeout_s: float, stopped: Callable[[], bool], idle: Callable[[], None]) -> list[str]:
        """Wait up to ``timeout_s`` until every publisher's samples are acknowledged; the topics
        still unacknowledged (in the order added)."""
        deadline = time.monotonic() + timeout_s
        left: list[str] = []
        for topic, tracked in self._tracked.items():
            remaining = max(deadline - time.monotonic(), 0.0)
            if not self._wait(topic, tracked.publisher, remaining, stopped, idle):
                left.append(topic)
        return left

    def _wait(
        self,
        topic: str,
        publisher: Publisher,
        timeout_s: float,
        stopped: Callable[[], bool],
        idle: Callable[[], None],
    ) -> bool:
        start = time.monotonic()
        deadline = start + timeout_s
        self.holding = (topic, start)
        try:
            while not publisher.wait_for_all_acked(_slice(deadline)):
                if stopped() or time.monotonic() >= deadline:
                    return False
                idle()
            return True
        finally:
            self.holding = None
            self.waited_s += time.monotonic() - start


def _slice(deadline: float) -> Duration:
    remaining = min(max(deadline - time.monotonic(), 0.0), WAIT_SLICE_S)
    return Duration(nanoseconds=int(remaining * 1e9))
