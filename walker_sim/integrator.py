"""Adaptive DOP853 integration of the stance phase with exact event location.

Why DOP853: the stance dynamics are smooth, so an 8th-order method takes a few dozen steps per
walking step at tolerances of 1e-11, which is what pure Python can afford. The state is a plain
4-tuple of floats and the stage loop is unrolled over the four components: no per-call
allocation beyond the tuples themselves, and no numpy on the hot path.

The input powers ride along as quadrature channels with the method's own weights. |p| (Eq. 25)
is kinked where a joint's power changes sign, which would spoil that order; so a step in which a
power changes sign is split at the zero (located like an event) and |p| is the sum of the absolute
signed integrals of the pieces, each smooth.

Events (the heel-strike guard) are located by re-taking a single DOP853 step of length tau from
the start of the step in which the guard changed sign, solving guard(step(tau)) = 0 with a
safeguarded Newton iteration (guard' from the state derivative). The located time is exact up
to the integrator's local error, far below 1e-9 s.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

from walker_sim._dop853_tableau import A_ROWS, E3, E5, B, C

State4 = tuple[float, float, float, float]
# rhs(theta1, theta2, dtheta1, dtheta2) -> (theta', theta'', p_ankle, p_hip, p_virtual): the state
# derivative plus three signed powers integrated alongside by the same quadrature.
Deriv = tuple[float, float, float, float, float, float, float]
Rhs4 = Callable[[float, float, float, float], Deriv]
# dop853_step's quadrature: (int p_ankle, int p_hip, int p_virtual) over the step;
# IntegrationResult.quad: (int |p_ankle| + |p_hip| (Eq. 25), int p_ankle + p_hip (Eq. 3), int p_virtual).
Quad = tuple[float, float, float]
# An event: value(y) and its time derivative value'(y, dy) (for Newton). Crossing from - to +.
EventValue = Callable[[State4], float]
EventRate = Callable[[State4, Deriv], float]
EventArmed = Callable[[State4], bool]

_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ORDER_EXP = -1.0 / 8.0  # error ~ h^8 for the 7th-order embedded estimate combination
_STAGES = tuple(zip(C[1:], A_ROWS[1:], strict=True))


@dataclass(frozen=True)
class Tolerances:
    """Mixed absolute/relative local error tolerance per step."""

    rtol: float = 1e-11
    atol: float = 1e-11
    max_step: float = 0.05


def dop853_step(rhs: Rhs4, y: State4, k0: Deriv, h: float) -> tuple[State4, Deriv, list[Deriv], Quad]:
    """One DOP853 step of size h from y with k0 = rhs(y).

    Returns (y_new, rhs(y_new), stages, quadrature): the quadrature integrates the three power
    channels over the step with the method's own weights (8th order for smooth integrands).
    """
    y0, y1, y2, y3 = y
    ks: list[Deriv] = [k0]
    for _c, row in _STAGES:
        s0 = s1 = s2 = s3 = 0.0
        for j, a in row:
            k = ks[j]
            s0 += a * k[0]
            s1 += a * k[1]
            s2 += a * k[2]
            s3 += a * k[3]
        ks.append(rhs(y0 + h * s0, y1 + h * s1, y2 + h * s2, y3 + h * s3))
    s0 = s1 = s2 = s3 = q0 = q1 = q2 = 0.0
    for bj, k in zip(B, ks, strict=True):
        if bj:
            s0 += bj * k[0]
            s1 += bj * k[1]
            s2 += bj * k[2]
            s3 += bj * k[3]
            q0 += bj * k[4]
            q1 += bj * k[5]
            q2 += bj * k[6]
    y_new = (y0 + h * s0, y1 + h * s1, y2 + h * s2, y3 + h * s3)
    k_new = rhs(*y_new)
    ks.append(k_new)
    return y_new, k_new, ks, (h * q0, h * q1, h * q2)


def error_norm(ks: list[Deriv], y: State4, y_new: State4, h: float, tol: Tolerances) -> float:
    """Hairer's combined 5th/3rd-order error estimate of DOP853 (as in SciPy's DOP853)."""
    e5n = e3n = 0.0
    for i in range(4):
        scale = tol.atol + tol.rtol * max(abs(y[i]), abs(y_new[i]))
        e5 = e3 = 0.0
        for k, w5, w3 in zip(ks, E5, E3, strict=True):
            e5 += w5 * k[i]
            e3 += w3 * k[i]
        e5n += (e5 / scale) ** 2
        e3n += (e3 / scale) ** 2
    if e5n == 0.0 and e3n == 0.0:
        return 0.0
    return abs(h) * e5n / math.sqrt((e5n + 0.01 * e3n) * 4.0)


_POWER_CHANNELS = (4, 5)


def _sign_brackets(ks: list[Deriv], ch: int) -> list[tuple[float, float]]:
    """Fractions (c_a, c_b) of the step between which channel ch changes sign, from the stages."""
    pts = sorted((c, k[ch]) for c, k in zip((*C, 1.0), ks, strict=True))
    out = []
    for (ca, va), (cb, vb) in itertools.pairwise(pts):
        if va * vb < 0.0 and cb > ca:
            out.append((ca, cb))
    return out


def _power_root(rhs: Rhs4, y: State4, k: Deriv, ch: int, lo: float, hi: float) -> float | None:
    """tau in [lo, hi] where power channel ch vanishes on the exact (re-stepped) solution."""

    def f(tau: float) -> float:
        return dop853_step(rhs, y, k, tau)[1][ch] if tau > 0.0 else k[ch]

    a, b = lo, hi
    fa, fb = f(a), f(b)
    if fa * fb > 0.0:
        return None
    side = 0
    c = a
    for _ in range(100):  # Illinois: regula falsi that halves a stuck end's value; bracketed
        c_prev = c
        c = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
        fc = f(c)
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


def abs_power_integral(rhs: Rhs4, y: State4, k: Deriv, h: float, ks: list[Deriv], dq: Quad) -> float:
    """int_0^h |p_ankle| + |p_hip| dt over one step, split at the powers' zeros."""
    total = 0.0
    for ch in _POWER_CHANNELS:
        signed = dq[ch - 4]
        lo = hi = ks[0][ch]
        for kk in ks:
            v = kk[ch]
            if v < lo:
                lo = v
            elif v > hi:
                hi = v
        if lo >= 0.0 or hi <= 0.0:  # one sign throughout the step (the common case): no kink
            total += abs(signed)
            continue
        brackets = _sign_brackets(ks, ch)
        if not brackets:
            total += abs(signed)
            continue
        roots = [r for a, b in brackets if (r := _power_root(rhs, y, k, ch, a * h, b * h)) is not None]
        prev_tau, prev_int = 0.0, 0.0
        for tau in [*sorted(roots), h]:
            integral = signed if tau == h else dop853_step(rhs, y, k, tau)[3][ch - 4]
            if tau > prev_tau:
                total += abs(integral - prev_int)
            prev_tau, prev_int = tau, integral
    return total


