"""One step numbering everywhere (issue 8, section 5): step k ends with heel strike k since the
start or the last reset; step 1 begins at the start or the reset and is shown, flagged partial.

Also: the step tracker's memory stays bounded over many steps (issue 9)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_analysis.samples import JointSamples
from walker_analysis.steps import StepCounter, StepMetrics, StepTracker, analyze_steps
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters


def _run(seconds: float, rate: float = 500.0) -> SampledRun:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, seconds, rate)


@pytest.fixture(scope="module")
def with_reset() -> tuple[WalkerModel, JointSamples, list[float], float]:
    """1.6 s of walking (late in step 2: theta1 > 0), a reset to the initial state, 1.8 s more."""
    a, b = _run(1.6), _run(1.8)
    dt = float(a.samples.t[1])
    t_reset = float(a.samples.t[-1]) + dt
    assert a.samples.theta1[-1] > 0.0 and a.samples.theta_h[-1] > 0.0  # the reset looks like a strike
    cols = [np.concatenate([getattr(a.samples, c), getattr(b.samples, c)]) for c in _COLS]
    cols[0][len(a.samples) :] += t_reset
    strikes = [*a.strike_times, *(t + t_reset for t in b.strike_times)]
    return a.model, JointSamples(*cols), strikes, t_reset


_COLS = ("t", "theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2")


def _feed(
    tracker: StepTracker, s: JointSamples, strikes: list[float], resets: list[float], late: bool = False
) -> list[StepMetrics]:
    out: list[StepMetrics] = []
    pending, rpending = list(strikes), list(resets)
    for k in range(len(s)):
        row = s.row(k)
        while not late and rpending and rpending[0] <= row[0]:  # status comes before the state
            out += tracker.add_reset(rpending.pop(0))
        out += tracker.add_sample(*row)
        while late and rpending and rpending[0] <= row[0]:  # ... or just after it
            out += tracker.add_reset(rpending.pop(0))
        while pending and pending[0] <= row[0]:  # the heel_strike event follows the tick's state
            tracker.add_heel_strike(pending.pop(0))
    return out


def test_counter() -> None:
    c = StepCounter()
    assert [c.strike() for _ in range(3)] == [(1, True), (2, False), (3, False)]
    c.reset()
    assert c.strike() == (1, True)


def test_first_partial_step_is_shown_and_flagged() -> None:
    run = _run(2.6)
    steps = analyze_steps(run.model, run.samples, run.strike_times)
    assert len(run.strike_times) == 3
    assert [s.step for s in steps] == [1, 2, 3]
    assert [s.partial for s in steps] == [True, False, False]
    first = steps[0]
    assert first.t_start == 0.0 and first.period == pytest.approx(run.strike_times[0], abs=1e-12)
    for s, end in zip(steps, run.strike_times, strict=True):  # step k ends with heel strike k
        assert s.t_start + s.period == pytest.approx(end, abs=1e-12)
    # the walk starts at the limit cycle's 0+ state, so the partial step is a whole step here
    assert first.period == pytest.approx(steps[1].period, rel=2e-3)


def test_reset_restarts_the_numbering(
    with_reset: tuple[WalkerModel, JointSamples, list[float], float],
) -> None:
    model, s, strikes, t_reset = with_reset
    steps = analyze_steps(model, s, strikes, [t_reset])
    assert [(x.step, x.partial) for x in steps] == [(1, True), (1, True), (2, False)]
    assert steps[1].t_start == t_reset
    # without the reset event the jump to the initial state reads as a heel strike
    assert [x.step for x in analyze_steps(model, s, strikes)] == [1, 2, 3, 4]  # 2 is the fake one


@pytest.mark.parametrize("late", [False, True], ids=["reset-first", "reset-after-its-state"])
def test_tracker_numbers_as_analyze(
    with_reset: tuple[WalkerModel, JointSamples, list[float], float], late: bool
) -> None:
    model, s, strikes, t_reset = with_reset
    online = _feed(StepTracker(model), s, strikes, [t_reset], late)
    offline = analyze_steps(model, s, strikes, [t_reset])
    assert [x.record() for x in online] == [x.record() for x in offline]


def test_tracker_memory_is_bounded() -> None:
    """Kept items after many steps: the current step's samples and the last event times only."""
    run = _run(130.0, rate=100.0)  # ~158 steps at 100 Hz
    model, s = run.model, run.samples
    tracker = StepTracker(model)
    steps = _feed(tracker, s, run.strike_times, [])
    assert len(steps) > 150
    longest = max(x.samples for x in steps) + 1
    assert tracker.kept_items() <= longest + 2 * StepTracker.EVENT_WINDOW
    assert len(tracker._strikes) == StepTracker.EVENT_WINDOW
    assert tracker._buf.shape[1] == 4096  # never grown


