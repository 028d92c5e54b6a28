"""Why an integration failed, said so that a user can act on it.

The compiled engine reports a failed integration as a code: the adaptive DOP853 step fell below
1e-14 s without meeting its tolerance (UNDERFLOW), one integration took more than
MAX_ATTEMPTED_STEPS steps, accepted and rejected (TOO_MANY_STEPS, Hairer's NMAX: steps that meet
the tolerance only when tiny, yet never underflow; a 2 ms tick took a minute of CPU before this
bound), the state became non-finite, or the impact equations were singular.
:func:`integration_error` turns the code into an :class:`~walker_sim.errors.IntegrationError`
whose message says where (time, state, the step when known), why the dynamics are too stiff or
singular there for these parameters, and what to try.

What makes them so (Eq. 1 and 21, walker_sim.model): the swing leg's inertia about the hip is
M22 = m b^2, and det M(theta) carries the factor m b^2 for any foot radius, so M^-1 -- the legs'
response to a torque -- grows as 1/(m b^2) when the leg is light or its mass sits near the hip.
UVPDW (Eq. 23) divides by theta_H', CTR (Eq. 12) by (mu + 1) theta1' - theta2'; at those zeros
the torque is clipped at +-torque_limit and flips sign as the denominator crosses 0. The step
that straddles a flip makes a velocity error of about (the flip's acceleration) x h, which the
tolerance (1e-11) allows only for h <= 1e-11 / acceleration: above about 1e3 rad/s^2 that is
below the engine's smallest step. Measured: on the default robot (torque limit / hip inertia
about 17 rad/s^2 at 20 N m) cells of two 25 x 25 basins underflow from --torque-limit 1e4 N m,
none at 1e3; `walker gait --b 1e-3 --radius 0` (m b^2 = 5e-6 kg m^2, 4e6 rad/s^2 at 20 N m)
underflows where a trial walk's point-foot stance leg comes to rest before midstance (on point
feet the gravity arm K = K0 - M R is largest; from R = 0.2 m the walker rolls on and falls
instead): there X_g' and theta_H' both go to 0 and UVPDW's 0/0 swings the 5e-6 kg m^2 leg.

No parameter bound refuses these combinations up front: whether a run meets a flip depends on
the state, not only on the parameters (the default gait walks at --torque-limit 1e6 N m, whose
basin cells away from it underflow), a bound tight enough for every state would refuse runs that
work, and the passive law applies no torque at all. The message, and the per-cell outcome of
sweep, basin and robustness, are the answer.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine.dop853 import ATTEMPTS_PER_WATCHED_POINT, MAX_ATTEMPTED_STEPS
from walker_sim.engine.layout import (
    A0,
    A1,
    FEET,
    FEET_FLAT,
    FORCE,
    K0,
    LAW,
    LAW_CTR,
    LAW_HELD,
    LAW_UVPDW,
    LAW_VPDW,
    M22,
    M_LEG,
    M_TOTAL,
    MAX_INTEGRATION_STEPS,
    MB,
    MU,
    SINGULAR_IMPACT,
    TOO_MANY_STEPS,
    TORQUE_LIMIT,
    U1,
    U2,
    UNDERFLOW,
    B,
    K,
    L,
    R,
)
from walker_sim.engine.walking import NON_FINITE
from walker_sim.errors import IntegrationError, SingularImpactError

# rad/s^2: the acceleration of a torque flip that the smallest step (1e-14 s) still follows
# within the tolerance (1e-11); see the module docstring for the measurements behind it
ACCELERATION_SCALE = 1e3
AT_REST = 1e-6  # rad/s: a velocity this small is a law's 0/0
NEAR_HIP = 0.05  # b / l below this: the leg mass sits next to the hip
LAW_NAMES = {LAW_VPDW: "vpdw", LAW_CTR: "ctr", LAW_UVPDW: "uvpdw"}
WHAT = {
    UNDERFLOW: "step size underflow",
    TOO_MANY_STEPS: "more than {cap} integration steps in one integration",  # attempt_cap(p)
    SINGULAR_IMPACT: "singular impact equations",
}
# the engine codes of a failed integration (NON_FINITE: the tick's only)
FAILURES = (UNDERFLOW, TOO_MANY_STEPS, SINGULAR_IMPACT, NON_FINITE)


def attempt_cap(p: NDArray[np.float64]) -> int:
    """The steps (accepted and rejected) one integration of the engine array ``p`` may attempt, as
    walker_sim.engine.dop853.integrate bounds them: Hairer's NMAX, or more for a walking step's
    own limit on its accepted points (STALLED) to come first."""
    more = ATTEMPTS_PER_WATCHED_POINT * float(p[MAX_INTEGRATION_STEPS])
    return int(min(more, 1e18)) if more > MAX_ATTEMPTED_STEPS else MAX_ATTEMPTED_STEPS


def _inverse_mass(p: NDArray[np.float64], t1: float, t2: float) -> tuple[float, float, float]:
    """M(theta)^-1 of Eq. (21) (Eq. 1 for R = 0) as (i11, i12, i22)."""
    m22 = float(p[M22])  # Python floats: an inf command gives nan, not numpy's warning
    m11 = float(p[A0] + p[A1] * math.cos(t1))
    m12 = float(-p[MB] * (p[R] * math.cos(t2) + (p[L] - p[R]) * math.cos(t1 - t2)))
    det = m11 * m22 - m12 * m12
    if det == 0.0:  # no such robot (every mass 0): nothing to say about its response
        return math.nan, math.nan, math.nan
    return m22 / det, -m12 / det, m11 / det


def torque_reach(p: NDArray[np.float64], t1: float, t2: float) -> float:
    """The largest joint acceleration [rad/s^2] (max norm of M^-1 S u) that the torques the law
    may apply here give: |u| up to the torque limit (the held command for LAW_HELD), the ankle
    torque only where an ankle law drives flat feet."""
    law = p[LAW]
    if law == LAW_HELD:
        u1_max, u2_max = abs(float(p[U1])) if p[FEET] == FEET_FLAT else 0.0, abs(float(p[U2]))
    elif law in LAW_NAMES:
        u2_max = float(p[TORQUE_LIMIT])
        u1_max = u2_max if law != LAW_UVPDW and p[FEET] == FEET_FLAT else 0.0
    else:
        return 0.0
    i11, i12, i22 = _inverse_mass(p, t1, t2)
    reach = 0.0
    for u1 in (u1_max, -u1_max):
        for u2 in (u2_max, -u2_max):  # S u = (u1 + u2, -u2); the max of a linear map is at a corner
            r1, r2 = u1 + u2, -u2
            reach = max(reach, abs(i11 * r1 + i12 * r2), abs(i12 * r1 + i22 * r2))
    return reach


def _denominator(p: NDArray[np.float64], d1: float, d2: float) -> tuple[str, float] | None:
    """The velocity the law divides by, and its value, for UVPDW and CTR."""
    if p[LAW] == LAW_UVPDW:
        return "theta_H' (Eq. 23)", d1 - d2
    if p[LAW] == LAW_CTR:
        return "(mu + 1) theta1' - theta2' (Eq. 12)", (p[MU] + 1.0) * d1 - d2
    return None


def _hip_limit(p: NDArray[np.float64]) -> float:
    """The clip of the law's hip torque (CTR's keeps u1 = mu u2 within the limit too)."""
    limit = float(p[TORQUE_LIMIT])
    return limit / max(1.0, float(p[MU])) if p[LAW] == LAW_CTR else limit


def _com_velocity_x(p: NDArray[np.float64], t1: float, t2: float, d1: float, d2: float) -> float:
    c1, c2 = math.cos(t1), math.cos(t2)
    return float(p[R] * d1 * (1.0 - c1) + (p[K0] * d1 * c1 - p[MB] * d2 * c2) / p[M_TOTAL])


def explain(p: NDArray[np.float64], state: Sequence[float]) -> str:
    """Why the dynamics of the engine array ``p`` are too stiff or singular at ``state``, and what
    to try; the flags named are the CLI's (the ROS parameters have the same names)."""
    t1, t2, d1, d2 = (float(v) for v in state)
    causes: list[str] = []
    tries: list[str] = []
    m, b, limit = float(p[M_LEG]), float(p[B]), float(p[TORQUE_LIMIT])
    name = LAW_NAMES.get(float(p[LAW]), "")
    finite = all(math.isfinite(v) for v in (t1, t2, d1, d2))
    reach = torque_reach(p, t1, t2) if finite else math.inf
    if reach > ACCELERATION_SCALE:
        held = p[LAW] == LAW_HELD
        source = (
            f"the held torques ({p[U1]:.3g}, {p[U2]:.3g}) N m" if held else f"the torque limit {limit:g} N m"
        )
        causes.append(
            f"{source} can accelerate the legs by {reach:.2g} rad/s^2 here, against the swing leg's inertia "
            f"about the hip m b^2 = {p[M22]:.3g} kg m^2 (Eq. 1's M22; --mass-leg {m:g}, --b {b:g})"
        )
        if not held and math.isfinite(reach):
            tries.append(f"--torque-limit {limit * ACCELERATION_SCALE / reach:.2g} N m or less")
    den = _denominator(p, d1, d2) if finite else None
    if den is not None:
        label, value = den
        if abs(d1) < AT_REST and abs(value) < AT_REST:
            before = (
                f" before midstance (theta1 {t1:.4g} rad: on --radius {p[R]:g} m feet the gravity arm "
                f"K = K0 - M R = {p[K]:.3g} kg m stops the stance leg)"
                if t1 < 0.0
                else ""
            )
            causes.append(
                f"the walker came to rest{before} with theta1' = {d1:.2g} rad/s, where {name}'s "
                f"X_g' / {label} is 0/0 and its clipped torque flips sign"
            )
        elif abs(p[FORCE] * _com_velocity_x(p, t1, t2, d1, d2)) >= (clip := _hip_limit(p)) * abs(value):
            causes.append(
                f"{name} divides by {label} = {value:.2g} rad/s, so its clipped hip torque flips between "
                f"-{clip:g} and +{clip:g} N m as that crosses 0"
            )
    if b < NEAR_HIP * p[L]:
        causes.append(
            f"--b {b:g} m puts the leg mass next to the hip (b/l = {b / p[L]:.2g}): m b^2 and det M(theta) "
            "vanish with b, so the legs' response to a torque grows as 1/(m b^2)"
        )
        tries.append("a larger --b (Table I: 0.5 m)")
    if reach > ACCELERATION_SCALE or tries:
        tries.append("a heavier --mass-leg")
    if not causes:
        return "the dynamics are too stiff or singular at this state for these parameters; try other flags"
    text = "the dynamics are too stiff or singular for these parameters: " + "; ".join(causes)
    if not tries:
        return text
    return f"{text}; try " + (f"{', '.join(tries[:-1])} or {tries[-1]}" if len(tries) > 1 else tries[0])


