"""The DOP853 integrator and the heel-strike event location (walker_sim.engine.dop853, guard).

The method is checked on problems with closed-form solutions (its order, its event location, the
armed/upward-only rule). Those tests swap the engine's right-hand side for the closed-form one,
which only the interpreted engine allows: they run in a child pytest with NUMBA_DISABLE_JIT=1
(test_closed_form_checks_run_interpreted), the same source as the compiled engine. The walker itself is
checked compiled, against a much tighter run.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
import pytest

from walker_sim.engine import dop853, rk_step
from walker_sim.engine.layout import GROUND_STEP, LAW, LAW_HELD, SIZE
from walker_sim.hybrid import StepRecord, engine_params, simulate_step
from walker_sim.integrator import Deriv, IntegrationResult, State4, Tolerances, integrate
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

# Fixed points (just after heel strike) of two gaits, from find_limit_cycle; any nearby walking
# state would do, these just make sure a heel strike happens.
UVPDW_START = WalkerState(-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
PASSIVE_START = WalkerState(-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)

interpreted = pytest.mark.skipif(
    not numba.config.DISABLE_JIT,
    reason="swaps the rhs: runs interpreted (test_closed_form_checks_run_interpreted)",
)
Rhs4 = Callable[[float, float, float, float], Deriv]


def test_closed_form_checks_run_interpreted() -> None:
    # The closed-form tests below, in a child pytest with the JIT off (the engine's reference mode).
    if numba.config.DISABLE_JIT:
        pytest.skip("already interpreted")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(Path(__file__)),
            "-k",
            "method_",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert out.stdout.splitlines()[-1].startswith("6 passed"), out.stdout[-500:]


def _swap(monkeypatch: pytest.MonkeyPatch, rhs: Rhs4) -> None:
    swapped = lambda _p, a, b, c, d: rhs(a, b, c, d)  # noqa: E731
    monkeypatch.setattr(dop853, "stance_rhs", swapped)  # integrate's first derivative
    monkeypatch.setattr(rk_step, "stance_rhs", swapped)  # the stages of every step


def _integrate(
    monkeypatch: pytest.MonkeyPatch,
    rhs: Rhs4,
    y: State4,
    t_end: float,
    event: str | None = None,
    use_rate: bool = True,
    tol: Tolerances | None = None,
) -> IntegrationResult:
    _swap(monkeypatch, rhs)
    p = np.zeros(SIZE)
    # a non-passive law: the engine then integrates the power channels (it skips them for the
    # passive law on point feet, whose powers are exactly zero; the swapped rhs has its own)
    p[LAW] = LAW_HELD
    (tol or Tolerances()).apply(p)
    return integrate(p, 0.0, y, t_end, event=event, use_rate=use_rate)


def bisect(f: Callable[[float], float], lo: float, hi: float) -> float:
    """Root of f in [lo, hi] (f(lo) < 0 < f(hi)) to rounding."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --- the method itself (interpreted: the rhs is swapped for closed-form problems) -----------------
@interpreted
def test_method_dop853_is_eighth_order_in_state_and_quadrature(monkeypatch: pytest.MonkeyPatch) -> None:
    # Fixed steps on y'' = -y, z'' = -4 z with the power channel theta1^2: halving h divides the
    # global error by 2^8 = 256 for an 8th-order method (measured 258, and 263 for the
    # quadrature). Accept 180..400: a 7th-order slip (128) or a broken weight fails.
    def rhs(a: float, b: float, c: float, d: float) -> Deriv:
        return (c, d, -a, -4.0 * b, 0.0, a * a, 0.0)

    _swap(monkeypatch, rhs)
    p = np.zeros(SIZE)
    ks = np.empty((dop853.N_ROWS, 7))
    T = 4.0
    exact = (math.cos(T), math.sin(2 * T), -math.sin(T), 2 * math.cos(2 * T))
    q_exact = T / 2 + math.sin(2 * T) / 4  # int_0^T cos^2
    errors, q_errors = [], []
    for h in (0.5, 0.25, 0.125):
        y: tuple[float, ...] = (1.0, 0.0, 0.0, 2.0)
        k = np.array(rhs(*y))
        q = 0.0
        for _ in range(round(T / h)):
            out = dop853.dop853_step(p, y[0], y[1], y[2], y[3], k, h, ks, True)
            y, k = out[:4], ks[dop853.N_STAGES].copy()
            q += out[5]
        errors.append(max(abs(a - b) for a, b in zip(y, exact, strict=True)))
        q_errors.append(abs(q - q_exact))
    for e in (errors, q_errors):
        assert 180 < e[0] / e[1] < 400, e
        assert 180 < e[1] / e[2] < 400, e


