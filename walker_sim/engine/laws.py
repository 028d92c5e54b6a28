"""The paper's four torque laws as kernels (walker_control.laws wraps them), with their
singularity guards and torque-limit clipping.

law_torque(p, theta1, theta2, theta1', theta2') -> (u1, u2, saturated) dispatches on p[LAW]:
passive, VPDW by uniform virtual gravity (Eq. 8), CTR (Eq. 12), UVPDW (Eq. 23), and the held
torques p[U1], p[U2] of the simulator's zero-order hold.
"""

from __future__ import annotations

import math

from walker_sim.engine.layout import (
    FORCE,
    K0,
    LAW,
    LAW_CTR,
    LAW_HELD,
    LAW_UVPDW,
    LAW_VPDW,
    M_TOTAL,
    MB,
    MU,
    TORQUE_LIMIT,
    U1,
    U2,
    Array,
    R,
    inline_kernel,
)
from walker_sim.engine.trig import sincos


@inline_kernel
def clip(value: float, limit: float) -> tuple[float, bool]:
    if value > limit:
        return limit, True
    if value < -limit:
        return -limit, True
    return value, False


@inline_kernel
def com_velocity_x_cos(p: Array, c1: float, c2: float, d1: float, d2: float) -> float:
    """X_g' of Eq. (34) from cos(theta1), cos(theta2)."""
    v: float = p[R] * d1 * (1.0 - c1) + (p[K0] * d1 * c1 - p[MB] * d2 * c2) / p[M_TOTAL]
    return v


@inline_kernel
def law_torque(p: Array, t1: float, t2: float, d1: float, d2: float) -> tuple[float, float, bool]:
    """[u1, u2] commanded by the law p[LAW], and whether its torque limit was hit."""
    return law_torque_cos(p, sincos(t1)[1], sincos(t2)[1], d1, d2)


@inline_kernel
def law_torque_cos(p: Array, c1: float, c2: float, d1: float, d2: float) -> tuple[float, float, bool]:
    """:func:`law_torque` from cos(theta1), cos(theta2) (the laws need no other function of theta;
    the right-hand side has them already)."""
    law = p[LAW]
    limit = p[TORQUE_LIMIT]
    if law == LAW_HELD:
        return p[U1], p[U2], False
    if law == LAW_VPDW:
        # S u = sum m_i g tan(phi) J_Xi^T (Eq. 8); u = S^-1 (...), S^-1 = S = [[1, 1], [0, -1]].
        k = p[FORCE] / p[M_TOTAL]
        j1 = p[M_TOTAL] * p[R] * (1.0 - c1) + p[K0] * c1
        j2 = -p[MB] * c2
        u1, s1 = clip(k * (j1 + j2), limit)
        u2, s2 = clip(-k * j2, limit)
        return u1, u2, s1 or s2
    if law == LAW_CTR:
        # u1 = mu u2, u2 = M g tan(phi) X_g' / ((mu + 1) theta1' - theta2') (Eq. 12)
        mu = p[MU]
        num = p[FORCE] * com_velocity_x_cos(p, c1, c2, d1, d2)
        den = (mu + 1.0) * d1 - d2
        limit_u2 = limit / max(1.0, mu)  # so that both |u1|, |u2| <= limit
        if abs(num) >= limit_u2 * abs(den):
            if num == 0.0:  # 0/0 at rest: no torque
                return 0.0, 0.0, False
            u2 = math.copysign(limit_u2, num) * (1.0 if den >= 0.0 else -1.0)
            return mu * u2, u2, True
        u2 = num / den
        return mu * u2, u2, False
    if law == LAW_UVPDW:
        # u_H = M g tan(phi) X_g' / theta_H' (Eq. 23), singular at theta_H' = 0
        num = p[FORCE] * com_velocity_x_cos(p, c1, c2, d1, d2)
        den = d1 - d2
        if abs(num) >= limit * abs(den):
            if num == 0.0:
                return 0.0, 0.0, False
            return 0.0, math.copysign(limit, num) * (1.0 if den >= 0.0 else -1.0), True
        return 0.0, num / den, False
    return 0.0, 0.0, False
