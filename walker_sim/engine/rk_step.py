"""One DOP853 step (Hairer's Dormand-Prince 8(5,3) with its combined 5th/3rd-order error
estimate) of the stance dynamics, with the input powers as quadrature channels: the tableau, the
step and the error norm. The right-hand side is this module's ``stance_rhs``, looked up at call
time (the interpreted reference, NUMBA_DISABLE_JIT=1, swaps in closed-form test problems).
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim._dop853_tableau import A_ROWS, E3, E5
from walker_sim._dop853_tableau import B as _B
from walker_sim._dop853_tableau import C as _C
from walker_sim.engine.dynamics import stance_rhs
from walker_sim.engine.layout import (
    Array,
    inline_kernel,
    kernel,
)

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
ORDER_EXP = -1.0 / 8.0  # error ~ h^8 for the 7th-order embedded estimate combination
N_STAGES = 12
N_ROWS = 13  # k0, the 11 further stages, and rhs(y_new)

TAB_A = np.zeros((N_STAGES, N_STAGES))
for _i, _row in enumerate(A_ROWS):
    for _j, _a in _row:
        TAB_A[_i, _j] = _a
TAB_B = np.array(_B)
TAB_C = np.array((*_C, 1.0))  # the node of each row of ks
TAB_E3 = np.array(E3)
TAB_E5 = np.array(E5)


@inline_kernel
def set_row(ks: Array, row: int, d: tuple[float, float, float, float, float, float, float]) -> None:
    for c in range(7):
        ks[row, c] = d[c]


@kernel
def dop853_step(
    p: Array, y0: float, y1: float, y2: float, y3: float, k: Array, h: float, ks: Array, quad: bool = True
) -> tuple[float, float, float, float, float, float, float]:
    """One DOP853 step of size h from y with k = rhs(y) (7 values); the stages go to ks (13 x 7),
    rhs(y_new) to ks[12]. Returns (y_new, the three power channels integrated over the step; 0
    without ``quad``: see :func:`needs_quadrature`)."""
    for c in range(7):
        ks[0, c] = k[c]
    for s in range(1, N_STAGES):
        s0 = s1 = s2 = s3 = 0.0
        for j in range(s):
            a = TAB_A[s, j]
            if a != 0.0:
                s0 += a * ks[j, 0]
                s1 += a * ks[j, 1]
                s2 += a * ks[j, 2]
                s3 += a * ks[j, 3]
        set_row(ks, s, stance_rhs(p, y0 + h * s0, y1 + h * s1, y2 + h * s2, y3 + h * s3))
    s0 = s1 = s2 = s3 = q0 = q1 = q2 = 0.0
    for j in range(N_STAGES):
        bj = TAB_B[j]
        if bj != 0.0:
            s0 += bj * ks[j, 0]
            s1 += bj * ks[j, 1]
            s2 += bj * ks[j, 2]
            s3 += bj * ks[j, 3]
            if quad:
                q0 += bj * ks[j, 4]
                q1 += bj * ks[j, 5]
                q2 += bj * ks[j, 6]
    n0, n1, n2, n3 = y0 + h * s0, y1 + h * s1, y2 + h * s2, y3 + h * s3
    set_row(ks, N_STAGES, stance_rhs(p, n0, n1, n2, n3))
    return n0, n1, n2, n3, h * q0, h * q1, h * q2


@inline_kernel
def error_norm(ks: Array, y: Array, y_new: Array, h: float, rtol: float, atol: float) -> float:
    """Hairer's combined 5th/3rd-order error estimate of DOP853 (as in SciPy's DOP853)."""
    e5n = e3n = 0.0
    for i in range(4):
        scale = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        e5 = e3 = 0.0
        for j in range(N_ROWS):
            e5 += TAB_E5[j] * ks[j, i]
            e3 += TAB_E3[j] * ks[j, i]
        e5n += (e5 / scale) ** 2
        e3n += (e3 / scale) ** 2
    if e5n == 0.0 and e3n == 0.0:
        return 0.0
    return abs(h) * e5n / math.sqrt((e5n + 0.01 * e3n) * 4.0)
