"""Lockstep is exact for the sampled-data system, which is O(dt) off the continuous gait.

The ticked walker (zero-order hold, the law once per tick: the simulator's loop) walks the UVPDW
gait of Fig. 8 slightly faster than the continuous limit cycle; the error of the mean speed
shrinks in proportion to dt (bench/zoh_bench.py prints the table docs/topics.md quotes).
"""

from __future__ import annotations

import statistics

from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import simulate_samples
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters


def test_speed_error_of_the_zero_order_hold_is_first_order_in_dt() -> None:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None and lc.step is not None
    errors = {}
    for rate in (100.0, 200.0, 400.0):
        run = simulate_samples(model, law.torque_flagged, lc.fixed_point, 14.5 * lc.step.period, rate)
        speeds = [s.speed for s in run.steps()[4:14]]  # after the start-up transient
        errors[rate] = statistics.fmean(speeds) / lc.step.speed - 1.0
    # positive and shrinking with dt, as dt: x2 per halving (step-to-step jitter of the strike's
    # phase in the tick blurs the means by ~0.03 % at 100 Hz: hence the wide band 1.5..2.7)
    assert errors[100.0] > errors[200.0] > errors[400.0] > 0.0
    assert 1.5 < errors[100.0] / errors[200.0] < 2.7
    assert 1.5 < errors[200.0] / errors[400.0] < 2.7
    assert 0.0008 < errors[400.0] < 0.0025  # about 0.15 %: 0.6 s^-1 times dt (bench/zoh_bench.py)
