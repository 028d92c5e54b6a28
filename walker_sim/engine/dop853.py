"""Adaptive DOP853 of the stance phase with exact heel-strike location, as kernels.

The project's integrator (Hairer's DOP853 with its combined 5th/3rd-order error estimate), with
the input powers as quadrature channels: |p| (Eq. 25) is kinked where a joint's power changes
sign, so a step in which a power changes sign is split at the zero and |p| is the sum of the
absolute signed integrals of the pieces. The heel-strike guard theta1 + theta2 = 0 (upward
crossing, armed once theta1 > 0) is located by re-taking one DOP853 step of length tau from the
start of the step in which it changed sign and solving guard(step(tau)) = 0 by safeguarded
Newton, so the located time is exact up to the local error (far below 1e-9 s).

The right-hand side is the module-level ``stance_rhs`` (looked up at call time, so the
interpreted reference, NUMBA_DISABLE_JIT=1, can swap in a closed-form test problem).
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim.engine.dynamics import stance_rhs
from walker_sim.engine.laws import law_torque
from walker_sim.engine.layout import (
    ATOL,
    FAIL_ON_BACKWARD,
    FAIL_ON_SATURATION,
    FALL,
    FALL_HEIGHT,
    GROUND_STEP,
    MAX_INTEGRATION_STEPS,
    MAX_LEG_ANGLE,
    MAX_STEP,
    RISER,
    RTOL,
    SINGULARITY,
    STALLED,
    TOO_MANY_STEPS,
    TRAJECTORY_FULL,
    UNDERFLOW,
    Array,
    L,
    R,
    inline_kernel,
    kernel,
)
from walker_sim.engine.layout import BACKWARD as _BACKWARD
from walker_sim.engine.quadrature import abs_power_integral, needs_quadrature, power_root
from walker_sim.engine.rk_step import (
    BETA,
    EXPO1,
    FAC_MAX,
    FAC_MIN,
    MIN_FACTOR,
    N_ROWS,
    N_STAGES,
    SAFETY,
    TAB_C,
    dop853_step,
    error_norm,
    initial_step,
    set_row,
)
from walker_sim.engine.trig import sincos

__all__ = [
    "N_ROWS",
    "N_STAGES",
    "TAB_C",
    "dop853_step",
    "error_norm",
    "power_root",
    "set_row",
]

# Event modes: the heel-strike guard theta1 + theta2 = 0 armed once theta1 > 0 (the walker),
# unarmed, or none; midstance (theta1 crossing 0 upwards); and the ground-step guard
# -((l - R)(cos theta1 - cos theta2) + h) of walker_sim.disturbances, unarmed (the second stage
# of a step down) or armed once the swing foot is ahead (theta1 > 0, theta2 < theta1: a step up).
EVENT_NONE = 0
EVENT_ARMED = 1
EVENT_UNARMED = 2
EVENT_MIDSTANCE = 3
EVENT_STEP_DOWN = 4
EVENT_STEP_UP = 5

# integrate() status
REACHED_END = 0
EVENT = 1
STOPPED = 2  # the watch found a failure
# result slots of integrate(): t, y (4), quad (3), steps, h_guess, failure kind, saturated
RES_T = 0
RES_Y = 1
RES_QUAD = 5
RES_STEPS = 8
RES_H = 9
RES_KIND = 10
RES_SATURATED = 11
RES_ACCEPTED = 12  # accepted points watched so far in this walking step (in and out)
RES_REJECTED = 13  # trial steps rejected by the error control in this call
RES_SIZE = 14

# Attempted steps (accepted + rejected) of one integrate() call before it gives up and returns
# TOO_MANY_STEPS: Hairer's NMAX (IDID = -2, "larger nmax is needed") at his default. Without it an
# unwatched integration (the simulator's tick, the Python API's integrate) had no bound: dynamics
# that meet the tolerance only with tiny steps that never underflow (a 1 g leg at b = 0.01 m under
# a held 1e6 N m) took a minute of CPU for one 2 ms tick; now 0.1 s. Measured maxima of one call
# over normal runs (2026-12-25): walker gait and simulate --steps 300 of every controller and feet
# 706; 50 x 50 basins (uvpdw, ctr, passive; falling cells included) 3,801; robustness 3,379;
# sweep 1,450; 3000 ticks at 500 Hz 3, ticks of 1 s (1 Hz, after a fall too) 112.
MAX_ATTEMPTED_STEPS = 100_000
# A watched walking step is ended by its own check, STALLED after p[MAX_INTEGRATION_STEPS]
# accepted points (a failure the caller handles: a fall, or the sampled re-run of stall_tick),
# which must come first: the cap is at least this many attempts per accepted point it allows
# (walker_sim.integration_errors.attempt_cap says the same). Measured: steps that stall at the
# default 20,000 (fail_on_saturation False, stall_tick 0; uvpdw and ctr, torque limits 20 to
# 1e4 N m) take up to 76,521 attempts, 3.8 per accepted point. The tick's array has no such limit.
ATTEMPTS_PER_WATCHED_POINT = 10


@inline_kernel
def event_value(p: Array, mode: int, y0: float, y1: float) -> float:
    """The event function of ``mode``: it crosses 0 upwards at the event."""
    if mode == EVENT_MIDSTANCE:
        return y0
    if mode >= EVENT_STEP_DOWN:  # EVENT_STEP_DOWN, EVENT_STEP_UP
        v: float = -((p[L] - p[R]) * (math.cos(y0) - math.cos(y1)) + p[GROUND_STEP])
        return v
    return y0 + y1


@inline_kernel
def event_rate(p: Array, mode: int, y0: float, y1: float, dy0: float, dy1: float) -> float:
    """d/dt of :func:`event_value`, for Newton's method in the event location."""
    if mode == EVENT_MIDSTANCE:
        return dy0
    if mode >= EVENT_STEP_DOWN:  # EVENT_STEP_DOWN, EVENT_STEP_UP
        v: float = -(p[L] - p[R]) * (-math.sin(y0) * dy0 + math.sin(y1) * dy1)
        return v
    return dy0 + dy1


