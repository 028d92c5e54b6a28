"""A failed integration is an IntegrationError (still a FloatingPointError) that says where it
happened, why these parameters make the dynamics too stiff or singular there (Eq. 1's m b^2 against
the torque limit, a law's 0/0, a leg mass next to the hip) and what to try; the batch records it
per row when asked (walker_sim.integration_errors)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from walker_control.laws import make_law
from walker_sim.batch import BatchResult, simulate_batch
from walker_sim.engine import batch as engine_batch
from walker_sim.engine import dop853
from walker_sim.engine.layout import LAW_HELD, TOO_MANY_STEPS, U2, set_law
from walker_sim.errors import IntegrationError, SingularImpactError
from walker_sim.hybrid import (
    DEFAULT_TOLERANCES,
    SIMULATOR_LIMITS,
    TickSimulator,
    engine_params,
    simulate,
    simulate_step,
)
from walker_sim.integration_errors import attempt_cap, explain
from walker_sim.integrator import integrate
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

# theta_H' = 0 at the start: UVPDW's torque is clipped at once, +-1e6 N m on a 1 g leg
LIGHT_LEG = WalkerParameters(mass_leg=1e-3)
SINGULAR_START = WalkerState(-0.14, 0.14, 1.0, 1.0)
# `walker gait --b 1e-3 --radius 0`: the trial walk that underflows, and the state where it does
POINT_FEET_SHORT_B = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0, b=1e-3)
TRIAL_START = WalkerState(-0.26, 0.26, 0.7, -0.4)
# A 1 g leg 1 cm below the hip (m b^2 = 1e-7 kg m^2) under a held 1e6 N m: the steps that meet
# the tolerance are tiny (1e-9 s) but never underflow; before the engine's step cap one 2 ms tick
# of the simulator took 55 s of CPU and came back with theta2 at -2e7 rad.
STIFF = WalkerParameters(mass_leg=1e-3, b=0.01)
STIFF_TEXT = (
    "the dynamics are too stiff or singular for these parameters: the held torques (0, 1e+06) N m can "
    "accelerate the legs by "
)


def _light_leg() -> tuple[WalkerModel, object]:
    model = WalkerModel(LIGHT_LEG)
    return model, make_law("uvpdw", model, phi=0.01, torque_limit=1e6).torque_flagged


def test_an_underflowing_step_says_where_why_and_what_to_try() -> None:
    model, law = _light_leg()
    with pytest.raises(IntegrationError) as info:
        simulate_step(model, law, SINGULAR_START)  # type: ignore[arg-type]
    exc = info.value
    assert isinstance(exc, FloatingPointError)  # callers that caught FloatingPointError still do
    text = str(exc)
    assert text.startswith("step size underflow at t = 0.000000 s in the step from theta1 -0.14 rad")
    assert "m b^2 = 0.00025 kg m^2" in text and "--mass-leg 0.001, --b 0.5" in text
    assert "uvpdw divides by theta_H' (Eq. 23)" in text
    # 1e3 rad/s^2 over the 4e9 the 1e6 N m limit gives: 0.25 N m
    assert text.endswith("try --torque-limit 0.25 N m or less or a heavier --mass-leg")
    assert "\n" not in text


def test_the_point_foot_short_b_trial_is_explained_as_a_stop_before_midstance() -> None:
    model = WalkerModel(POINT_FEET_SHORT_B)
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    with pytest.raises(IntegrationError) as info:
        simulate_step(model, law, TRIAL_START)
    text = str(info.value)
    assert info.value.time == pytest.approx(0.160964, abs=1e-6)
    assert "the walker came to rest before midstance" in text and "--radius 0 m feet" in text
    assert "X_g' / theta_H' (Eq. 23) is 0/0" in text
    assert "--b 0.001 m puts the leg mass next to the hip" in text
    assert "m b^2 = 5e-06 kg m^2" in text and "a larger --b (Table I: 0.5 m)" in text


def test_simulate_names_the_step_from_1() -> None:
    model, law = _light_leg()
    with pytest.raises(IntegrationError) as info:
        simulate(model, law, SINGULAR_START, 3)  # type: ignore[arg-type]
    assert info.value.step == 1 and " in step 1 (there " in str(info.value)


def test_it_pickles_with_its_message_for_the_workers() -> None:
    model, law = _light_leg()
    with pytest.raises(IntegrationError) as info:
        simulate(model, law, SINGULAR_START, 3)  # type: ignore[arg-type]
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is IntegrationError and str(back) == str(info.value) and back.step == 1
    impact = SingularImpactError("singular impact equations", 1.0, (0.0, 0.0, 0.0, 0.0))
    assert isinstance(impact, ZeroDivisionError) and isinstance(impact, FloatingPointError)
    assert str(pickle.loads(pickle.dumps(impact))) == str(impact)


def test_the_default_robot_has_nothing_to_blame() -> None:
    model = WalkerModel(WalkerParameters())
    p = engine_params(model, make_law("uvpdw", model, phi=0.01).torque_flagged)
    text = explain(p, (-0.3, 0.3, 1.1, 0.8))  # on the gait, 20 N m: about 17 rad/s^2
    assert text.startswith("the dynamics are too stiff or singular at this state") and "try" in text
    assert "torque limit" not in text and "--b" not in text


def test_the_batch_raises_naming_the_row_or_records_it() -> None:
    model, law = _light_leg()
    p = engine_params(model, law, SIMULATOR_LIMITS)  # type: ignore[arg-type]
    fine = (-0.3, 0.3, 1.1, 0.2)  # falls, no integration failure
    starts = np.array([fine, tuple(SINGULAR_START)])
    with pytest.raises(
        IntegrationError, match=r"^step size underflow in step 1 of row 1 \(from theta1 -0\.14"
    ):
        simulate_batch(p, starts, 3)
    res = simulate_batch(p, starts, 3, record_errors=True)
    alone = simulate_batch(p, starts[:1], 3)
    assert res.outcome_name(0) == alone.outcome_name(0) == "fell"
    assert res.reason(0, model, SIMULATOR_LIMITS) == alone.reason(0, model, SIMULATOR_LIMITS)
    assert res.outcome_name(1) == "error" and res.is_error(1) and not res.is_error(0)
    reason = res.reason(1, model, SIMULATOR_LIMITS)
    assert reason.startswith("step size underflow in step 1 (there theta1 -0.14")
    assert reason.endswith("try --torque-limit 0.25 N m or less or a heavier --mass-leg")


def test_a_tick_with_an_absurd_command_blames_the_held_torques() -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    sim = TickSimulator(model, WalkerState(-0.15, 0.15, 0.9, 0.5))
    sim.advance(0.01, (0.0, 0.0))  # (a first tick of 1e300 N m divides by zero in the first step's estimate)
    with pytest.raises(IntegrationError) as info:
        sim.advance(0.001, (0.0, 1e300))
    text = str(info.value)
    assert "in the tick from t = 0.010000 s" in text and "the held torques (0, 1e+300) N m" in text


def test_a_tick_too_stiff_for_the_tolerance_stops_at_the_step_cap() -> None:
    model = WalkerModel(STIFF)
    sim = TickSimulator(model, SINGULAR_START)
    with pytest.raises(IntegrationError) as info:
        sim.advance(0.002, (0.0, 1e6))
    text = str(info.value)
    assert isinstance(info.value, FloatingPointError)  # what the simulator node catches
    assert dop853.MAX_ATTEMPTED_STEPS == 100_000  # Hairer's NMAX
    assert text.startswith("more than 100000 integration steps in one integration at t = ")
    assert " in the tick from t = 0.000000 s (there theta1 " in text and STIFF_TEXT in text
    assert "m b^2 = 1e-07 kg m^2 (Eq. 1's M22; --mass-leg 0.001, --b 0.01)" in text
    assert text.endswith("try a larger --b (Table I: 0.5 m) or a heavier --mass-leg") and "\n" not in text
    # the engine's own account: exactly the cap attempted, the tick's 2 ms not reached
    p = model.engine_array.copy()
    set_law(p, LAW_HELD)
    DEFAULT_TOLERANCES.apply(p)
    p[U2] = 1e6
    assert attempt_cap(p) == 100_000
    res = np.zeros(dop853.RES_SIZE)
    y0 = np.array(SINGULAR_START)
    args = (dop853.EVENT_ARMED, True, False, np.empty((0, 5)), 0, res)
    status, _ = dop853.integrate(p, 0.0, y0, 0.002, 0.0, *args)
    assert status == TOO_MANY_STEPS == 11
    assert res[dop853.RES_STEPS] + res[dop853.RES_REJECTED] == 100_000
    assert 0.0 < res[dop853.RES_T] < 0.002
    assert info.value.time == res[dop853.RES_T] and info.value.state == tuple(res[1:5])
    # the Python face of the integrator says the same
    with pytest.raises(
        IntegrationError, match=r"^more than 100000 integration steps in one integration at t = "
    ):
        integrate(p, 0.0, tuple(SINGULAR_START), 0.002)


def test_a_batch_row_over_the_step_cap_is_an_error_row() -> None:
    # (a walking step meets its STALLED limit first: the cap is 10 attempts per accepted step it
    # allows; test_engine_interpreted runs the cap through the steps, batches and basins)
    model, law = _light_leg()
    p = engine_params(model, law, SIMULATOR_LIMITS)  # type: ignore[arg-type]
    assert attempt_cap(p) == 100_000 and attempt_cap(engine_params(model, law)) == 200_000  # type: ignore[arg-type]
    res = BatchResult(
        np.array([engine_batch.FELL]),
        np.array([0]),
        np.array([TOO_MANY_STEPS]),
        np.array([tuple(SINGULAR_START)]),
        p.reshape(1, -1),
    )
    assert res.is_error(0) and res.outcome_name(0) == "error" and res.failure_kind(0) is None
    reason = res.reason(0, model, SIMULATOR_LIMITS)
    assert reason.startswith(
        "more than 100000 integration steps in one integration in step 1 (there theta1 -0.14"
    )
    assert reason.endswith("try --torque-limit 0.25 N m or less or a heavier --mass-leg")