def integration_error(
    code: int,
    p: NDArray[np.float64],
    time: float | None,
    state: Sequence[float],
    where: str = "",
    step: int | None = None,
) -> IntegrationError:
    """The error of an engine failure ``code`` (UNDERFLOW, TOO_MANY_STEPS, SINGULAR_IMPACT, NON_FINITE) at
    (time, state), explained from the engine array ``p``; ``step``: of a walk, from 1."""
    st = (float(state[0]), float(state[1]), float(state[2]), float(state[3]))
    try:
        detail = explain(p, st)
    except (ArithmeticError, ValueError):  # an explanation must never replace the error it explains
        detail = ""
    if code == SINGULAR_IMPACT:
        return SingularImpactError(WHAT[code], time, st, where, detail, step)
    what = WHAT.get(code, "non-finite state").format(cap=attempt_cap(p))
    return IntegrationError(what, time, st, where, detail, step)


def is_integration_failure(code: int) -> bool:
    """An engine code that is a failed integration, not a fall or another end of a step."""
    return code in FAILURES


def raise_if_failed(
    code: int,
    p: NDArray[np.float64],
    t: float,
    state: Sequence[float],
    where: str,
    step: int | None = None,
    completed: Sequence[object] = (),
) -> None:
    """Raise the IntegrationError of ``code`` if it is an integration failure (not a fall);
    ``completed``: a walk's steps before it (the error's ``.completed``, for a caller to report)."""
    if is_integration_failure(code):
        error = integration_error(code, p, t, state, where, step)
        error.completed = tuple(completed)
        raise error


def section_text(state: Sequence[float]) -> str:
    """A post-impact start as the CLI names it (theta2 = -theta1 on the section)."""
    return f"theta1 {state[0]:.4g} rad, dtheta1 {state[2]:.4g}, dtheta2 {state[3]:.4g} rad/s"
