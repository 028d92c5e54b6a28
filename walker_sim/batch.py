"""simulate_batch: many starts (a basin) or parameter sets (a sweep) for N heel strikes at once.

One compiled call walks every row (walker_sim.engine.batch), in parallel over the cores unless
``parallel=False``; the results are identical either way and row by row equal to
:func:`walker_sim.hybrid.simulate` from the same start. A row whose integration fails raises an
IntegrationError naming the row, or, with ``record_errors=True``, is a row of its own outcome
("error", with the reason), so that one such cell does not end a basin.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine import batch as _b
from walker_sim.engine.layout import RISER, STALLED
from walker_sim.errors import WalkerSimError
from walker_sim.hybrid import _KINDS, FailureKind, SimulationLimits, fall_reason
from walker_sim.integration_errors import FAILURES, integration_error, is_integration_failure, section_text
from walker_sim.model import WalkerModel

OUTCOMES = {_b.CONVERGED: "converged", _b.UNDECIDED: "undecided", _b.FELL: "fell"}
ERROR = "error"  # the outcome name of a row whose integration failed (record_errors=True)


class BatchError(WalkerSimError, ValueError):
    """Malformed batch input: the message names the array and the shape expected."""


@dataclass(frozen=True)
class BatchResult:
    """Per row: outcome (converged / undecided / fell, or error: its integration failed),
    heel strikes completed, the failure (code, kind) of a row that fell, the final state
    (post-impact, or where it failed), and the rows' engine arrays (to explain an error)."""

    outcome: NDArray[np.int64]
    steps: NDArray[np.int64]
    codes: NDArray[np.int64]
    final: NDArray[np.float64]
    params: NDArray[np.float64] | None = None

    def is_error(self, i: int) -> bool:
        return self.outcome[i] == _b.FELL and is_integration_failure(int(self.codes[i]))

    def outcome_name(self, i: int) -> str:
        return ERROR if self.is_error(i) else OUTCOMES[int(self.outcome[i])]

    def error_text(self, i: int) -> str:
        """Why row i's integration failed and what to try ("" if it did not)."""
        if not self.is_error(i) or self.params is None:
            return ""
        p = self.params[i] if self.params.shape[0] > 1 else self.params[0]
        step = int(self.steps[i]) + 1
        err = integration_error(int(self.codes[i]), p, None, self.final[i].tolist(), f"in step {step}", step)
        return str(err)

    def failure_kind(self, i: int) -> FailureKind | None:
        code = int(self.codes[i])
        return _KINDS.get(code) if self.outcome[i] == _b.FELL else None

    def reason(self, i: int, model: WalkerModel, limits: SimulationLimits | None = None) -> str:
        """The failure's "kind: message", as walker_sim.hybrid.Failure names it; "" if it did not fall;
        for an error row, why its integration failed (:meth:`error_text`)."""
        if self.is_error(i):
            return self.error_text(i)
        kind = self.failure_kind(i)
        if kind is None:
            return ""
        lim = limits or SimulationLimits()
        code = int(self.codes[i])
        theta1 = float(self.final[i, 0])
        if code == STALLED:
            message = (
                f"the integration stalled ({lim.max_integration_steps} steps: "
                "torques chattering at their limit)"
            )
        elif code == RISER:
            message = "the swing foot hit the riser of a step up (it did not clear it)"
        elif kind is FailureKind.FALL:
            message = fall_reason(model, theta1, lim.fall_height, lim.max_leg_angle) or "fell"
        elif kind is FailureKind.SINGULARITY:
            message = "the control law hit its torque limit (singularity)"
        elif kind is FailureKind.BACKWARD:
            message = "the stance leg rotates backwards (theta1' <= 0)"
        elif kind is FailureKind.NO_HEEL_STRIKE:
            message = f"no heel strike within {lim.max_step_time:g} s"
        else:
            message = "the trailing foot does not leave the ground"
        return f"{kind.value}: {message}"


def _rows(name: str, a: NDArray[np.float64], width: int, n: int | None) -> NDArray[np.float64]:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] != width or (n is not None and arr.shape[0] not in (1, n)):
        want = f"(N, {width})" if n is None else f"(1, {width}) or ({n}, {width})"
        raise BatchError(f"{name} has shape {np.shape(a)}: expected {want}")
    if not np.all(np.isfinite(arr)):
        raise BatchError(f"{name} holds NaN or inf: expected finite numbers")
    return arr


def simulate_batch(
    params: NDArray[np.float64],
    starts: NDArray[np.float64] | Sequence[Sequence[float]],
    steps: int,
    fixed_points: NDArray[np.float64] | Sequence[float] | None = None,
    tol: float = 0.0,
    parallel: bool = True,
    record_errors: bool = False,
) -> BatchResult:
    """Walk every start for up to ``steps`` heel strikes.

    ``params``: engine parameter arrays (:func:`walker_sim.hybrid.engine_params`), one for all rows
    (shape (SIZE,) or (1, SIZE)) or one per row. ``starts``: post-impact states (N, 4).
    ``fixed_points``: (theta1, theta1', theta2') per row or one for all; a row converges when its
    post-impact state comes within ``tol`` (max norm) of it. Raises IntegrationError (a
    FloatingPointError; SingularImpactError, a ZeroDivisionError, for the impact), naming the row,
    where simulate would; with ``record_errors`` such a row is an "error" row instead.
    """
    st = _rows("starts", np.asarray(starts, dtype=np.float64), 4, None)
    n = st.shape[0]
    p = np.ascontiguousarray(params, dtype=np.float64)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[0] not in (1, n):
        raise BatchError(f"params has shape {np.shape(params)}: expected (SIZE,), (1, SIZE) or ({n}, SIZE)")
    fp = _rows("fixed_points", np.zeros(3) if fixed_points is None else np.asarray(fixed_points), 3, n)
    if not (isinstance(steps, int) and steps >= 0):
        raise BatchError(f"steps={steps!r}: expected an integer >= 0")
    if not math.isfinite(tol):
        raise BatchError(f"tol={tol!r}: expected a finite number (<= 0: no convergence test)")
    outcome = np.empty(n, dtype=np.int64)
    done = np.empty(n, dtype=np.int64)
    codes = np.empty(n, dtype=np.int64)
    final = np.empty((n, 4))
    kernel = _b.walk_batch_parallel if parallel else _b.walk_batch
    kernel(p, st, steps, fp, float(tol), outcome, done, codes, final)
    bad = np.nonzero(np.isin(codes, FAILURES))[0]
    if bad.size and not record_errors:
        i = int(bad[0])
        where = f"in step {int(done[i]) + 1} of row {i} (from {section_text(st[i].tolist())})"
        raise integration_error(
            int(codes[i]), p[i] if p.shape[0] > 1 else p[0], None, final[i].tolist(), where
        )
    return BatchResult(outcome, done, codes, final, p)
