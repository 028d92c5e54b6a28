"""simulate_batch (walker_sim.batch): the compiled batch equals the step-by-step engine row by row,
in parallel as on one core, for starts (a basin) and for parameter sets (a sweep)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from walker_analysis.basin import walk_cell
from walker_sim.batch import BatchError, simulate_batch
from walker_sim.hybrid import SIMULATOR_LIMITS, engine_params, simulate
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState

FP = (-0.3001310130093143, 1.1185826004828414, 0.8408012079056443)  # UVPDW, R = 0.5, phi = 0.01


def test_basin_rows_equal_walk_cell_and_parallel_equals_serial() -> None:
    # A 5 x 5 grid around the fixed point, wide enough for all three outcomes: outcome, steps and
    # reason equal walk_cell's (simulate_step per cell); final states equal bit for bit between
    # the parallel and the serial kernel.
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    cells = [
        (t1, FP[1], w2) for t1, w2 in itertools.product(np.linspace(-0.5, -0.1, 5), np.linspace(-1.0, 2.5, 5))
    ]
    cells.append(FP)
    starts = np.array([(z[0], -z[0], z[1], z[2]) for z in cells])
    p = engine_params(model, law, SIMULATOR_LIMITS)  # as walker basin (and walk_cell) use them
    par = simulate_batch(p, starts, 12, FP, 1e-3, parallel=True)
    ser = simulate_batch(p, starts, 12, FP, 1e-3, parallel=False)
    assert np.array_equal(par.outcome, ser.outcome) and np.array_equal(par.steps, ser.steps)
    assert np.array_equal(par.final, ser.final) and np.array_equal(par.codes, ser.codes)
    seen = set()
    for i, z in enumerate(cells):
        outcome, steps, reason = walk_cell(model, law, z, FP, 12, 1e-3)
        assert (par.outcome_name(i), int(par.steps[i]), par.reason(i, model, SIMULATOR_LIMITS)) == (
            outcome,
            steps,
            reason,
        )
        seen.add(outcome)
    assert seen == {"converged", "fell", "undecided"}


def test_parameter_rows_equal_simulate() -> None:
    # One row per parameter set (phi = 0.01, 0.02 on R = 0.5): each row's final state after 8 heel
    # strikes is simulate()'s, bit for bit.
    model = WalkerModel(WalkerParameters())
    laws = [make_law("uvpdw", model, phi=phi) for phi in (0.01, 0.02)]
    params = np.array([engine_params(model, law.torque_flagged) for law in laws])
    start = WalkerState(FP[0], -FP[0], FP[1], FP[2])
    res = simulate_batch(params, [tuple(start)] * 2, 8)
    for i, law in enumerate(laws):
        recs, fail = simulate(model, law.torque_flagged, start, 8)
        assert fail is None and res.outcome_name(i) == "undecided" and int(res.steps[i]) == 8
        assert tuple(res.final[i].tolist()) == tuple(recs[-1].next_start)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"starts": np.zeros((3, 3))}, "starts has shape"),
        ({"starts": np.full((2, 4), np.nan)}, "starts holds NaN"),
        ({"fixed_points": np.zeros((2, 3))}, "fixed_points has shape"),
        ({"steps": -1}, "steps=-1"),
        ({"tol": float("nan")}, "tol=nan"),
    ],
)
def test_bad_input_names_the_array(kwargs: dict[str, object], match: str) -> None:
    model = WalkerModel(WalkerParameters())
    args: dict[str, object] = {
        "params": engine_params(model, make_law("passive", model).torque_flagged),
        "starts": np.zeros((3, 4)),
        "steps": 2,
    }
    args.update(kwargs)
    with pytest.raises(BatchError, match=match):
        simulate_batch(**args)  # type: ignore[arg-type]
