"""The engine's source run interpreted (NUMBA_DISABLE_JIT=1), in a child pytest: it gives the
pinned figures, and a failure after a heel strike inside a tick (forced by swapping the impact
kernel, which only the interpreted engine allows) leaves the TickSimulator's state untouched. The
engine's cap of attempted steps per integration (TOO_MANY_STEPS), lowered as only the interpreted
engine allows, fails a walking step as an IntegrationError, a batch row, a basin cell and a
robustness trial as an error, and a sweep value's row says so.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from walker_sim import integration_errors
from walker_sim.batch import simulate_batch
from walker_sim.engine import dop853, walking
from walker_sim.errors import IntegrationError
from walker_sim.hybrid import (
    SIMULATOR_LIMITS,
    StepRecord,
    TickSimulator,
    engine_params,
    simulate,
    simulate_step,
)
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

interpreted = pytest.mark.skipif(
    not numba.config.DISABLE_JIT, reason="runs interpreted (test_runs_interpreted)"
)
PASSIVE_0525 = WalkerState(-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
# the default gait's (UVPDW, R = 0.5 m) fixed point: a step of it attempts about 40 steps
UVPDW_R05 = WalkerState(-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
CAP = 20
CAPPED = f"more than {CAP} integration steps in one integration"


def test_runs_interpreted() -> None:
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
            "reference_",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert out.stdout.splitlines()[-1].startswith("4 passed"), out.stdout[-500:]


@interpreted
def test_reference_step_gives_the_pinned_figures() -> None:
    # One step of UVPDW on R = 0.5 from its pinned fixed point: the period, the post-impact state
    # and the input energy of the pure-Python engine of 2026-12-15, to 1e-12.
    case = json.loads((Path(__file__).parent / "data" / "engine_regression.json").read_text())["cases"][
        "uvpdw_round_phi01"
    ]
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    rec = simulate_step(
        model, make_law("uvpdw", model, phi=0.01).torque_flagged, WalkerState(*case["fixed_point"])
    )
    assert isinstance(rec, StepRecord)
    assert rec.period == pytest.approx(case["cycle"]["period"], abs=1e-12)
    assert tuple(rec.next_start) == pytest.approx(tuple(case["cycle"]["next_start"]), abs=1e-12)
    assert rec.input_energy == pytest.approx(case["cycle"]["input_energy"], abs=1e-12)


@interpreted
def test_reference_tick_keeps_state_when_failing_after_a_strike(monkeypatch: pytest.MonkeyPatch) -> None:
    # The failure happens after a heel strike inside the tick (the reset yields a non-finite state):
    # neither the strike's offset advance nor the step count nor the state may leak out.
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    rec = simulate_step(model, make_law("passive", model).torque_flagged, PASSIVE_0525)
    assert isinstance(rec, StepRecord)
    sim = TickSimulator(model, PASSIVE_0525)
    sim.advance(rec.period - 0.01, (0.0, 0.0))
    before = (sim.state, sim.time, sim.x_offset, sim.steps)
    real = walking.heel_strike

    def broken(p: np.ndarray, t1: float, t2: float, d1: float, d2: float, out: np.ndarray) -> bool:
        ok = real(p, t1, t2, d1, d2, out)
        out[2] = math.nan
        return bool(ok)

    monkeypatch.setattr(walking, "heel_strike", broken)
    with pytest.raises(FloatingPointError):
        sim.advance(0.02, (0.0, 0.0))
    assert (sim.state, sim.time, sim.x_offset, sim.steps) == before
    monkeypatch.setattr(walking, "heel_strike", real)
    res = sim.advance(0.02, (0.0, 0.0))
    assert len(res.heel_strikes) == 1 and sim.steps == 1


def _cap_steps(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every integration gives up after CAP attempted steps: Hairer's NMAX lowered, the watched
    steps' allowance (10 per accepted point of max_integration_steps) off, the message's with it."""
    for module in (dop853, integration_errors):
        monkeypatch.setattr(module, "MAX_ATTEMPTED_STEPS", CAP)
        monkeypatch.setattr(module, "ATTEMPTS_PER_WATCHED_POINT", 0)


@interpreted
def test_reference_a_step_over_the_step_cap_raises_and_is_an_error_cell(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from walker_analysis import basin
    from walker_analysis.model_args import add_model_arguments

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    assert isinstance(simulate_step(model, law, UVPDW_R05), StepRecord)
    _cap_steps(monkeypatch)
    with pytest.raises(IntegrationError) as info:
        simulate_step(model, law, UVPDW_R05)
    assert str(info.value).startswith(f"{CAPPED} at t = ") and " in the step from theta1 -0.3001 rad" in str(
        info.value
    )
    assert 0.0 < info.value.time < 0.5  # where it stopped: the step takes 0.82 s
    with pytest.raises(IntegrationError, match=f"^{CAPPED} at t = .* in step 1 "):
        simulate(model, law, UVPDW_R05, 3)
    # a batch row: raised naming the row, or an "error" row with its reason
    p = engine_params(model, law, SIMULATOR_LIMITS)
    start = (UVPDW_R05.theta1, UVPDW_R05.theta2, UVPDW_R05.dtheta1 + 0.1, UVPDW_R05.dtheta2)
    with pytest.raises(IntegrationError, match=f"^{CAPPED} in step 1 of row 0 "):
        simulate_batch(p, np.array([start]), 3, parallel=False)
    res = simulate_batch(p, np.array([start]), 3, parallel=False, record_errors=True)
    assert res.outcome_name(0) == "error" and res.reason(0, model).startswith(f"{CAPPED} in step 1 (there ")
    # a basin chunk as `walker basin` runs it, and the Python path cell by cell: the fixed point's
    # own cell converges without integrating, the other is an error cell
    parser = argparse.ArgumentParser()
    add_model_arguments(parser)
    fp = (UVPDW_R05.theta1, UVPDW_R05.dtheta1, UVPDW_R05.dtheta2)
    job = basin.BasinJob(vars(parser.parse_args([])), fp, 3, 1e-3)
    cells = [(0, 0, fp), (1, 0, (fp[0], fp[1] + 0.1, fp[2]))]
    (c0, c1) = basin.run_chunk(job, cells)
    assert c0[3:5] == ("converged", 0) and c1[3:5] == (basin.ERROR, 0)
    assert c1[5].startswith(f"{CAPPED} in step 1 (there ")
    assert basin.walk_cell(model, law, cells[1][2], fp, 3, 1e-3) == c1[3:]


@interpreted
def test_reference_sweep_and_robustness_record_a_step_cap_failure(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import csv
    from types import SimpleNamespace

    from walker_analysis import robustness, sweep
    from walker_sim.disturbances import Push

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    _cap_steps(monkeypatch)
    gait = robustness.Gait(model, law, SimpleNamespace(fixed_point=UVPDW_R05))  # type: ignore[arg-type]
    why = robustness.trial(gait, 2, push=Push(1.0))
    assert why is not None and why.startswith(f"{robustness.INTEGRATION_FAILED}: {CAPPED} at t = ")
    assert " in step 0 (there " in why
    code = sweep.main(
        [
            "--param",
            "phi",
            "--values",
            "0.01:0.01:0.01",
            "--jobs",
            "1",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 1
    with open(tmp_path / "sweep_phi.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["converged"] == "False" and f"the integration failed: {CAPPED} at t = " in row["reason"]
