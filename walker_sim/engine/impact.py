"""Heel strike as a kernel: the floating-base impulse method for feet of any radius, leg swap.

Free coordinates q = [x_h, z_h, theta1, theta2]; the old stance foot rolls without slip before
the impact, so q'^- follows from theta'^-. With J the velocity Jacobian of the swing foot's
contact point,  M_e(q) (q'^+ - q'^-) = J^T Lambda,  J q'^+ = 0  (perfectly inelastic, no slip).
walker_sim.impact documents the method and wraps this kernel.
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim.engine.dynamics import kinetic_energy
from walker_sim.engine.layout import M_LEG, M_TOTAL, R_IMPACT, Array, B, L, R, kernel

# heel_strike out[]: post-impact state (4), x_offset advance, impulse (2), energy loss, lifts,
# the hip's velocity after impact (x_h', z_h')
IMPACT_SIZE = 11


@kernel
def solve(a: Array, n: int) -> bool:
    """Solve the augmented n x (n + 1) system ``a`` in place by Gaussian elimination with partial
    pivoting; the solution ends up in a[:, n] ... returned as a[i, n] for i < n. False if singular."""
    for col in range(n):
        piv = col
        best = abs(a[col, col])
        for r in range(col + 1, n):
            v = abs(a[r, col])
            if v > best:
                piv, best = r, v
        if a[piv, col] == 0.0:
            return False
        if piv != col:
            for c in range(n + 1):
                tmp = a[col, c]
                a[col, c] = a[piv, c]
                a[piv, c] = tmp
        pivot = a[col, col]
        for r in range(col + 1, n):
            f = a[r, col] / pivot
            if f != 0.0:
                for c in range(col, n + 1):
                    a[r, c] -= f * a[col, c]
    x = np.zeros(n)
    for r in range(n - 1, -1, -1):
        acc = 0.0
        for c in range(r + 1, n):
            acc += a[r, c] * x[c]
        x[r] = (a[r, n] - acc) / a[r, r]
    for r in range(n):
        a[r, n] = x[r]
    return True


@kernel
def heel_strike(p: Array, t1: float, t2: float, d1: float, d2: float, out: Array) -> bool:
    """The reset map at the pre-impact state; fills ``out`` (IMPACT_SIZE); False if singular."""
    m_tot, mb, b = p[M_TOTAL], p[M_LEG] * p[B], p[B]
    radius = p[R_IMPACT]
    lr = p[L] - radius
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(t2), math.sin(t2)
    a = np.zeros((6, 7))
    # M_e of the point masses with the hip free (legs' masses at hip - b [sin, cos](theta_i))
    a[0, 0] = m_tot
    a[0, 2] = -mb * c1
    a[0, 3] = -mb * c2
    a[1, 1] = m_tot
    a[1, 2] = mb * s1
    a[1, 3] = mb * s2
    a[2, 0] = -mb * c1
    a[2, 1] = mb * s1
    a[2, 2] = mb * b
    a[3, 0] = -mb * c2
    a[3, 1] = mb * s2
    a[3, 3] = mb * b
    # contact Jacobian of the swing foot's lowest point (leg at theta2, radius R)
    j03 = -lr * math.cos(t2) - radius
    j13 = lr * math.sin(t2)
    # q'^- with the stance foot rolling without slip
    qd0 = (radius + lr * c1) * d1
    qd1 = -lr * s1 * d1
    for i in range(4):
        a[i, 6] = a[i, 0] * qd0 + a[i, 1] * qd1 + a[i, 2] * d1 + a[i, 3] * d2
    # [[M_e, -J^T], [J, 0]] [q'^+, Lambda] = [M_e q'^-, 0]
    a[0, 4] = -1.0
    a[1, 4] = -0.0
    a[2, 4] = -0.0
    a[3, 4] = -j03
    a[0, 5] = -0.0
    a[1, 5] = -1.0
    a[2, 5] = -0.0
    a[3, 5] = -j13
    a[4, 0] = 1.0
    a[4, 3] = j03
    a[5, 1] = 1.0
    a[5, 3] = j13
    if not solve(a, 6):
        return False
    q2, q3 = a[2, 6], a[3, 6]
    # trailing foot (the old stance leg, at theta1, turning at q2 = theta1'^+): the vertical
    # velocity of its lowest point after the impact, z_hip' + (l - R) sin(theta1) theta1'^+, must
    # point away from the ground (no double support)
    vz_trailing = a[1, 6] + (lr * math.sin(t1)) * q2
    r = p[R]
    out[0] = t2
    out[1] = t1
    out[2] = q3
    out[3] = q2
    out[4] = r * (t1 - t2) + (p[L] - r) * (math.sin(t1) - math.sin(t2))
    out[5] = a[4, 6]
    out[6] = a[5, 6]
    out[7] = kinetic_energy(p, t1, t2, d1, d2) - kinetic_energy(p, t2, t1, q3, q2)
    out[8] = 1.0 if vz_trailing >= 0.0 else 0.0
    out[9] = a[0, 6]
    out[10] = a[1, 6]
    return True