@inline_kernel
def event_armed(mode: int, y0: float, y1: float) -> bool:
    """Whether an upward crossing of :func:`event_value` counts. The heel strike, theta1 + theta2
    = 0, is where the swing foot's lowest point, (l - R)(cos theta1 - cos theta2) high, touches the
    ground with the swing foot ahead; theta1 = theta2, the legs passing at midstance, is where a
    rigid compass gait's swing foot scuffs through the ground, which this model ignores as Goswami's
    and Drake's compass gaits do (a real walker folds its knee): so the strike is armed only once
    theta1 > 0. A step up is armed with the swing foot ahead of the stance foot as well."""
    if mode == EVENT_ARMED:
        return y0 > 0.0
    if mode == EVENT_STEP_UP:
        return y0 > 0.0 and y1 < y0
    return True


@inline_kernel
def hermite_root(g0: float, g1: float, d0: float, d1: float) -> float:
    """s in [0, 1] where the cubic Hermite interpolant of an event function (values g0 < 0 <= g1
    and time derivatives times h, d0 and d1, at the ends of a step) vanishes: the start of the
    event location, O(h^4) from the root instead of the secant's O(h^2)."""
    s = -g0 / (g1 - g0)
    for _ in range(8):
        s2 = s * s
        s3 = s2 * s
        v = (2.0 * s3 - 3.0 * s2 + 1.0) * g0 + (s3 - 2.0 * s2 + s) * d0
        v += (3.0 * s2 - 2.0 * s3) * g1 + (s3 - s2) * d1
        dv = (6.0 * s2 - 6.0 * s) * (g0 - g1) + (3.0 * s2 - 4.0 * s + 1.0) * d0 + (3.0 * s2 - 2.0 * s) * d1
        if dv == 0.0 or not math.isfinite(dv):
            break
        nxt = s - v / dv
        if not 0.0 < nxt < 1.0:
            break
        if abs(nxt - s) < 1e-15:
            s = nxt
            break
        s = nxt
    return s