@dataclass
class IntegrationResult:
    """Where an integration stopped: at t_end, or at an event (then ``event`` is True)."""

    t: float
    y: State4
    event: bool
    steps: int
    quad: Quad  # the three power channels integrated from t0 to t


class Integrator:
    """Adaptive DOP853 with one optional event function, for a 4-dimensional state."""

    def __init__(self, tol: Tolerances | None = None) -> None:
        self.tol = tol or Tolerances()
        self.h_guess = 1e-3

    def integrate(
        self,
        rhs: Rhs4,
        t0: float,
        y: State4,
        t_end: float,
        event: EventValue | None = None,
        event_rate: EventRate | None = None,
        armed: EventArmed | None = None,
        on_step: Callable[[float, State4, Deriv], bool] | None = None,
    ) -> IntegrationResult:
        """Integrate from (t0, y) to t_end, stopping exactly at the first armed event crossing.

        ``on_step(t, y, dy)`` is called at every accepted point (including the final one), for
        step-wise bookkeeping such as detecting a fall; returning True stops the integration there.
        """
        tol = self.tol
        t = t0
        k = rhs(*y)
        h = min(self.h_guess, tol.max_step)
        steps = 0
        w0 = w1 = w2 = 0.0
        g_old = event(y) if event is not None else 0.0
        while t < t_end:
            h = min(h, t_end - t)
            last = h >= t_end - t
            y_new, k_new, ks, dq = dop853_step(rhs, y, k, h)
            err = error_norm(ks, y, y_new, h, tol)
            if err > 1.0 or not math.isfinite(err):
                factor = (
                    _MIN_FACTOR if not math.isfinite(err) else max(_MIN_FACTOR, _SAFETY * err**_ORDER_EXP)
                )
                h *= factor
                if h < 1e-14:
                    raise FloatingPointError(f"step size underflow at t={t:.9f} s, state={y}")
                continue
            steps += 1
            factor = _MAX_FACTOR if err == 0.0 else min(_MAX_FACTOR, _SAFETY * err**_ORDER_EXP)
            if event is not None:
                g_new = event(y_new)
                if g_old < 0.0 <= g_new and (armed is None or armed(y_new)):
                    tau, y_ev, dq, ks_ev = self._locate(rhs, y, k, h, g_old, g_new, event, event_rate)
                    quad = (
                        w0 + abs_power_integral(rhs, y, k, tau, ks_ev, dq),
                        w1 + dq[0] + dq[1],
                        w2 + dq[2],
                    )
                    if on_step is not None:
                        on_step(t + tau, y_ev, rhs(*y_ev))
                    self.h_guess = h
                    return IntegrationResult(t + tau, y_ev, True, steps, quad)
                g_old = g_new
            w0 += abs_power_integral(rhs, y, k, h, ks, dq)
            w1 += dq[0] + dq[1]
            w2 += dq[2]
            t = t_end if last else t + h
            y, k = y_new, k_new
            h = min(h * factor, tol.max_step)
            if on_step is not None and on_step(t, y, k):
                break
        self.h_guess = h
        return IntegrationResult(t, y, False, steps, (w0, w1, w2))

    @staticmethod
    def _locate(
        rhs: Rhs4,
        y: State4,
        k: Deriv,
        h: float,
        g_lo: float,
        g_hi: float,
        event: EventValue,
        event_rate: EventRate | None,
    ) -> tuple[float, State4, Quad, list[Deriv]]:
        """Solve event(step(y, tau)) = 0 for tau in (0, h]: Newton, bracketed by bisection."""
        lo, hi = 0.0, h
        tau = h * (-g_lo) / (g_hi - g_lo)
        y_tau, done, dq, ks = y, -1.0, (0.0, 0.0, 0.0), [k]
        for _ in range(60):
            y_tau, k_tau, ks, dq = dop853_step(rhs, y, k, tau)
            done = tau
            g = event(y_tau)
            if g < 0.0:
                lo = tau
            else:
                hi = tau
            if abs(g) < 1e-15 or hi - lo < 1e-13:
                break
            rate = event_rate(y_tau, k_tau) if event_rate is not None else 0.0
            step = -g / rate if rate != 0.0 else 0.5 * (hi - lo)
            nxt = tau + step
            if not lo < nxt < hi:
                nxt = 0.5 * (lo + hi)
            if abs(nxt - tau) < 1e-14:
                tau = nxt
                break
            tau = nxt
        if done != tau:
            y_tau, _, ks, dq = dop853_step(rhs, y, k, tau)
        return tau, y_tau, dq, ks
