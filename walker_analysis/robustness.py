"""How large a disturbance a gait survives: `walker robustness`.

From the limit cycle's post-impact fixed point:

* ``max_push_forward`` / ``max_push_backward`` [N s]: the largest horizontal hip impulse at
  midstance (theta1 crossing 0) of step 0 that the walker survives. Survived = step 0 and
  ``after`` more heel strikes with no fall as the simulator node defines it
  (:data:`walker_sim.hybrid.SIMULATOR_LIMITS`: :func:`walker_sim.hybrid.fall_reason`, the hip
  below 0.5 l or the stance leg beyond 1.2 rad, or no heel strike for 3 s; torques saturate at
  the law's limit, and a stance leg turning back rolls on until it falls; a step whose integration
  stalls, torques chattering at their limit, counts as a fall). Bisection between the largest
  survived and the smallest failed impulse until they are within 0.1 % of each other (survival
  need not be monotonic in the impulse: the bisection finds one such boundary, the first above 0
  that the doubling bracket meets). A walk whose integration fails (the disturbance drives the
  dynamics where these parameters make them too stiff or singular) is not survived either; the
  boundary's reason says so and why.
* ``max_step_down`` / ``max_step_up`` [m]: the same for a ground step at the heel strike ending
  step 0.
* ``gait_sensitivity_norm`` [per m] (Hobbelen & Wisse 2007): the 2-norm of the response of the
  gait indicators (step period [s] and step length [m]) over the 10 steps after the heel strike
  onto a ground stepped down by 1e-4 m, divided by the step height (a central difference of step
  down and step up).
* ``recovery_steps``: after a push of half ``max_push_forward``, the heel strikes until the
  post-impact state is within 1e-3 (max norm over theta1, theta1', theta2') of the fixed point.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from walker_analysis.limit_cycle import LimitCycle, to_section
from walker_sim.disturbances import MAX_PUSH, MAX_STEP_HEIGHT_FRACTION, Push, Terrain
from walker_sim.errors import IntegrationError
from walker_sim.hybrid import SIMULATOR_LIMITS, Failure, StepRecord, simulate, simulate_step
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState

TorqueFlagged = Callable[[float, float, float, float], tuple[float, float, bool]]

BISECTION_TOLERANCE = 1e-3  # relative: (fell - survived) / fell
PHASE_TOLERANCE = 1e-2  # coarser for the push-vs-phase curve (20 bisections per point)
GSN_STEP = 1e-4  # m
GSN_STEPS = 10
GSN_INDICATORS = ("period", "step_length")
RECOVERY_TOLERANCE = 1e-3
RECOVERY_MAX_STEPS = 500
PHASES = tuple(i / 10 for i in range(10))
RECOVERY_FRACTIONS = (0.25, 0.5, 0.9)
MAX_AFTER = 1000


@dataclass
class Gait:
    """A model, its law and its stable or unstable limit cycle (post-impact fixed point)."""

    model: WalkerModel
    law: TorqueFlagged
    cycle: LimitCycle

    @property
    def start(self) -> WalkerState:
        assert self.cycle.fixed_point is not None
        return self.cycle.fixed_point

    @property
    def step(self) -> StepRecord:
        assert self.cycle.step is not None
        return self.cycle.step


@dataclass(frozen=True)
class Boundary:
    """The largest survived and the smallest failed magnitude found by the bisection."""

    survived: float
    fell: float  # inf: survived up to the search's cap
    reason: str  # why the walker failed at ``fell``
    runs: int

    @property
    def value(self) -> float:
        return self.survived


def walk(
    gait: Gait, after: int, push: Push | None = None, ground_step: float = 0.0, steps: int | None = None
) -> tuple[list[StepRecord], Failure | None]:
    """From the fixed point, with the disturbance in step 0, for 1 + ``after`` steps."""
    return simulate(
        gait.model,
        gait.law,
        gait.start,
        1 + after if steps is None else steps,
        limits=SIMULATOR_LIMITS,
        pushes={0: push} if push is not None else None,
        terrain=Terrain((ground_step,)) if ground_step else None,
    )


def bisect_boundary(
    fails: Callable[[float], str | None], first: float, cap: float, tolerance: float = BISECTION_TOLERANCE
) -> Boundary:
    """The boundary magnitude in (0, cap]: ``fails(x)`` is None if the walker survives x, else why."""
    lo, hi, reason, runs = 0.0, first, "", 0
    while True:  # bracket: double until a failure (or the cap)
        why = fails(hi)
        runs += 1
        if why is not None:
            reason = why
            break
        lo = hi
        if hi >= cap:
            return Boundary(cap, math.inf, f"survived the largest magnitude tried ({cap:g})", runs)
        hi = min(2.0 * hi, cap)
    while hi - lo > tolerance * hi:
        mid = 0.5 * (lo + hi)
        why = fails(mid)
        runs += 1
        if why is None:
            lo = mid
        else:
            hi, reason = mid, why
        if hi < 1e-9 * first:  # fails for any magnitude
            return Boundary(0.0, hi, reason, runs)
    return Boundary(lo, hi, reason, runs)


def failure_text(outcome: tuple[list[StepRecord], Failure | None]) -> str | None:
    """None if the walk survived, else the failure and the step it happened in."""
    records, failure = outcome
    if failure is None:
        return None
    return f"{failure.kind.value} in step {len(records)}: {failure.message}"


INTEGRATION_FAILED = "the integration failed"


def trial(gait: Gait, after: int, push: Push | None = None, ground_step: float = 0.0) -> str | None:
    """None if the walker survives the disturbance, else why not: a fall, or a failed integration."""
    try:
        return failure_text(walk(gait, after, push=push, ground_step=ground_step))
    except IntegrationError as exc:  # numbered as failure_text numbers: the disturbed step is 0
        return f"{INTEGRATION_FAILED}: {exc.located(f'in step {(exc.step or 1) - 1}')}"


def max_push(
    gait: Gait, direction: float, after: int, at: float | None = None, tol: float = BISECTION_TOLERANCE
) -> Boundary:
    """Largest horizontal impulse (direction +1 forward, -1 backward) at midstance (or ``at`` s)."""
    scale = 0.05 * gait.model.M * gait.step.speed  # 5 % of the walker's momentum
    return bisect_boundary(
        lambda p: trial(gait, after, push=Push(direction * p, 0.0, at)),
        max(scale, 1e-3),
        MAX_PUSH,
        tol,
    )


def max_step(gait: Gait, direction: float, after: int) -> Boundary:
    """Largest ground step (direction +1 down, -1 up) at the heel strike ending step 0."""
    cap = MAX_STEP_HEIGHT_FRACTION * gait.model.l * (1.0 - 1e-9)
    return bisect_boundary(lambda h: trial(gait, after, ground_step=direction * h), 0.002 * gait.model.l, cap)


def gait_sensitivity_norm(gait: Gait) -> float:
    """sqrt(sum_k sum_i (d indicator_i,k / d h)^2) over steps 1..10 after the step (central difference)."""
    responses = []
    for h in (GSN_STEP, -GSN_STEP):
        try:
            records, failure = walk(gait, GSN_STEPS, ground_step=h)
        except IntegrationError:
            return math.nan
        if failure is not None:
            return math.nan
        responses.append([(r.period, r.step_length) for r in records[1:]])
    total = 0.0
    for down, up in zip(*responses, strict=True):
        for i in range(len(GSN_INDICATORS)):
            total += ((down[i] - up[i]) / (2.0 * GSN_STEP)) ** 2
    return math.sqrt(total)


def deviation(gait: Gait, state: WalkerState) -> float:
    """Max norm of the post-impact state's distance from the fixed point (theta1, theta1', theta2')."""
    return max(abs(a - b) for a, b in zip(to_section(state), to_section(gait.start), strict=True))