@interpreted
def test_method_adaptive_error_follows_tolerance(monkeypatch: pytest.MonkeyPatch) -> None:
    # Over 5 s of a harmonic oscillator (about one period), the global error stays within 100x the
    # local tolerance (error control per step; the error accumulates over ~20-60 steps).
    def rhs(a: float, b: float, c: float, d: float) -> Deriv:
        return (c, d, -a, -b, 0.0, c * c, 0.0)

    for tol in (1e-8, 1e-11):
        res = _integrate(monkeypatch, rhs, (1.0, 0.0, 0.0, 1.0), 5.0, tol=Tolerances(rtol=tol, atol=tol))
        assert not res.event
        assert res.t == 5.0
        exact = (math.cos(5.0), math.sin(5.0), -math.sin(5.0), math.cos(5.0))
        assert max(abs(a - b) for a, b in zip(res.y, exact, strict=True)) < 100 * tol
        assert res.quad[1] == pytest.approx(2.5 - math.sin(10.0) / 4, abs=100 * tol)


@interpreted
def test_method_non_finite_rhs_raises_floating_point_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def rhs(a: float, b: float, c: float, d: float) -> Deriv:
        return (c, d, math.nan, 0.0, 0.0, 0.0, 0.0)

    with pytest.raises(FloatingPointError, match="step size underflow"):
        _integrate(monkeypatch, rhs, (0.0, 0.0, 1.0, 0.0), 1.0)


@interpreted
def test_method_watch_stops_the_integration_at_a_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    # The walker's watch (law at its limit, fall, stance leg backwards) runs at every accepted
    # point; here theta1' = 1 - t turns backwards at t = 1: the integration stops at the first
    # accepted point past it, which is the last trajectory point.
    def rhs(a: float, b: float, c: float, d: float) -> Deriv:
        return (c, d, -1.0, 0.0, 0.0, 0.0, 0.0)

    _swap(monkeypatch, rhs)
    p = np.zeros(SIZE)
    Tolerances().apply(p)
    p[8], p[7], p[26], p[22] = 20.0, 1.0, 1.2, math.inf  # M, l, max_leg_angle, torque_limit
    p[37], p[39] = 1.0, 20_000  # fail_on_backward, max_integration_steps
    traj = np.empty((400, 5))
    res = np.zeros(dop853.RES_SIZE)
    traj[0] = (0.0, 0.0, 0.0, 1.0, 0.0)
    y0 = np.array([0.0, 0.0, 1.0, 0.0])
    status, n = dop853.integrate(p, 0.0, y0, 10.0, 1e-3, 0, True, True, traj, 1, res)
    assert status == dop853.STOPPED and int(res[dop853.RES_KIND]) == 2  # BACKWARD
    assert 1.0 <= res[dop853.RES_T] < 1.1
    assert res[dop853.RES_T] == traj[n - 1, 0]
    assert res[dop853.RES_Y + 2] <= 0.0 < traj[n - 2, 3]


# --- event location on a closed-form motion ------------------------------------------------------
# theta1 = -0.3 + 0.5 t (uniform), theta2 = 0.3 - 0.5 sin(10 t) (harmonic): the guard
# g = theta1 + theta2 = 0.5 t - 0.5 sin(10 t) starts at 0 going down, crosses upward at t ~ 0.27
# with theta1 < 0 (swing foot behind: must be ignored), comes back down, and crosses upward again
# at t ~ 0.86 with theta1 > 0: the heel strike.
def _synthetic(a: float, b: float, c: float, d: float) -> Deriv:
    # power channels: ankle 1 (integrates to the elapsed time), hip 0, and "virtual" theta2'
    # (integrates to theta2(t) - theta2(0), a signed channel through a sign change)
    return (c, d, 0.0, -100.0 * (b - 0.3), 1.0, 0.0, d)


