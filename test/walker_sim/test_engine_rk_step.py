"""The DOP853 step and its error control (walker_sim/engine/rk_step.py, dop853.integrate).

* The unrolled stage sums are what walker_sim.engine.rk_codegen writes from the tableau, and give
  the loops over the tableau (the code they replaced, kept here as the reference) bit for bit.
* The error control is Hairer's: a fresh integration starts from its initial-step estimate, and a
  walking step of the passive gait needs fewer trial steps than under the plain controller it
  replaced (25 trial steps, 4 of them rejected, from a fixed first step of 1e-3 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from walker_sim.engine import rk_codegen, rk_step
from walker_sim.engine.layout import MAX_STEP, RTOL
from walker_sim.hybrid import SIMULATOR_LIMITS, engine_params
from walker_sim.integrator import integrate
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

PASSIVE = (-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
UVPDW = (-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)


def _params(feet: str, radius: float, slope: float, law: str) -> NDArray[np.float64]:
    model = WalkerModel(WalkerParameters(feet=Feet.parse(feet), radius=radius, slope=slope))
    return engine_params(model, make_law(law, model, phi=0.01).torque_flagged, SIMULATOR_LIMITS)


def _loop_step(p: NDArray[np.float64], y: NDArray[np.float64], k: NDArray[np.float64], h: float,
               ks: NDArray[np.float64]) -> tuple[float, ...]:  # fmt: skip
    """The step as it was written before rk_codegen: sums over the tableau's arrays."""
    ks[0, :] = k
    for s in range(1, rk_step.N_STAGES):
        acc = [0.0, 0.0, 0.0, 0.0]
        for j in range(s):
            a = rk_step.TAB_A[s, j]
            if a != 0.0:
                for i in range(4):
                    acc[i] += a * ks[j, i]
        ks[s, :] = rk_step.stance_rhs(p, *(float(y[i] + h * acc[i]) for i in range(4)))
    acc = [0.0] * 7
    for j in range(rk_step.N_STAGES):
        b = rk_step.TAB_B[j]
        if b != 0.0:
            for c in range(7):
                acc[c] += b * ks[j, c]
    new = [float(y[i] + h * acc[i]) for i in range(4)]
    ks[rk_step.N_STAGES, :] = rk_step.stance_rhs(p, *new)
    return (*new, h * acc[4], h * acc[5], h * acc[6])


def _loop_norm(ks: NDArray[np.float64], y: NDArray[np.float64], y_new: NDArray[np.float64], h: float,
               rtol: float, atol: float) -> float:  # fmt: skip
    e5n = e3n = 0.0
    for i in range(4):
        scale = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        e5 = e3 = 0.0
        for j in range(rk_step.N_ROWS):
            e5 += rk_step.TAB_E5[j] * ks[j, i]
            e3 += rk_step.TAB_E3[j] * ks[j, i]
        e5n += (e5 / scale) ** 2
        e3n += (e3 / scale) ** 2
    return 0.0 if e5n == 0.0 and e3n == 0.0 else abs(h) * e5n / math.sqrt((e5n + 0.01 * e3n) * 4.0)


def test_generated_region_is_current() -> None:
    text = rk_codegen.TARGET.read_text()
    assert rk_codegen.render(text) == text, "run: python -m walker_sim.engine.rk_codegen"
    assert rk_codegen.main(["--check"]) == 0


def test_render_needs_the_markers() -> None:
    with pytest.raises(ValueError, match="markers"):
        rk_codegen.render("def dop853_step(): pass\n")


@pytest.mark.parametrize(
    ("case", "h"),
    [(("flat", 0.0, 0.0525, "passive", PASSIVE), 0.03), (("semicircular", 0.5, 0.0, "uvpdw", UVPDW), 0.011)],
)
def test_unrolled_step_equals_the_loops(
    case: tuple[str, float, float, str, tuple[float, ...]], h: float
) -> None:
    feet, radius, slope, law, start = case
    p = _params(feet, radius, slope, law)
    y = np.array(start)
    k = np.array(rk_step.stance_rhs(p, *start))
    ks_ref, ks = np.zeros((rk_step.N_ROWS, 7)), np.zeros((rk_step.N_ROWS, 7))
    for _ in range(5):  # along a short trajectory, so the stages are not all at one state
        want = _loop_step(p, y, k, h, ks_ref)
        got = rk_step.dop853_step(p, y[0], y[1], y[2], y[3], k, h, ks, True)
        assert got == want  # bit for bit: the same sums in the same order
        assert np.array_equal(ks, ks_ref)
        y_new = np.array(got[:4])
        assert rk_step.error_norm(ks, y, y_new, h, 1e-11, 1e-11) == _loop_norm(
            ks_ref, y, y_new, h, 1e-11, 1e-11
        )
        y, k = y_new, ks[rk_step.N_STAGES].copy()
    no_quad = rk_step.dop853_step(p, y[0], y[1], y[2], y[3], k, h, ks, False)
    assert no_quad[4:] == (0.0, 0.0, 0.0)


def test_initial_step_estimate() -> None:
    p = _params("flat", 0.0, 0.0525, "passive")
    y = np.array(PASSIVE)
    k = np.array(rk_step.stance_rhs(p, *PASSIVE))
    h = rk_step.initial_step(p, y, k, p[RTOL], p[RTOL], p[MAX_STEP])
    # between the old fixed guess and the largest step allowed; the tolerance sets it
    assert 1e-3 < h <= p[MAX_STEP]
    loose = rk_step.initial_step(p, y, k, 1e-6, 1e-6, p[MAX_STEP])
    assert loose >= h
    # h_guess 0 (the default) starts from this estimate
    auto = integrate(p, 0.0, PASSIVE, 0.2, event=None)
    given = integrate(p, 0.0, PASSIVE, 0.2, event=None, h_guess=h)
    assert (auto.t, auto.y, auto.steps) == (given.t, given.y, given.steps)


def test_passive_step_needs_fewer_trial_steps() -> None:
    p = _params("flat", 0.0, 0.0525, "passive")
    res = integrate(p, 0.0, PASSIVE, 2.0, event="armed")
    assert res.event
    # the old controller: 21 accepted + 4 rejected from h = 1e-3 s
    assert res.steps + res.rejected <= 23
    assert res.rejected <= 2
    fixed_start = integrate(p, 0.0, PASSIVE, 2.0, event="armed", h_guess=1e-3)
    assert fixed_start.steps + fixed_start.rejected <= 23
    assert abs(fixed_start.t - res.t) < 1e-9  # the same heel strike from either first step
