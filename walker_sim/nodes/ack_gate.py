"""Lockstep flow control: never run further ahead of a reliable subscriber than its queue holds.

A reliable KEEP_LAST(depth) writer drops its oldest sample once ``depth`` samples wait for a
subscriber's acknowledgement; a subscriber that is stopped (SIGSTOP) or starved for seconds would
lose ticks. Every ``every`` ticks the simulator therefore waits until all its per-tick samples are
acknowledged (``Publisher.wait_for_all_acked``); between two such points at most ``every`` ticks
are in flight, so with ``every`` < depth / 2 no queue can overflow. The wait is a round trip plus
one heartbeat period (5 ms: walker_sim/data/fastdds_profile.xml) when everyone keeps up.

A subscriber's own history is its own choice: KEEP_ALL (or a depth that holds a stall) loses
nothing; DDS acknowledges a KEEP_LAST(10) reader's samples on receipt, even those it overwrites.

One point in a row may be passed unacknowledged after RESUME_AFTER s: with 2 * every < depth the
queues still hold everything unacknowledged at the next point, which waits for good. It was meant
for a hang after a frozen (SIGSTOP) subscriber resumed (about 1 in 10 frozen-recorder runs, at
tick 0 or 450) and does not cure it: Fast DDS 2.14's shared-memory transport at times left the
resumed subscriber listening on a deleted segment, so nothing sent to it arrived again and the
next point waited for good. The cure: every node listens on UDP only
(walker_sim/data/fastdds_profile.xml says why).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from rclpy.duration import Duration

# Ticks between two acknowledgement points (0.9 s at 500 Hz), below half of QUEUE_DEPTH = 1000
# (ack_every: smaller for a smaller queue_depth). Each point costs a wait of about a round trip
# when every subscriber keeps up (more when the machine is loaded): 450 rather than 250 saves
# 44 % of them.
ACK_EVERY = 450


def ack_every(depth: int) -> int:
    """Ticks between acknowledgement points for per-tick queues of ``depth``: ACK_EVERY, or less
    than half the depth."""
    return max(1, min(ACK_EVERY, (depth - 1) // 2))


FIRST_WAIT = 0.02  # s: blocking wait at an acknowledgement point before the tick is deferred
RESUME_AFTER = 1.0  # s: an unacknowledged point is passed after this, if the previous one was not
_ZERO = Duration(nanoseconds=0)


class AckGate:
    """``ready(k)`` says whether tick k may run; when it may not, poll ``ready`` again later."""

    def __init__(
        self, publishers: Sequence[Any], every: int = ACK_EVERY, resume_after: float = RESUME_AFTER
    ) -> None:
        self.publishers = tuple(publishers)
        self.every = every
        self.resume_after = resume_after
        self.may_resume = True  # the previous point was acknowledged: this one may be passed without
        self.resumed = 0  # points passed unacknowledged
        self.waiting_since: float | None = None  # perf_counter when the current wait began
        self.waits = 0  # acknowledgement points that had to defer a tick
        self.waited = 0.0  # s, total time spent deferred
        self.longest = 0.0  # s, longest single deferral
        self.blocked = 0.0  # s, total time ready() blocked in its first wait at acknowledgement points
        self._first = Duration(nanoseconds=int(FIRST_WAIT * 1e9))

    def _acked(self, timeout: Duration) -> bool:
        return all(p.wait_for_all_acked(timeout) for p in self.publishers)

    def ready(self, k: int) -> bool:
        """True if tick k -> k+1 may run now. At an acknowledgement point the first call blocks up
        to FIRST_WAIT; later calls (from a poll timer) only look."""
        if k % self.every != 0:
            return True
        if self.waiting_since is None:
            t0 = time.perf_counter()
            acked = self._acked(self._first)
            self.blocked += time.perf_counter() - t0
            if acked:
                self.may_resume = True
                return True
            self.waiting_since = time.perf_counter()
            self.waits += 1
            return False
        if self._acked(_ZERO):
            self.may_resume = True
        elif self.may_resume and self.waiting_for() >= self.resume_after:
            self.may_resume = False  # the next point waits for good
            self.resumed += 1
        else:
            return False
        span = time.perf_counter() - self.waiting_since
        self.waited += span
        self.longest = max(self.longest, span)
        self.waiting_since = None
        return True

    def unacknowledged(self) -> list[str]:
        """The topics whose samples are not all acknowledged now (for the wait's warning)."""
        return [p.topic_name for p in self.publishers if not p.wait_for_all_acked(_ZERO)]

    @property
    def waiting(self) -> bool:
        """A tick is deferred at an acknowledgement point now (poll ``ready`` until it passes)."""
        return self.waiting_since is not None

    def waiting_for(self) -> float:
        """Seconds the current deferral has lasted (0 when not deferred)."""
        return 0.0 if self.waiting_since is None else time.perf_counter() - self.waiting_since
