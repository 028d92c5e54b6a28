"""walker_sim.pacing: the realtime schedule anchored on the pacer timer's phase."""

from __future__ import annotations

import pytest

from walker_sim.pacing import EARLY, StallWatch, TickSchedule, timer_phase

P = 0.002  # 500 Hz


def _pace(calls: list[tuple[int, float]], anchor_on_phase: bool, t0: float = 100.0) -> list[float]:
    """The simulator node's pacer (_pace) over a periodic timer whose n-th call is due at
    t0 + n P; ``calls``: (n, how much later it ran), in order (a call rcl skipped is not there).
    The lateness of every tick run."""
    schedule = TickSchedule(P, 50)
    k, late = 0, []
    for i, (n, lat) in enumerate(calls):
        now = t0 + n * P + lat
        until_next = t0 + (n + 1) * P - now if lat < P else t0 + (n + 1 + int(lat / P)) * P - now
        if i == 0:
            schedule.anchor(timer_phase(now, until_next, P) if anchor_on_phase else now, k)
        due = schedule.due(now)
        while k < due:
            late.append(now - schedule.deadline(k))
            k += 1
    return late


def test_a_first_call_that_ran_late_does_not_make_every_tick_a_period_late() -> None:
    latencies = [(0, 0.0005)] + [(n, 0.00005) for n in range(1, 1000)]  # the first 0.5 ms late
    late = _pace(latencies, anchor_on_phase=True)
    assert len(late) == 999  # one tick a call after the first
    assert max(late) == pytest.approx(0.00005, abs=1e-9)  # each tick as late as its call
    # Anchored on the first call's own time (the node until 2026-12-22): each tick ran one call
    # after it was due, 1.55 ms late, and every tick counted as late (lateness > P / 2).
    old = _pace(latencies, anchor_on_phase=False)
    assert min(old[1:]) == pytest.approx(P - 0.00045, abs=1e-9) and min(old[1:]) > 0.5 * P


def test_a_call_that_runs_late_makes_only_its_ticks_late() -> None:
    # call 500 runs 5.1 ms late: rcl skips calls 501 and 502, and that call runs three ticks
    calls = [(n, 0.00005) for n in range(500)] + [(500, 0.0051)] + [(n, 0.00005) for n in range(503, 1000)]
    late = sorted(_pace(calls, anchor_on_phase=True))
    assert late[-3:] == pytest.approx([0.0051 - 2 * P, 0.0051 - P, 0.0051], abs=1e-9)
    assert late[-4] == pytest.approx(0.00005, abs=1e-9)  # the rest as late as their call


def test_timer_phase() -> None:
    assert timer_phase(10.0005, 0.0015, P) == pytest.approx(10.0)
    assert timer_phase(10.0, None, P) == 10.0  # the timer does not say: the call's own time
    assert timer_phase(10.0, -0.001, P) == 10.0  # an answer outside one period: not used
    assert timer_phase(10.0, 0.003, P) == 10.0


def test_due_and_deadline_with_the_early_allowance() -> None:
    s = TickSchedule(P, 50)
    s.anchor(1.0, 7)
    assert s.deadline(7) == pytest.approx(1.0 + P)
    assert s.due(1.0 + P * (1 - EARLY) + 1e-9) == 8  # a wake-up a tenth early counts
    assert s.due(1.0 + P * (1 - EARLY) - 1e-6) == 7
    assert s.due(1.0 + P * 0.95, early=0.0) == 7  # degraded lockstep: no allowance
    assert not s.overrun(57, 7) and s.overrun(58, 7)


def test_stall_watch_reports_only_gaps_beyond_the_limit() -> None:
    w = StallWatch()
    w.alive = 10.0
    assert w.beat(10.2, 0.25) == 0.0 and w.resumed == 0.0  # a slow call, not a stall
    assert w.beat(10.7, 0.25) == pytest.approx(0.5) and w.resumed == 10.7
    assert w.beat(10.71, 0.25) == 0.0 and w.resumed == 10.7 and w.alive == 10.71
    assert w.beat(20.0, 0.0) == 0.0 and w.resumed == 10.7  # limit 0: no watchdog, no stalls
    assert w.beat(20.25, 0.25) == 0.0  # exactly the limit is not beyond it