def test_the_counter_takes_the_simulators_numbers_over() -> None:
    c = StepCounter()
    assert c.strike(7) == (7, True)  # begun mid-run: the simulator's number, first step partial
    assert c.strike() == (8, False) and c.strike(9) == (9, False)
    c.reset()
    assert c.strike(1) == (1, True)


def test_samples_begun_mid_run_are_numbered_as_the_simulator_online_and_offline(tmp_path: Path) -> None:
    """A recorder started late, or an analysis node restarted, sees the run from some sample on:
    with the heel_strike events' numbers, its steps are the simulator's steps k, k+1, ... (the
    first partial), the same records offline (a bag) and online (StepTracker), bit for bit."""
    from walker_analysis.run_bag import load_bag, write_run_bag

    run = _run(4.2)
    numbers = {t: k for k, t in enumerate(run.strike_times, start=1)}
    cut = int(np.searchsorted(run.samples.t, run.strike_times[1])) + 40  # in the simulator's step 3
    late = SampledRun(
        run.params,
        run.samples.slice(cut, len(run.samples)),
        [t for t in run.strike_times if t > run.samples.t[cut]],
        strike_steps={t: k for t, k in numbers.items() if t > run.samples.t[cut]},
    )
    offline = late.steps()
    assert [s.step for s in offline] == [3, 4, 5] and [s.partial for s in offline] == [True, False, False]
    for s in offline:
        assert s.t_start + s.period == run.strike_times[s.step - 1]
    back = load_bag(write_run_bag(late, tmp_path / "late"))
    assert back.strike_steps == late.strike_steps  # through a bag (its stamps are whole ns)
    assert [(s.step, s.partial) for s in back.steps()] == [(s.step, s.partial) for s in offline]
    tracker = StepTracker(late.model)
    online: list[StepMetrics] = []
    pending = sorted(late.strike_times)
    for k in range(len(late.samples)):
        online += tracker.add_sample(*late.samples.row(k))
        while pending and pending[0] <= late.samples.t[k]:
            t = pending.pop(0)
            tracker.add_heel_strike(t, late.strike_steps[t])
    assert online == offline
    # without the numbers, it counts from its own first sample (a foreign bag)
    assert [s.step for s in analyze_steps(late.model, late.samples, late.strike_times)] == [1, 2, 3]


def test_a_restart_without_reset_starts_the_steps_afresh_online_and_offline(tmp_path: Path) -> None:
    # A simulator killed and started again publishes from t = 0 without a reset event: the
    # tracker fed both runs returns the steps of each run alone, none spanning the two (before,
    # a step ran from the first run's last strike across the jump back in time, period < 0), and
    # the first run's heel-strike events, at the very times of the second's, pair with nothing of
    # it. A bag of both runs reads back as the two runs (it was one run sorted by stamp, the two
    # interleaved) and `walker analyze` gives the node's steps.
    from walker_analysis.run_bag import load_bag, write_run_bag

    a, b = _run(1.6), _run(2.6)
    model = a.model
    alone = [_feed(StepTracker(model), r.samples, list(r.strike_times), []) for r in (a, b)]
    assert [len(steps) for steps in alone] == [1, 3] and alone[1][0].partial
    tracker = StepTracker(model)
    both = _feed(tracker, a.samples, list(a.strike_times), [])
    both += _feed(tracker, b.samples, list(b.strike_times), [])
    assert both == alone[0] + alone[1]
    assert (tracker.restarts, tracker.resets) == (1, 0)
    assert tracker.last_restart == (float(a.samples.t[-1]), 0.0)
    a.later_runs = [b]
    back = load_bag(write_run_bag(a, tmp_path / "restarted"))
    assert [len(r.samples) for r in (back, *back.later_runs)] == [len(a.samples), len(b.samples)]
    assert back.strike_times == a.strike_times and back.later_runs[0].strike_times == b.strike_times
    assert np.allclose(back.later_runs[0].samples.t, b.samples.t, rtol=0.0, atol=1e-12)  # ns stamps
    live = StepTracker(model)  # the node fed the bag's stamps: the same steps, bit for bit
    online = [step for r in (back, *back.later_runs) for step in _feed(live, r.samples, r.strike_times, [])]
    assert back.steps() == online and [s.step for s in online] == [1, 1, 2, 3]
    # ... while a reset (time going on) is no restart
    tracker = StepTracker(model)
    _feed(tracker, a.samples, list(a.strike_times), [0.9])
    assert (tracker.restarts, tracker.resets) == (0, 1)