# Newton's last correction: once it is below this [s], it is applied to the step already taken
# as a first-order Taylor step (state, powers) instead of re-taking the step; the neglected
# second-order term, dt^2 |y''| / 2 < 1e-17, is below the rounding of the state.
LOCATE_TOL = 1e-9


@kernel
def locate(
    p: Array,
    mode: int,
    y: Array,
    k: Array,
    h: float,
    g_lo: float,
    g_hi: float,
    use_rate: bool,
    ks: Array,
    y_ev: Array,
    rate_lo: float,
    rate_hi: float,
    quad: bool,
) -> tuple[float, float, float, float]:
    """Solve event(step(y, tau)) = 0 for tau in (0, h]: Newton, bracketed by bisection, from the
    root of the cubic Hermite interpolant of the event over the step (its rates at the ends:
    rate_lo, rate_hi; NaN for the secant).

    The located state goes to y_ev, the stages of the step of length tau to ks; returns
    (tau, the three power channels over it)."""
    lo, hi = 0.0, h
    if use_rate and math.isfinite(rate_lo) and math.isfinite(rate_hi):
        tau = h * hermite_root(g_lo, g_hi, h * rate_lo, h * rate_hi)
    else:
        tau = h * (-g_lo) / (g_hi - g_lo)
    done = -1.0
    q = (0.0, 0.0, 0.0)
    for _ in range(60):
        st = dop853_step(p, y[0], y[1], y[2], y[3], k, tau, ks, quad)
        q = (st[4], st[5], st[6])
        for i in range(4):
            y_ev[i] = st[i]
        done = tau
        g = event_value(p, mode, st[0], st[1])
        if g < 0.0:
            lo = tau
        else:
            hi = tau
        if abs(g) < 1e-15 or hi - lo < 1e-13:
            break
        rate = event_rate(p, mode, st[0], st[1], ks[N_STAGES, 0], ks[N_STAGES, 1]) if use_rate else 0.0
        step = -g / rate if rate != 0.0 else 0.5 * (hi - lo)
        if rate != 0.0 and abs(step) < LOCATE_TOL:
            for i in range(4):
                y_ev[i] += step * ks[N_STAGES, i]
            if quad:
                q = (
                    q[0] + step * ks[N_STAGES, 4],
                    q[1] + step * ks[N_STAGES, 5],
                    q[2] + step * ks[N_STAGES, 6],
                )
            tau += step
            done = tau
            break
        nxt = tau + step
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - tau) < 1e-14:
            tau = nxt
            break
        tau = nxt
    if done != tau:
        st = dop853_step(p, y[0], y[1], y[2], y[3], k, tau, ks, quad)
        q = (st[4], st[5], st[6])
        for i in range(4):
            y_ev[i] = st[i]
    return tau, q[0], q[1], q[2]


@inline_kernel
def watch(p: Array, y0: float, y1: float, y2: float, y3: float, accepted: int) -> tuple[int, bool]:
    """simulate_step's check at the ``accepted``-th accepted point of the walking step:
    (failure code or 0, torque limit hit)."""
    if accepted > p[MAX_INTEGRATION_STEPS]:
        return STALLED, False
    saturated = law_torque(p, y0, y1, y2, y3)[2]
    if saturated and p[FAIL_ON_SATURATION] != 0.0:
        return SINGULARITY, True
    hip_z = p[R] + (p[L] - p[R]) * sincos(y0)[1]
    if hip_z < p[FALL_HEIGHT] * p[L] or abs(y0) > p[MAX_LEG_ANGLE]:
        return FALL, saturated
    if y2 <= 0.0 and p[FAIL_ON_BACKWARD] != 0.0:
        return _BACKWARD, saturated
    if p[GROUND_STEP] < 0.0 and y0 > 0.0 and y0 + y1 >= 0.0:  # a step up's riser hit
        return RISER, saturated
    return 0, saturated


@inline_kernel
def record(traj: Array, n_traj: int, t: float, y0: float, y1: float, y2: float, y3: float) -> int:
    """Append (t, y) to the trajectory buffer; the count, or -1 when it is full."""
    if n_traj < 0 or n_traj >= traj.shape[0]:
        return -1
    traj[n_traj, 0] = t
    traj[n_traj, 1] = y0
    traj[n_traj, 2] = y1
    traj[n_traj, 3] = y2
    traj[n_traj, 4] = y3
    return n_traj + 1


