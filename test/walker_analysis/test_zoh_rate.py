"""Lockstep is exact for the sampled-data system, which is O(dt) off the continuous gait.

The ticked walker (zero-order hold, the law once per tick: the simulator's loop) walks the UVPDW
gait of Fig. 8 slightly faster than the continuous limit cycle; the error of the mean speed
shrinks in proportion to dt (bench/zoh_bench.py prints the table docs/topics.md quotes).
"""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import simulate_samples
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState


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


def test_samples_carry_the_effort_as_the_simulator_publishes_it() -> None:
    # docs/topics.md, joint_states: the torques applied over the tick that ended at the sample;
    # on virtual-flat feet u1 is the virtual ankle torque -M R g_n sin(theta1) at the sample's own
    # state (Eq. 30), as the simulator node computes it after its tick, not at the tick's start.
    from walker_sim.parameters import Feet

    model = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    run = simulate_samples(model, law.torque_flagged, lc.fixed_point, 0.5, 500.0)
    s, p = run.samples, model.params
    gain = p.total_mass * p.radius * p.gravity * math.cos(p.slope)
    assert np.array_equal(s.u1, np.array([model.virtual_ankle_torque(t) for t in s.theta1]))
    assert s.u1[1:] == pytest.approx(-gain * np.sin(s.theta1[1:]), rel=1e-12, abs=1e-12)
    # the hip: the law's command at the previous sample's state, held over the tick
    for k in (1, 100, 200):
        state = WalkerState(s.theta1[k - 1], s.theta2[k - 1], s.dtheta1[k - 1], s.dtheta2[k - 1])
        assert s.u2[k] == law.torque_flagged(*state)[1]
