"""Stance dynamics, Eq. (1) and Eq. (21), energies and kinematics, as kernels.

    M(theta) theta'' + C(theta, theta') theta' + g(theta) = S u,   S = [[1, 1], [0, -1]]   (1), (21)

R = p[R] is the rolling radius (0 gives Eq. 1). Semicircular feet have no ankle actuator (u1 = 0);
the virtual-flat model is Eq. (1) with the virtual ankle torque u1 = -M R g sin(theta1) (Eq. 30).
The slope adds the uniform gravity component g_t along the ground (Eq. 8 with g tan(phi) -> g_t).
"""

from __future__ import annotations

import math

from walker_sim.engine.laws import law_torque_cos
from walker_sim.engine.layout import (
    A0,
    A1,
    FEET,
    FEET_FLAT,
    FEET_VIRTUAL_FLAT,
    G_N,
    G_T,
    K0,
    M22,
    M_TOTAL,
    MB,
    VGAIN,
    Array,
    K,
    L,
    R,
    inline_kernel,
    kernel,
)
from walker_sim.engine.trig import sincos

Deriv = tuple[float, float, float, float, float, float, float]


@inline_kernel
def mass_matrix(p: Array, t1: float, t2: float) -> tuple[float, float, float]:
    """(M11, M12, M22) of Eq. (21); R = 0 gives Eq. (1)."""
    m12 = -p[MB] * (p[R] * math.cos(t2) + (p[L] - p[R]) * math.cos(t1 - t2))
    return p[A0] + p[A1] * math.cos(t1), m12, p[M22]


@kernel
def bias_term(p: Array, t1: float, t2: float, d1: float, d2: float) -> tuple[float, float]:
    """C(theta, theta') theta' + g(theta) of Eq. (21), gravity with the slope terms."""
    r, lr, mb = p[R], p[L] - p[R], p[MB]
    s_h = math.sin(t1 - t2)
    h1 = -0.5 * p[A1] * math.sin(t1) * d1 * d1 + mb * (r * math.sin(t2) - lr * s_h) * d2 * d2
    h2 = mb * lr * s_h * d1 * d1
    c1 = math.cos(t1)
    g1 = -p[K] * p[G_N] * math.sin(t1) - p[G_T] * (p[M_TOTAL] * r * (1.0 - c1) + p[K0] * c1)
    g2 = mb * p[G_N] * math.sin(t2) - p[G_T] * (-mb * math.cos(t2))
    return h1 + g1, h2 + g2


@inline_kernel
def stance_rhs(p: Array, t1: float, t2: float, d1: float, d2: float) -> Deriv:
    """(theta', theta'', p_ankle, p_hip, p_virtual) under the law p[LAW].

    theta'' = M^-1 (S u - C theta' - g) (Eq. 21). The powers are the real actuators' theta1' u1
    and theta_H' u2 (their sum is theta'^T S u, Eq. 3) and the virtual ankle's theta1' u1 (Eq. 31).
    """
    # the inlined sincos of walker_sim.engine.trig (glibc's calls were a third of the CPU), and
    # sin, cos of theta_H by the difference formulas: two evaluations instead of three; they
    # differ from sin(theta_H), cos(theta_H) by rounding only.
    s1, c1 = sincos(t1)
    s2, c2 = sincos(t2)
    sh = s1 * c2 - c1 * s2
    ch = c1 * c2 + s1 * s2
    u1, u2, _ = law_torque_cos(p, c1, c2, d1, d2)
    if p[FEET] != FEET_FLAT:
        u1 = -p[VGAIN] * s1 if p[FEET] == FEET_VIRTUAL_FLAT else 0.0
        p_ankle, p_virt = 0.0, d1 * u1
    else:
        p_ankle, p_virt = d1 * u1, 0.0
    dd1, dd2 = _accelerations(p, s1, c1, s2, c2, sh, ch, d1, d2, u1, u2)
    return (d1, d2, dd1, dd2, p_ankle, (d1 - d2) * u2, p_virt)


@inline_kernel
def _accelerations(
    p: Array,
    s1: float,
    c1: float,
    s2: float,
    c2: float,
    sh: float,
    ch: float,
    d1: float,
    d2: float,
    u1: float,
    u2: float,
) -> tuple[float, float]:
    """theta'' = M^-1 (S u - C theta' - g) (Eq. 21) from the sines and cosines of theta1, theta2
    and theta_H, u the applied torques."""
    r = p[R]
    lr = p[L] - r
    mb = p[MB]
    a1 = p[A1]
    m22 = p[M22]
    g_n = p[G_N]
    g_t = p[G_T]
    m11 = p[A0] + a1 * c1
    m12 = -mb * (r * c2 + lr * ch)
    # S u - C theta' - g(theta), Eq. (21) with the slope terms of gravity.
    r1 = (u1 + u2) + 0.5 * a1 * s1 * d1 * d1 - mb * (r * s2 - lr * sh) * d2 * d2
    r1 += p[K] * g_n * s1 + g_t * (p[M_TOTAL] * r * (1.0 - c1) + p[K0] * c1)
    r2 = -u2 - mb * lr * sh * d1 * d1 - mb * g_n * s2 - g_t * mb * c2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@kernel
def accelerations(
    p: Array, t1: float, t2: float, d1: float, d2: float, u1: float, u2: float
) -> tuple[float, float]:
    """theta'' of Eq. (21) for the applied torques u (as the equations of motion see them)."""
    th = t1 - t2
    return _accelerations(
        p, math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2), math.sin(th), math.cos(th), d1, d2, u1, u2
    )


@kernel
def com_jacobian(p: Array, t1: float, t2: float) -> tuple[float, float, float, float]:
    """(j11, j12, j21, j22) of J_g with r_g' = J_g theta' (the derivative of Eq. 33)."""
    r, m = p[R], p[M_TOTAL]
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    return (r * (1.0 - c1) + (p[K0] / m) * c1, -(p[MB] / m) * c2, -(p[K] / m) * s1, (p[MB] / m) * s2)


@inline_kernel
def kinetic_energy(p: Array, t1: float, t2: float, d1: float, d2: float) -> float:
    """1/2 theta'^T M(theta) theta' (Eq. 2)."""
    m11, m12, m22 = mass_matrix(p, t1, t2)
    return 0.5 * (m11 * d1 * d1 + 2.0 * m12 * d1 * d2 + m22 * d2 * d2)


@inline_kernel
def com_position(p: Array, t1: float, t2: float) -> tuple[float, float]:
    """r_g = [X_g, Z_g] in the stance frame (origin: the contact point at theta1 = 0), Eq. (33)."""
    r, m = p[R], p[M_TOTAL]
    x_g = r * (t1 - math.sin(t1)) + (p[K0] * math.sin(t1) - p[MB] * math.sin(t2)) / m
    z_g = r + (p[K] * math.cos(t1) - p[MB] * math.cos(t2)) / m
    return x_g, z_g


@kernel
def potential_energy(p: Array, t1: float, t2: float, x_offset: float) -> float:
    """P = M (g_n Z_g - g_t (X_g + x_offset)), x_offset the stance frame's world x."""
    x_g, z_g = com_position(p, t1, t2)
    energy: float = p[M_TOTAL] * (p[G_N] * z_g - p[G_T] * (x_g + x_offset))
    return energy


@kernel
def hip_height(p: Array, t1: float) -> float:
    """Z of the hip in the stance frame: R + (l - R) cos(theta1)."""
    z: float = p[R] + (p[L] - p[R]) * math.cos(t1)
    return z
