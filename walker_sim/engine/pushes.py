"""A push at the hip as a kernel: dtheta' = M(theta)^-1 J_H(theta)^T P (walker_sim.disturbances).

J_H = d r_H / d(theta1, theta2) = [[R + (l - R) cos theta1, 0], [-(l - R) sin theta1, 0]] with the
stance foot keeping its (rolling) contact.
"""

from __future__ import annotations

import math

from walker_sim.engine.dynamics import mass_matrix
from walker_sim.engine.layout import Array, L, R, kernel


@kernel
def push_velocity_change(p: Array, t1: float, t2: float, px: float, pz: float) -> tuple[float, float]:
    """dtheta' = M(theta)^-1 J_H(theta)^T P for the impulse P = (px, pz) [N s] at the hip."""
    lr = p[L] - p[R]
    j11, j12 = p[R] + lr * math.cos(t1), 0.0
    j21, j22 = -lr * math.sin(t1), 0.0
    f1 = j11 * px + j21 * pz
    f2 = j12 * px + j22 * pz
    m11, m12, m22 = mass_matrix(p, t1, t2)
    det = m11 * m22 - m12 * m12
    return (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det
