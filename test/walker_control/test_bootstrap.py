"""walker_control.bootstrap: which state of a burst a (re)started controller answers, and when."""

from __future__ import annotations

from walker_control.bootstrap import LIFETIME, QUIET, Bootstrap


def _burst(boot: Bootstrap[str], stamps: range, t0: float, gap: float) -> float:
    """Offer states stamped ``stamps`` (ns) ``gap`` s apart from t0; the time of the last."""
    t = t0
    for k in stamps:
        t = t0 + (k - stamps.start) * gap
        boot.offer(k, f"state {k}", t)
    return t


def test_the_newest_state_is_answered_once_the_burst_is_quiet_however_long_it_took() -> None:
    boot: Bootstrap[str] = Bootstrap(0.0)
    end = _burst(boot, range(1000), 0.0, 0.0004)  # 0.4 s: longer than the old fixed 0.15 s end
    assert boot.check(end + 0.5 * QUIET) == (None, False)  # not quiet yet
    assert boot.check(end + QUIET) == ((999, "state 999"), False)
    assert boot.check(end + 2 * QUIET) == (None, False)  # answered once


def test_a_burst_that_resumes_after_a_stall_is_answered_again_at_its_newest() -> None:
    boot: Bootstrap[str] = Bootstrap(0.0)
    end = _burst(boot, range(400), 0.0, 0.0001)
    assert boot.check(end + QUIET) == ((399, "state 399"), False)  # the stall looked like the end
    end = _burst(boot, range(400, 1000), end + QUIET, 0.0001)
    assert boot.check(end + QUIET) == ((999, "state 999"), False)


def test_older_states_after_the_newest_do_not_replace_it() -> None:
    boot: Bootstrap[str] = Bootstrap(0.0)
    boot.offer(7, "new", 0.0)
    boot.offer(3, "old", 0.001)
    assert boot.check(0.001 + QUIET) == ((7, "new"), False)


def test_a_live_state_ends_it_without_an_answer() -> None:
    boot: Bootstrap[str] = Bootstrap(0.0)
    boot.offer(5, "state 5", 0.0)
    boot.live = True  # realtime: the live subscription's states are newer
    assert boot.check(1.0) == (None, True)
    assert boot.done and boot.check(2.0) == (None, False)


def test_it_ends_after_its_lifetime_with_whatever_it_has() -> None:
    boot: Bootstrap[str] = Bootstrap(10.0)
    assert boot.check(10.0 + LIFETIME - 0.01) == (None, False)  # nothing came
    assert boot.check(10.0 + LIFETIME) == (None, True)
    late: Bootstrap[str] = Bootstrap(0.0)
    late.offer(1, "state 1", LIFETIME - 0.01)  # still arriving at the end: answered, then it goes
    assert late.check(LIFETIME) == ((1, "state 1"), True)
