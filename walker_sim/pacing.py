"""The realtime tick schedule: which ticks are due by the wall clock, and how late each ran.

Tick k -> k+1 is due at anchor + (k + 1 - anchor_k) * period. The simulator node's pacer is a
periodic timer, so the schedule must be anchored on the timer's own phase (the nominal time of a
call), not on the time a call happened to run: anchored on a first call that ran 0.2 ms or more
later than the calls after it, every later call found its tick not yet due (the early-wake-up
allowance is a tenth of a period), so each tick ran one call late, about 1.7 ms at 500 Hz, and
the run counted nearly every tick late (1 run in 3-4 here, 2026-12-22, on both sides of an A/B;
test/walker_sim/test_pacing.py). Pure: the node gives it the times.
"""

from __future__ import annotations

EARLY = 0.1  # of a period: a wake-up this much early (timer jitter) still counts for its tick


def timer_phase(now: float, until_next_call: float | None, period: float) -> float:
    """The nominal time of the periodic timer's call running at ``now``: its next call is
    ``until_next_call`` s away (rcl's timer.time_until_next_call()), so this one was due a period
    before that; ``now`` itself if the timer does not say (None, or an answer outside one period)."""
    if until_next_call is None or not 0.0 <= until_next_call <= period:
        return now
    return now + until_next_call - period


class TickSchedule:
    """Ticks paced by the wall clock from an anchor (times in s of one monotonic clock)."""

    def __init__(self, period: float, max_catch_up: int) -> None:
        self.period = period
        self.max_catch_up = max(1, max_catch_up)  # more due at once is an overrun: re-anchored
        self._t0 = 0.0
        self._k0 = 0

    def anchor(self, t: float, k: int) -> None:
        """Tick k -> k+1 is due at t + period."""
        self._t0, self._k0 = t, k

    def due(self, now: float, early: float = EARLY) -> int:
        """The tick count the simulation should have reached at ``now``."""
        return self._k0 + int((now - self._t0) / self.period + early)

    def deadline(self, k: int) -> float:
        """When tick k -> k+1 was due."""
        return self._t0 + (k + 1 - self._k0) * self.period

    def overrun(self, due: int, k: int) -> bool:
        """More ticks due than the pacer catches up (the process was stopped, or far too slow)."""
        return due - k > self.max_catch_up


class StallWatch:
    """Whether the simulator's own loop ran: a controller's silence counts only while it does.

    The pacer (realtime) and the lockstep watchdog call :meth:`beat` at each of their calls. A gap
    longer than ``limit`` (half the command_timeout) means the simulator itself was stopped
    (SIGSTOP) or starved by the host: the controller's commands of that time wait unread in its
    queue, so its watchdog counts from :attr:`resumed`, the call after the gap, instead."""

    def __init__(self) -> None:
        self.alive = 0.0  # the last call
        self.resumed = 0.0  # the first call after the last stall

    def beat(self, now: float, limit: float) -> float:
        """A call at ``now``: the gap before it if that was a stall (0 < limit < gap), else 0."""
        gap, self.alive = now - self.alive, now
        if 0.0 < limit < gap:
            self.resumed = now
            return gap
        return 0.0
