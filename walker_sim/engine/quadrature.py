"""The integral of |p| over a DOP853 step (Eq. 25): |p| is kinked where a joint's power changes
sign, so a step in which a power changes sign is split at the zero (located on the re-taken step)
and |p| is the sum of the absolute signed integrals of the pieces.
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim.engine.layout import (
    FEET,
    FEET_VIRTUAL_FLAT,
    LAW,
    LAW_PASSIVE,
    Array,
    inline_kernel,
    kernel,
)
from walker_sim.engine.rk_step import N_ROWS, N_STAGES, TAB_C, dop853_step


@inline_kernel
def needs_quadrature(p: Array) -> bool:
    """Whether any power channel can be non-zero: not for the passive law on feet without the
    virtual ankle (every stage's powers are then exactly 0, and so are the step's |p|, p and
    virtual-ankle integrals, which the integration then skips)."""
    return not (p[LAW] == LAW_PASSIVE and p[FEET] != FEET_VIRTUAL_FLAT)


@kernel
def power_root(p: Array, y: Array, k: Array, ch: int, lo: float, hi: float, scratch: Array) -> float:
    """tau in [lo, hi] where power channel ch vanishes on the re-stepped solution; NaN if none."""
    # bool(): a non-literal flag, as walker_sim.engine.dop853 passes it, so the DOP853 step is
    # typed (and compiled) once; a literal True compiles it again (about a minute).
    quad = bool(True)  # noqa: UP018
    a, b = lo, hi
    if a > 0.0:
        dop853_step(p, y[0], y[1], y[2], y[3], k, a, scratch, quad)
        fa = scratch[N_STAGES, ch]
    else:
        fa = k[ch]
    if b > 0.0:
        dop853_step(p, y[0], y[1], y[2], y[3], k, b, scratch, quad)
        fb = scratch[N_STAGES, ch]
    else:
        fb = k[ch]
    if fa * fb > 0.0:
        return math.nan
    side = 0
    c = a
    for _ in range(100):  # Illinois: regula falsi that halves a stuck end's value; bracketed
        c_prev = c
        c = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if c > 0.0:
            dop853_step(p, y[0], y[1], y[2], y[3], k, c, scratch, quad)
            fc = scratch[N_STAGES, ch]
        else:
            fc = k[ch]
        if fc == 0.0 or abs(c - c_prev) < 1e-14 or b - a < 1e-13:
            break
        if fc * fb > 0.0:
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
        else:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
    return c


@kernel
def abs_power_integral(
    p: Array, y: Array, k: Array, h: float, ks: Array, dq0: float, dq1: float, scratch: Array
) -> float:
    """int_0^h |p_ankle| + |p_hip| dt over one step, split at the powers' zeros."""
    quad = bool(True)  # noqa: UP018 (non-literal: see power_root)
    total = 0.0
    for ch in (4, 5):
        signed = dq0 if ch == 4 else dq1
        lo = hi = ks[0, ch]
        for r in range(N_ROWS):
            v = ks[r, ch]
            if v < lo:
                lo = v
            elif v > hi:
                hi = v
        if lo >= 0.0 or hi <= 0.0:  # one sign throughout the step (the common case): no kink
            total += abs(signed)
            continue
        # the stage values sorted by (node, value), as Python sorts the pairs (allocated only
        # here: the common case above must not pay for it)
        cs = np.empty(N_ROWS)
        vs = np.empty(N_ROWS)
        roots = np.empty(N_ROWS)
        for r in range(N_ROWS):
            c, v = TAB_C[r], ks[r, ch]
            i = r
            while i > 0 and (cs[i - 1] > c or (cs[i - 1] == c and vs[i - 1] > v)):
                cs[i] = cs[i - 1]
                vs[i] = vs[i - 1]
                i -= 1
            cs[i] = c
            vs[i] = v
        n_roots = 0
        n_brackets = 0
        for r in range(N_ROWS - 1):
            ca, va, cb, vb = cs[r], vs[r], cs[r + 1], vs[r + 1]
            if va * vb < 0.0 and cb > ca:
                n_brackets += 1
                root = power_root(p, y, k, ch, ca * h, cb * h, scratch)
                if not math.isnan(root):
                    i = n_roots
                    while i > 0 and roots[i - 1] > root:
                        roots[i] = roots[i - 1]
                        i -= 1
                    roots[i] = root
                    n_roots += 1
        if n_brackets == 0:
            total += abs(signed)
            continue
        prev_tau, prev_int = 0.0, 0.0
        for r in range(n_roots + 1):
            tau = roots[r] if r < n_roots else h
            if tau == h:
                integral = signed
            else:
                qd = dop853_step(p, y[0], y[1], y[2], y[3], k, tau, scratch, quad)
                integral = qd[ch]  # (y_new (4), q_ankle, q_hip, q_virtual): ch 4, 5 -> index 4, 5
            if tau > prev_tau:
                total += abs(integral - prev_int)
            prev_tau, prev_int = tau, integral
    return total
