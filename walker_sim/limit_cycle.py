"""Period-1 limit cycles as fixed points of the heel-strike Poincare map, and their stability.

The Poincare section is "just after heel strike", where theta2 = -theta1; a point on it is
z = [theta1, theta1', theta2'] (the full state is [z0, -z0, z1, z2]). The fixed point of
P(z) - z = 0 is found by Newton's method with a finite-difference Jacobian, so unstable cycles are
found too; the Floquet multipliers are the eigenvalues of DP at the fixed point, and the cycle is
stable when all of them lie inside the unit circle. A trial step whose integration fails raises
its IntegrationError, naming the search and the trial's start.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from itertools import product

import numpy as np
from numpy.typing import NDArray

from walker_sim.errors import IntegrationError
from walker_sim.hybrid import Failure, FailureKind, SimulationLimits, StepRecord, simulate_step
from walker_sim.integration_errors import section_text
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState

TorqueFlagged = Callable[[float, float, float, float], tuple[float, float, bool]]
Section = tuple[float, float, float]
Vector = Sequence[float] | NDArray[np.float64]

RESIDUAL_TOLERANCE = 1e-9
_FD_STEP = 1e-6


def to_state(z: Vector) -> WalkerState:
    return WalkerState(float(z[0]), -float(z[0]), float(z[1]), float(z[2]))


def to_section(state: WalkerState) -> Section:
    return (state.theta1, state.dtheta1, state.dtheta2)


@dataclass
class LimitCycle:
    """The result of a limit-cycle search; ``reason`` says why there is none when not converged."""

    converged: bool
    fixed_point: WalkerState | None
    step: StepRecord | None
    multipliers: list[complex] = field(default_factory=list)
    residual: float = math.inf
    iterations: int = 0
    reason: str | None = None

    @property
    def stable(self) -> bool:
        return self.converged and bool(self.multipliers) and max(abs(m) for m in self.multipliers) < 1.0

    @property
    def max_multiplier(self) -> float:
        return max((abs(m) for m in self.multipliers), default=math.nan)


class PoincareMap:
    """P: section -> section, one step of the hybrid system under a feedback law."""

    def __init__(
        self, model: WalkerModel, law: TorqueFlagged, limits: SimulationLimits | None = None
    ) -> None:
        self.model = model
        self.law = law
        self.limits = limits or SimulationLimits()

    def step(self, z: Vector) -> StepRecord | Failure:
        if not (-1.2 < z[0] < 0.0):
            st = to_state(z)
            return Failure(FailureKind.FALL, 0.0, st, f"theta1(0+)={z[0]:.4g} rad is not a post-impact angle")
        try:
            return simulate_step(self.model, self.law, to_state(z), limits=self.limits)
        except IntegrationError as exc:  # say that it was a trial walk of the search, and whence
            where = f"in a trial step of the limit-cycle search from {section_text(to_state(z))}"
            raise exc.located(where) from None

    def __call__(self, z: Vector) -> NDArray[np.float64] | Failure:
        out = self.step(z)
        if isinstance(out, Failure):
            return out
        return np.array(to_section(out.next_start))

    def jacobian(self, z: NDArray[np.float64]) -> NDArray[np.float64] | Failure:
        cols = []
        for i in range(3):
            dz = np.zeros(3)
            dz[i] = _FD_STEP * max(1.0, abs(z[i]))
            plus, minus = self(z + dz), self(z - dz)
            if isinstance(plus, Failure):
                return plus
            if isinstance(minus, Failure):
                return minus
            cols.append((plus - minus) / (2.0 * dz[i]))
        return np.column_stack(cols)


def initial_guesses() -> list[Section]:
    """A coarse grid over post-impact states [theta1(0+), theta1'(0+), theta2'(0+)] of walking gaits."""
    return [
        (-a, w1, w2)
        for a, w1, w2 in product((0.14, 0.2, 0.26, 0.32), (0.7, 1.0, 1.3, 1.7), (-0.4, 0.2, 0.6, 1.0))
    ]


@dataclass
class _Candidates:
    ranked: list[Section]
    failures: dict[str, int]
    tried: int


def _rank_guesses(pmap: PoincareMap, iterations: int = 3) -> _Candidates:
    """Iterate the map a few times from each grid point (a stable cycle pulls its neighbourhood
    in) and rank the survivors by their residual |P(z) - z|; count why the others failed."""
    scored: list[tuple[float, Section]] = []
    failures: dict[str, int] = {}
    grid = initial_guesses()
    for z0 in grid:
        z = np.array(z0)
        out: NDArray[np.float64] | Failure = z
        for _ in range(iterations):
            out = pmap(z)
            if isinstance(out, Failure):
                break
            z = out
        if isinstance(out, Failure):
            failures[out.message] = failures.get(out.message, 0) + 1
            continue
        nxt = pmap(z)
        if isinstance(nxt, Failure):
            failures[nxt.message] = failures.get(nxt.message, 0) + 1
            continue
        scored.append((float(np.max(np.abs(nxt - z))), (float(z[0]), float(z[1]), float(z[2]))))
    scored.sort(key=lambda s: s[0])
    return _Candidates([z for _, z in scored], failures, len(grid))


def _no_gait_reason(c: _Candidates) -> str:
    if not c.failures:
        return "no walking gait found near the initial guesses"
    msg, n = max(c.failures.items(), key=lambda kv: kv[1])
    return f"no gait: every trial walk from {c.tried} initial states failed, most often ({n}) because {msg}"


def find_limit_cycle(
    model: WalkerModel,
    law: TorqueFlagged,
    guess: Sequence[float] | None = None,
    limits: SimulationLimits | None = None,
    max_iterations: int = 30,
    tolerance: float = RESIDUAL_TOLERANCE,
    max_candidates: int = 4,
) -> LimitCycle:
    """Newton's method on P(z) - z from ``guess``, or from the best points of a coarse grid.

    Without a guess, the first stable cycle found is returned (else the first unstable one), so
    the answer is the gait a simulation would settle into whenever one exists.
    """
    pmap = PoincareMap(model, law, limits)
    if guess is not None:
        return _newton(pmap, np.array(guess, dtype=float), max_iterations, tolerance)
    cands = _rank_guesses(pmap)
    if not cands.ranked:
        return LimitCycle(False, None, None, reason=_no_gait_reason(cands))
    found: list[LimitCycle] = []
    last: LimitCycle | None = None
    for z0 in cands.ranked[:max_candidates]:
        if any(
            np.max(np.abs(np.array(z0) - np.array(to_section(f.fixed_point)))) < 1e-4
            for f in found
            if f.fixed_point
        ):
            continue
        result = _newton(pmap, np.array(z0, dtype=float), max_iterations, tolerance)
        if result.converged:
            if result.stable:
                return result
            found.append(result)
        last = result
    if found:
        return found[0]
    assert last is not None
    return last


def _newton(pmap: PoincareMap, z: NDArray[np.float64], max_iterations: int, tolerance: float) -> LimitCycle:
    residual = math.inf
    last_failure: Failure | None = None
    for it in range(1, max_iterations + 1):
        pz = pmap(z)
        if isinstance(pz, Failure):
            return LimitCycle(False, to_state(z), None, residual=residual, iterations=it, reason=pz.message)
        f = pz - z
        residual = float(np.max(np.abs(f)))
        if residual < tolerance:
            return _finish(pmap, z, residual, it)
        jac = pmap.jacobian(z)
        if isinstance(jac, Failure):
            return LimitCycle(False, to_state(z), None, residual=residual, iterations=it, reason=jac.message)
        try:
            dz = np.linalg.solve(jac - np.eye(3), -f)
        except np.linalg.LinAlgError:
            return LimitCycle(
                False, to_state(z), None, residual=residual, iterations=it, reason="singular Newton step"
            )
        # Backtracking: accept the first fraction of the step that reduces the residual.
        lam = 1.0
        while lam > 1e-3:
            trial = z + lam * dz
            pt = pmap(trial)
            if not isinstance(pt, Failure) and float(np.max(np.abs(pt - trial))) < residual:
                break
            if isinstance(pt, Failure):
                last_failure = pt
            lam *= 0.5
        else:
            reason = last_failure.message if last_failure else "Newton's method stalled"
            return LimitCycle(False, to_state(z), None, residual=residual, iterations=it, reason=reason)
        z = z + lam * dz
    return LimitCycle(
        False,
        to_state(z),
        None,
        residual=residual,
        iterations=max_iterations,
        reason="Newton did not converge",
    )


def _finish(pmap: PoincareMap, z: NDArray[np.float64], residual: float, iterations: int) -> LimitCycle:
    step = pmap.step(z)
    assert not isinstance(step, Failure)
    jac = pmap.jacobian(z)
    multipliers: list[complex] = []
    if not isinstance(jac, Failure):
        multipliers = [complex(v) for v in np.linalg.eigvals(jac)]
        multipliers.sort(key=lambda c: -abs(c))
    return LimitCycle(True, to_state(z), step, multipliers, residual, iterations, None)
