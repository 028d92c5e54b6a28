"""The engine's source run interpreted (NUMBA_DISABLE_JIT=1), in a child pytest: it gives the
pinned figures, and a failure after a heel strike inside a tick (forced by swapping the impact
kernel, which only the interpreted engine allows) leaves the TickSimulator's state untouched.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from walker_sim.engine import walking
from walker_sim.hybrid import StepRecord, TickSimulator, simulate_step
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

interpreted = pytest.mark.skipif(
    not numba.config.DISABLE_JIT, reason="runs interpreted (test_runs_interpreted)"
)
PASSIVE_0525 = WalkerState(-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)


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
    assert out.stdout.splitlines()[-1].startswith("2 passed"), out.stdout[-500:]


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
