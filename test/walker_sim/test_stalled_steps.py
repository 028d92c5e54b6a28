"""Steps whose integration stalls (walker_sim.engine.walking.step, SimulationLimits.stall_tick).

UVPDW's torque flips between +limit and -limit where theta_H' crosses 0 (Eq. 23's singularity
behind the clip): after a large disturbance the continuous closed loop slides along that surface
and DOP853 cannot follow it (the step stalls). With ``stall_tick`` the engine runs that step again
with the law sampled and held, exactly as the simulator node's tick loop (TickSimulator) runs it:
the same heel strike to round-off, and then the same verdict on falls as the simulator's.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

from walker_sim.disturbances import Push
from walker_sim.hybrid import (
    SIMULATOR_LIMITS,
    Failure,
    FailureKind,
    StepRecord,
    TickSimulator,
    fall_reason,
    simulate,
    simulate_step,
)
from walker_sim.laws import make_law
from walker_sim.limit_cycle import find_limit_cycle
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState

DT = 0.002  # SIMULATOR_LIMITS.stall_tick: the simulator node's default 500 Hz
STALL_FAILS = dataclasses.replace(SIMULATOR_LIMITS, stall_tick=0.0)
# A post-impact state of the default gait's basin whose first step slides (basin cell 24, 41 of
# dtheta1 0.6..1.8 x dtheta2 0..1.6, 60 x 60): it stalled and was called a fall; it converges.
Law = Callable[[float, float, float, float], tuple[float, float, bool]]
SLIDING = WalkerState(-0.3001310130093143, 0.3001310130093143, 1.088135593220339, 1.111864406779661)


@functools.cache
def gait() -> tuple[WalkerModel, Law, WalkerState]:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    cycle = find_limit_cycle(model, law)
    assert cycle.fixed_point is not None
    return model, law, cycle.fixed_point


def zoh_first_strike(model: WalkerModel, law: Law, start: WalkerState) -> tuple[float, WalkerState]:
    """The simulator node's loop (law once per tick, held) from start to its first heel strike."""
    sim = TickSimulator(model, start)
    command = law(*sim.state)[:2]
    for k in range(1, 3000):
        res = sim.advance(DT, command)
        sim.time = k * DT
        if res.heel_strikes:
            t, impact = res.heel_strikes[0]
            return t, impact.state
        command = law(*sim.state)[:2]
    raise AssertionError("no heel strike in 6 s")


def zoh_survives(model: WalkerModel, law: Law, start: WalkerState, push: float, strikes: int) -> bool:
    """The simulator node's verdict: a push at the first tick past midstance, then `strikes` heel
    strikes without a fall (fall_reason with the simulator's limits)."""
    sim = TickSimulator(model, start)
    command = law(*sim.state)[:2]
    pushed, count = False, 0
    for k in range(1, 60_000):
        res = sim.advance(DT, command)
        sim.time = k * DT
        count += len(res.heel_strikes)
        if count >= strikes:
            return True
        lim = SIMULATOR_LIMITS
        if fall_reason(model, sim.state.theta1, lim.fall_height, lim.max_leg_angle) is not None:
            return False
        if not pushed and count == 0 and sim.state.theta1 >= 0.0:
            sim.apply_push(push, 0.0)
            pushed = True
        command = law(*sim.state)[:2]
    return False


def test_a_sliding_step_stalls_without_stall_tick() -> None:
    model, law, _ = gait()
    out = simulate_step(model, law, SLIDING, limits=STALL_FAILS)
    assert isinstance(out, Failure) and out.kind is FailureKind.SINGULARITY
    assert "the integration stalled" in out.message


def test_the_stalled_step_is_the_simulators_tick_loop_to_round_off() -> None:
    model, law, _ = gait()
    out = simulate_step(model, law, SLIDING, limits=SIMULATOR_LIMITS)
    assert isinstance(out, StepRecord) and out.sampled
    t, after = zoh_first_strike(model, law, SLIDING)
    assert abs(out.period - t) < 1e-12
    assert max(abs(a - b) for a, b in zip(out.next_start, after, strict=True)) < 1e-10
    assert out.saturated  # it slid along the torque limit
    # a step that does not stall is not resampled (the default gait's own step)
    plain = simulate_step(model, law, gait()[2], limits=SIMULATOR_LIMITS)
    assert isinstance(plain, StepRecord) and not plain.sampled


def test_the_basin_cell_that_stalled_converges_as_in_the_simulator() -> None:
    model, law, fixed_point = gait()
    records, failure = simulate(model, law, SLIDING, 40, limits=SIMULATOR_LIMITS)
    assert failure is None and len(records) == 40
    assert records[0].sampled and not any(r.sampled for r in records[5:])
    final = records[-1].next_start
    assert max(abs(a - b) for a, b in zip(final, fixed_point, strict=True)) < 1e-3


def test_backward_push_verdicts_agree_with_the_simulators_tick_loop() -> None:
    """12 N s backward at midstance: the continuous run stalls (it used to count as a fall, which
    put max_push_backward at 11.67 N s); sampled, the walker survives, as in the simulator's own
    loop; at 13 N s both fall."""
    model, law, fixed_point = gait()
    for impulse, survives in ((12.0, True), (13.0, False)):
        push = {0: Push(-impulse)}
        _, stalled = simulate(model, law, fixed_point, 21, limits=STALL_FAILS, pushes=push)
        records, failure = simulate(model, law, fixed_point, 21, limits=SIMULATOR_LIMITS, pushes=push)
        assert (failure is None) is survives, (impulse, failure)
        assert zoh_survives(model, law, fixed_point, -impulse, 21) is survives
        if survives:
            assert stalled is not None and "the integration stalled" in stalled.message
            assert any(r.sampled for r in records)