def _g_exact(t: float) -> float:
    return 0.5 * t - 0.5 * math.sin(10.0 * t)


def _state_exact(t: float) -> State4:
    return (-0.3 + 0.5 * t, 0.3 - 0.5 * math.sin(10 * t), 0.5, -5.0 * math.cos(10 * t))


@interpreted
def test_method_event_is_upward_armed_crossing_of_closed_form_motion(monkeypatch: pytest.MonkeyPatch) -> None:
    # Exact crossings by bisection of the closed form. The located time must match to 1e-10 s
    # (the local error tolerance is 1e-11; the brief asks for 1e-9 s).
    first = bisect(_g_exact, 0.1, 0.314)  # upward, theta1 < 0: not armed
    down = bisect(lambda t: -_g_exact(t), 0.32, 0.7)  # downward: never an event
    strike = bisect(_g_exact, 0.75, 0.95)
    assert _state_exact(first)[0] < 0.0 < _state_exact(strike)[0]
    assert first < down < strike
    for max_step in (0.05, 0.003, 1.0):
        res = _integrate(
            monkeypatch, _synthetic, _state_exact(0.0), 2.0, "armed", tol=Tolerances(max_step=max_step)
        )
        assert res.event
        assert res.t == pytest.approx(strike, abs=1e-10)
        assert res.y[0] + res.y[1] == pytest.approx(0.0, abs=1e-12)
        assert res.y == pytest.approx(_state_exact(res.t), abs=1e-9)
        # the quadrature stops at the event too, not at the end of the step that crossed
        assert res.quad[0] == pytest.approx(strike, abs=1e-10)
        assert res.quad[1] == pytest.approx(strike, abs=1e-10)
        assert res.quad[2] == pytest.approx(_state_exact(strike)[1] - 0.3, abs=1e-9)
    # without the armed rule, the first upward crossing is taken
    res = _integrate(monkeypatch, _synthetic, _state_exact(0.0), 2.0, "unarmed")
    assert res.t == pytest.approx(first, abs=1e-10)
    # event location without the rate (pure bisection) is just as exact
    res = _integrate(monkeypatch, _synthetic, _state_exact(0.0), 2.0, "armed", use_rate=False)
    assert res.t == pytest.approx(strike, abs=1e-10)


@interpreted
def test_method_event_not_triggered_at_start_on_the_guard(monkeypatch: pytest.MonkeyPatch) -> None:
    # A step starts exactly on the guard (theta1 + theta2 = 0 just after the previous strike),
    # and may even start with the guard increasing: no event at t = 0, only the real strike.
    def climbing(a: float, b: float, c: float, d: float) -> Deriv:
        return (c, d, 0.0, 0.0, 0.0, 0.0, 0.0)

    # theta1 = -0.2 + t, theta2 = 0.2 + 0.5 t: g = 1.5 t rises from 0 at once and never comes
    # back from below zero, so there is no heel strike even once theta1 > 0 (t > 0.2).
    res = _integrate(monkeypatch, climbing, (-0.2, 0.2, 1.0, 0.5), 1.0, "armed")
    assert not res.event
    # the same with the swing foot already ahead (a state on the guard with theta1 > 0): the
    # guard is already at 0, so there is no crossing from below, hence no zero-length step
    res = _integrate(monkeypatch, climbing, (0.2, -0.2, 1.0, 0.5), 1.0, "armed")
    assert not res.event and res.t == 1.0
    res = _integrate(monkeypatch, _synthetic, _state_exact(0.0), 0.5, "armed")
    assert not res.event and res.t == 0.5