def recovery(
    gait: Gait, impulse: float, max_steps: int = RECOVERY_MAX_STEPS
) -> tuple[int | None, list[StepRecord]]:
    """Heel strikes after a forward push at step 0's midstance until within 1e-3 of the fixed
    point (None if that never happens in ``max_steps`` or the walker fails), and the records."""
    records: list[StepRecord] = []
    t, x, state = 0.0, 0.0, gait.start
    for k in range(max_steps):
        try:
            out = simulate_step(
                gait.model, gait.law, state, t, x, SIMULATOR_LIMITS, push=Push(impulse) if k == 0 else None
            )
        except IntegrationError:
            return None, records
        if isinstance(out, Failure):
            return None, records
        records.append(out)
        t, x, state = t + out.period, x + out.impact.x_offset_advance, out.next_start
        if deviation(gait, state) < RECOVERY_TOLERANCE:
            return k + 1, records
    return None, records


INDICATORS = 6  # the calls of ``progress`` in robustness()


def robustness(gait: Gait, after: int, progress: Callable[[], None] = lambda: None) -> dict[str, Any]:
    """Every indicator of the module docstring, as a JSON-ready dict; ``progress()`` after each
    of the INDICATORS (for the line of an interrupted run)."""
    forward = max_push(gait, 1.0, after)
    progress()
    backward = max_push(gait, -1.0, after)
    progress()
    down = max_step(gait, 1.0, after)
    progress()
    up = max_step(gait, -1.0, after)
    progress()
    steps, _ = recovery(gait, 0.5 * forward.value) if forward.value > 0 else (None, [])
    progress()

    def bound(b: Boundary) -> dict[str, Any]:
        return {"survived": b.survived, "fell": b.fell if math.isfinite(b.fell) else None, "reason": b.reason}

    gsn = gait_sensitivity_norm(gait)
    progress()
    return {
        "max_push_forward": forward.value,
        "max_push_backward": backward.value,
        "max_step_down": down.value,
        "max_step_up": up.value,
        "gait_sensitivity_norm": gsn if math.isfinite(gsn) else None,
        "recovery_steps": steps,
        "boundaries": {
            "max_push_forward": bound(forward),
            "max_push_backward": bound(backward),
            "max_step_down": bound(down),
            "max_step_up": bound(up),
        },
        "definitions": {
            "after": after,
            "push": "horizontal impulse at the hip at midstance of step 0 (theta1 crossing 0) [N s]",
            "step": "ground step at the heel strike ending step 0 [m]",
            "survived": f"step 0 and {after} more heel strikes without a fall (the simulator node's)",
            "bisection_tolerance": BISECTION_TOLERANCE,
            "gait_sensitivity": {
                "indicators": list(GSN_INDICATORS),
                "steps": f"1..{GSN_STEPS} after the heel strike onto the stepped ground",
                "step_height": GSN_STEP,
                "method": "central difference of a step down and a step up of step_height, per metre",
            },
            "recovery": "heel strikes after a push of 0.5 max_push_forward until within "
            f"{RECOVERY_TOLERANCE:g} (max norm of theta1, dtheta1, dtheta2) of the fixed point",
        },
    }


def push_phase_curve(gait: Gait, after: int) -> list[tuple[float, float, float]]:
    """(phase, max forward, max backward) for pushes at phase * T after the heel strike (1 % bisection)."""
    period = gait.step.period
    return [
        (
            s,
            max_push(gait, 1.0, after, at=s * period, tol=PHASE_TOLERANCE).value,
            max_push(gait, -1.0, after, at=s * period, tol=PHASE_TOLERANCE).value,
        )
        for s in PHASES
    ]