@kernel
def integrate(
    p: Array,
    t0: float,
    y_start: Array,
    t_end: float,
    h_guess: float,
    event_mode: int,
    use_rate: bool,
    watching: bool,
    traj: Array,
    n_traj: int,
    res: Array,
) -> tuple[int, int]:
    """Integrate from (t0, y_start) to t_end, stopping exactly at the first event crossing.

    With ``watching``, the walker is checked at every accepted point (law at its torque limit,
    fall, stance leg backwards) and the integration stops at a failure; with a non-empty
    ``traj`` (rows t, theta1, theta2, dtheta1, dtheta2) the accepted points are recorded after
    its first ``n_traj`` rows (the caller records the start). Fills ``res`` (RES_*) and returns
    (status, points recorded). With ``watching``, res[RES_ACCEPTED] carries the count of accepted
    points of the walking step in and out (the caller zeroes it at the step's start).
    Returns (status, points recorded):
    status REACHED_END, EVENT, STOPPED (res[RES_KIND] the failure), UNDERFLOW, TOO_MANY_STEPS
    (more than MAX_ATTEMPTED_STEPS steps attempted, or ATTEMPTS_PER_WATCHED_POINT per point
    p[MAX_INTEGRATION_STEPS] allows if more; res[RES_STEPS], res[RES_REJECTED] their split) or
    TRAJECTORY_FULL. On UNDERFLOW and TOO_MANY_STEPS, res[RES_T], res[RES_Y] are the last accepted
    point and res[RES_H] the call's first trial step.
    """
    rtol, atol, max_step = p[RTOL], p[ATOL], p[MAX_STEP]
    ks = np.empty((N_ROWS, 7))
    ks_ev = np.empty((N_ROWS, 7))
    scratch = np.empty((N_ROWS, 7))
    y = y_start.copy()
    y_new = np.empty(4)
    y_ev = np.empty(4)
    k = np.empty(7)
    d = stance_rhs(p, y[0], y[1], y[2], y[3])
    for c in range(7):
        k[c] = d[c]
    t = t0
    # h_guess <= 0: a fresh integration, its first step from Hairer's estimate
    h = min(h_guess, max_step) if h_guess > 0.0 else initial_step(p, y, k, rtol, atol, max_step)
    h_start = h
    err_old = 1e-4
    rejected = False
    steps = 0
    n_rejected = 0
    w0 = w1 = w2 = 0.0
    saturated = False
    g_old = event_value(p, event_mode, y[0], y[1]) if event_mode != EVENT_NONE else 0.0
    rate_old = event_rate(p, event_mode, y[0], y[1], k[0], k[1]) if event_mode != EVENT_NONE else 0.0
    quad = needs_quadrature(p)
    res[RES_KIND] = 0.0
    accepted = int(res[RES_ACCEPTED]) if watching else 0
    n_max = MAX_ATTEMPTED_STEPS  # Hairer's NMAX, or more for a watched step's STALLED to come first
    if ATTEMPTS_PER_WATCHED_POINT * p[MAX_INTEGRATION_STEPS] > n_max:
        n_max = int(min(ATTEMPTS_PER_WATCHED_POINT * p[MAX_INTEGRATION_STEPS], 1e18))
    while t < t_end:
        if steps + n_rejected >= n_max:  # Hairer's NMAX: where it stopped, as UNDERFLOW
            res[RES_T] = t
            for i in range(4):
                res[RES_Y + i] = y[i]
            res[RES_STEPS] = steps
            res[RES_REJECTED] = n_rejected
            res[RES_H] = h_start
            return TOO_MANY_STEPS, n_traj
        h = min(h, t_end - t)
        last = h >= t_end - t
        st = dop853_step(p, y[0], y[1], y[2], y[3], k, h, ks, quad)
        for i in range(4):
            y_new[i] = st[i]
        err = error_norm(ks, y, y_new, h, rtol, atol)
        fac11 = err**EXPO1 if math.isfinite(err) else 0.0
        if err > 1.0 or not math.isfinite(err):
            h = h * MIN_FACTOR if not math.isfinite(err) else h / min(1.0 / FAC_MIN, fac11 / SAFETY)
            rejected = True
            n_rejected += 1
            if not h >= 1e-14:  # also a nan step
                res[RES_T] = t
                for i in range(4):
                    res[RES_Y + i] = y[i]
                res[RES_H] = h_start
                return UNDERFLOW, n_traj
            continue
        steps += 1
        # the next step: h / fac, the PI controller of Hairer's DOP853 (rk_step)
        fac = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, fac11 / err_old**BETA / SAFETY))
        factor = 1.0 / fac
        err_old = max(err, 1e-4)
        if rejected:
            factor = min(factor, 1.0)
            rejected = False
        if event_mode != EVENT_NONE:
            g_new = event_value(p, event_mode, y_new[0], y_new[1])
            if g_old < 0.0 <= g_new and event_armed(event_mode, y_new[0], y_new[1]):
                rate_new = event_rate(p, event_mode, y_new[0], y_new[1], ks[N_STAGES, 0], ks[N_STAGES, 1])
                tau, e0, e1, e2 = locate(
                    p, event_mode, y, k, h, g_old, g_new, use_rate, ks_ev, y_ev, rate_old, rate_new, quad
                )
                if quad:
                    w0 += abs_power_integral(p, y, k, tau, ks_ev, e0, e1, scratch)
                w1 = w1 + e0 + e1  # (w1 + e0) + e1, as the reference sums it
                w2 += e2
                res[RES_T] = t + tau
                for i in range(4):
                    res[RES_Y + i] = y_ev[i]
                res[RES_QUAD] = w0
                res[RES_QUAD + 1] = w1
                res[RES_QUAD + 2] = w2
                res[RES_STEPS] = steps
                res[RES_REJECTED] = n_rejected
                res[RES_H] = h
                status = EVENT
                if n_traj > 0:
                    n_traj = record(traj, n_traj, t + tau, y_ev[0], y_ev[1], y_ev[2], y_ev[3])
                    if n_traj < 0:
                        return TRAJECTORY_FULL, -1
                if watching:
                    accepted += 1
                    res[RES_ACCEPTED] = accepted
                    kind, sat = watch(p, y_ev[0], y_ev[1], y_ev[2], y_ev[3], accepted)
                    saturated = saturated or sat
                    if kind != 0:
                        res[RES_KIND] = kind
                        status = STOPPED
                res[RES_SATURATED] = 1.0 if saturated else 0.0
                return status, n_traj
            g_old = g_new
            rate_old = event_rate(p, event_mode, y_new[0], y_new[1], ks[N_STAGES, 0], ks[N_STAGES, 1])
        if quad:
            w0 += abs_power_integral(p, y, k, h, ks, st[4], st[5], scratch)
        w1 += st[4] + st[5]
        w2 += st[6]
        t = t_end if last else t + h
        for i in range(4):
            y[i] = y_new[i]
        for c in range(7):
            k[c] = ks[N_STAGES, c]
        h = min(h * factor, max_step)
        if n_traj > 0:
            n_traj = record(traj, n_traj, t, y[0], y[1], y[2], y[3])
            if n_traj < 0:
                return TRAJECTORY_FULL, -1
        if watching:
            accepted += 1
            kind, sat = watch(p, y[0], y[1], y[2], y[3], accepted)
            saturated = saturated or sat
            if kind != 0:
                res[RES_KIND] = kind
                break
    res[RES_T] = t
    for i in range(4):
        res[RES_Y + i] = y[i]
    res[RES_QUAD] = w0
    res[RES_QUAD + 1] = w1
    res[RES_QUAD + 2] = w2
    res[RES_STEPS] = steps
    res[RES_REJECTED] = n_rejected
    res[RES_H] = h
    res[RES_SATURATED] = 1.0 if saturated else 0.0
    res[RES_ACCEPTED] = accepted
    return (STOPPED if res[RES_KIND] != 0.0 else REACHED_END), n_traj