def test_event_functions_of_the_engine() -> None:
    # theta1 + theta2 is zero where the swing foot's lowest point, (l - R)(cos theta1 - cos theta2),
    # touches the ground with theta1 = -theta2; armed only with the swing foot ahead (theta1 > 0).
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    p = engine_params(model, make_law("passive", model).torque_flagged)
    armed, down, up, mid = (
        dop853.EVENT_ARMED,
        dop853.EVENT_STEP_DOWN,
        dop853.EVENT_STEP_UP,
        dop853.EVENT_MIDSTANCE,
    )
    assert dop853.event_value(p, armed, 0.3, -0.3) == 0.0
    assert dop853.event_value(p, armed, 0.2, -0.3) == pytest.approx(-0.1)
    assert dop853.event_rate(p, armed, 0.0, 0.0, 1.0, 2.5) == 3.5
    assert dop853.event_armed(armed, 0.1, -0.1) and not dop853.event_armed(armed, -0.1, 0.1)
    assert model.swing_foot_height(0.3, -0.3) == pytest.approx(0.0, abs=1e-15)
    assert model.swing_foot_height(0.3, -0.2) < 0.0  # past the guard (g > 0): below ground
    assert model.swing_foot_height(0.3, -0.35) > 0.0  # before it (g < 0): above ground
    assert (
        dop853.event_value(p, mid, 0.05, 0.3) == 0.05 and dop853.event_rate(p, mid, 0.0, 0.0, 0.7, 9.0) == 0.7
    )
    # a step down h: the event is the swing sole reaching the ground h below, -(height + h)
    for h, mode in ((0.02, down), (-0.02, up)):
        p[GROUND_STEP] = h
        for t1, t2 in ((0.3, -0.3), (0.25, -0.32), (0.3, -0.2)):
            assert dop853.event_value(p, mode, t1, t2) == pytest.approx(
                -(model.swing_foot_height(t1, t2) + h), abs=1e-15
            )
            # the rate: d/dt along (t1', t2') = (0.9, 1.7), by a central difference
            e = 1e-6
            fd = (
                dop853.event_value(p, mode, t1 + 0.9 * e, t2 + 1.7 * e)
                - dop853.event_value(p, mode, t1 - 0.9 * e, t2 - 1.7 * e)
            ) / (2 * e)
            assert dop853.event_rate(p, mode, t1, t2, 0.9, 1.7) == pytest.approx(fd, abs=1e-8)
    # a step up is armed with the stance leg past upright and the swing foot ahead of it
    assert dop853.event_armed(up, 0.1, -0.2) and not dop853.event_armed(up, -0.01, -0.2)
    assert not dop853.event_armed(up, 0.1, 0.2) and dop853.event_armed(down, -0.3, 0.3)


# --- the walker ---------------------------------------------------------------------------------
def _step(model: WalkerModel, law_name: str, start: WalkerState, tol: Tolerances | None) -> StepRecord:
    law = make_law(law_name, model, phi=0.01)
    out = simulate_step(model, law.torque_flagged, start, tolerances=tol)
    assert isinstance(out, StepRecord), out
    return out


@pytest.mark.parametrize(
    ("params", "law", "start"),
    [
        (WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5), "uvpdw", UVPDW_START),
        (WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525), "passive", PASSIVE_START),
        (WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), "uvpdw", UVPDW_START),
    ],
    ids=["uvpdw-semicircular", "passive-slope", "uvpdw-virtual-flat"],
)
def test_heel_strike_time_accurate_to_1e9(params: WalkerParameters, law: str, start: WalkerState) -> None:
    # Default tolerances (1e-11) vs rtol = atol = 1e-13: the heel-strike time agrees to 1e-9 s (the
    # brief's requirement), the pre-impact state to 1e-8. The strike is where theta1 + theta2 = 0
    # (|g| < 1e-12) with theta1 > 0, a full step after the start (which is on the guard too).
    model = WalkerModel(params)
    ref = _step(model, law, start, Tolerances(rtol=1e-13, atol=1e-13))
    got = _step(model, law, start, None)
    assert got.period == pytest.approx(ref.period, abs=1e-9)
    assert tuple(got.end) == pytest.approx(tuple(ref.end), abs=1e-8)
    assert got.end.theta1 + got.end.theta2 == pytest.approx(0.0, abs=1e-12)
    assert got.end.theta1 > 0.1
    assert got.period > 0.5
    # a coarse max_step must not change where the event is found
    coarse = _step(model, law, start, Tolerances(max_step=1.0))
    assert coarse.period == pytest.approx(ref.period, abs=1e-9)
