"""Batches: many initial states or parameter sets walked for N heel strikes in compiled loops.

walk_batch_parallel spreads the rows over the cores (numba prange); walk_batch is the same loop on
one core (for a process that already shares the cores with others, e.g. a pool worker). Each row
walks from its post-impact start, as walker_sim.hybrid.simulate does (t accumulates, x_offset 0),
and stops early once its post-impact state is within ``tol`` (max norm over theta1, theta1',
theta2') of its fixed point (tol <= 0: never), or when a step fails.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine.layout import OK, Array, kernel, parallel_kernel, prange
from walker_sim.engine.walking import S_END, S_NEXT, S_PERIOD, STEP_SIZE, step

IntArray = NDArray[np.int64]

CONVERGED = 0
UNDECIDED = 1  # walked all N heel strikes without converging (or without a convergence test)
FELL = 2  # a step failed: codes[] holds its failure code (walker_sim.engine.layout)


@kernel
def _deviation(s0: float, s1: float, s2: float, fp: Array) -> float:
    d: float = max(abs(s0 - fp[0]), abs(s1 - fp[1]), abs(s2 - fp[2]))
    return d


@kernel
def walk_one(
    p: Array, start: Array, n_steps: int, fp: Array, tol: float, final: Array, out: Array
) -> tuple[int, int, int]:
    """(outcome, heel strikes completed, failure code) of one row; ``final`` gets the last state
    (the post-impact state reached, or where the failing step stopped)."""
    for i in range(4):
        final[i] = start[i]
    if tol > 0.0 and _deviation(start[0], start[2], start[3], fp) < tol:
        return CONVERGED, 0, OK
    no_traj = np.empty((0, 5))
    state = start.copy()
    t = 0.0
    for k in range(n_steps):
        code, _ = step(p, state, t, 0.0, no_traj, out)
        if code != OK:
            for i in range(4):
                final[i] = out[S_END + i]
            return FELL, k, code
        for i in range(4):
            state[i] = out[S_NEXT + i]
            final[i] = state[i]
        t = t + out[S_PERIOD]
        if tol > 0.0 and _deviation(state[0], state[2], state[3], fp) < tol:
            return CONVERGED, k + 1, OK
    return UNDECIDED, n_steps, OK


@kernel
def walk_batch(
    params: Array,
    starts: Array,
    n_steps: int,
    fixed_points: Array,
    tol: float,
    outcome: IntArray,
    steps: IntArray,
    codes: IntArray,
    final: Array,
) -> None:
    """Row i walks with params[i] (or params[0] if there is one row) from starts[i]; see walk_one."""
    n = starts.shape[0]
    out = np.empty(STEP_SIZE)
    for i in range(n):
        p = params[i] if params.shape[0] > 1 else params[0]
        fp = fixed_points[i] if fixed_points.shape[0] > 1 else fixed_points[0]
        o, k, c = walk_one(p, starts[i], n_steps, fp, tol, final[i], out)
        outcome[i], steps[i], codes[i] = o, k, c


@parallel_kernel
def walk_batch_parallel(
    params: Array,
    starts: Array,
    n_steps: int,
    fixed_points: Array,
    tol: float,
    outcome: IntArray,
    steps: IntArray,
    codes: IntArray,
    final: Array,
) -> None:
    """walk_batch over all cores (numba.prange); identical results, row by row."""
    n = starts.shape[0]
    for i in prange(n):
        out = np.empty(STEP_SIZE)
        p = params[i] if params.shape[0] > 1 else params[0]
        fp = fixed_points[i] if fixed_points.shape[0] > 1 else fixed_points[0]
        o, k, c = walk_one(p, starts[i], n_steps, fp, tol, final[i], out)
        outcome[i], steps[i], codes[i] = o, k, c
