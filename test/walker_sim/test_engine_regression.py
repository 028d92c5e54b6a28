"""The engine against its own figures of 2026-12-15 (data/engine_regression.json, written by
data/make_engine_regression.py with the pure-Python engine before the compiled one replaced it).

Tolerances: fixed points 1e-10 (max norm over the state), periods, step lengths and heel-strike
times 1e-9 (s, m), per-step energies (input energy, input work, virtual ankle work, impact loss)
1e-9 J, specific resistance 1e-9, states of the 20-step run 1e-9, Floquet multipliers 1e-5 (they
come from a central finite difference of step 1e-6, which amplifies the integrator's 1e-11 local
error by 1e6).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from walker_sim.hybrid import StepRecord, simulate
from walker_sim.laws import make_law
from walker_sim.limit_cycle import find_limit_cycle
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

DATA = json.loads((Path(__file__).parent / "data" / "engine_regression.json").read_text())
CASES = DATA["cases"]

FIXED_POINT_TOL = 1e-10
TIME_TOL = 1e-9
LENGTH_TOL = 1e-9
ENERGY_TOL = 1e-9
STATE_TOL = 1e-9
MULTIPLIER_TOL = 1e-5


def _model_law(case: dict[str, Any]) -> tuple[WalkerModel, Any]:
    params = dict(case["params"])
    params["feet"] = Feet.parse(params["feet"])
    model = WalkerModel(WalkerParameters(**params))
    return model, make_law(case["controller"], model, phi=case["phi"], mu=case["mu"])


def _check_step(model: WalkerModel, rec: StepRecord, want: dict[str, Any]) -> None:
    assert rec.t_start == pytest.approx(want["t_start"], abs=TIME_TOL)
    assert rec.t_start + rec.period == pytest.approx(want["t_heel_strike"], abs=TIME_TOL)
    assert rec.period == pytest.approx(want["period"], abs=TIME_TOL)
    assert rec.step_length == pytest.approx(want["step_length"], abs=LENGTH_TOL)
    assert rec.x_offset == pytest.approx(want["x_offset"], abs=LENGTH_TOL)
    for key in ("input_energy", "input_work", "virtual_ankle_work", "impact_loss"):
        assert getattr(rec, key) == pytest.approx(want[key], abs=ENERGY_TOL), key
    sr = rec.specific_resistance(model.M, model.g)
    if math.isnan(want["specific_resistance"]):
        assert math.isnan(sr)
    else:
        assert sr == pytest.approx(want["specific_resistance"], abs=ENERGY_TOL)
    assert rec.saturated == want["saturated"]
    assert max(abs(a - b) for a, b in zip(rec.end, want["end"], strict=True)) < STATE_TOL
    assert max(abs(a - b) for a, b in zip(rec.next_start, want["next_start"], strict=True)) < STATE_TOL


@pytest.mark.parametrize("name", sorted(CASES))
def test_limit_cycle_matches_the_pinned_engine(name: str) -> None:
    case = CASES[name]
    model, law = _model_law(case)
    cycle = find_limit_cycle(model, law.torque_flagged)
    assert cycle.converged and cycle.fixed_point is not None and cycle.step is not None
    err = max(abs(a - b) for a, b in zip(cycle.fixed_point, case["fixed_point"], strict=True))
    assert err < FIXED_POINT_TOL, err
    _check_step(model, cycle.step, case["cycle"])
    assert cycle.step.speed == pytest.approx(case["speed"], abs=LENGTH_TOL)
    got = sorted(cycle.multipliers, key=lambda m: (-abs(m), m.imag))
    want = sorted((complex(*m) for m in case["multipliers"]), key=lambda m: (-abs(m), m.imag))
    assert len(got) == len(want) == 3
    for g, w in zip(got, want, strict=True):
        assert abs(abs(g) - abs(w)) < MULTIPLIER_TOL, (got, want)


@pytest.mark.parametrize("name", sorted(CASES))
def test_perturbed_run_matches_the_pinned_engine(name: str) -> None:
    case = CASES[name]
    model, law = _model_law(case)
    records, failure = simulate(model, law.torque_flagged, WalkerState(*case["run_start"]), DATA["steps"])
    want_failure = case["run_failure"]
    if want_failure is None:
        assert failure is None
    else:
        assert failure is not None and failure.kind.value == want_failure[0]
        assert failure.time == pytest.approx(want_failure[1], abs=TIME_TOL)
    assert len(records) == len(case["run"])
    for rec, want in zip(records, case["run"], strict=True):
        _check_step(model, rec, want)
