"""Heel strikes in sampled joint states: detection, timing (exact event or guard zero) and the
states extrapolated to the strike (see :mod:`walker_analysis.steps` for the conventions)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker_analysis import virtual_gravity as vg
from walker_analysis.samples import Array, JointSamples
from walker_sim.model import WalkerModel


# --- heel strikes --------------------------------------------------------------------------------
def detect_strikes(theta1: Array, theta_h: Array) -> NDArray[np.intp]:
    """Indices k of the first sample after each heel strike (theta1 and theta_H jump from + to -)."""
    if len(theta1) < 2:
        return np.zeros(0, dtype=np.intp)
    jump = (theta1[:-1] > 0.0) & (theta1[1:] < 0.0) & (theta_h[:-1] > 0.0) & (theta_h[1:] < 0.0)
    return np.flatnonzero(jump).astype(np.intp) + 1


def is_strike(theta1_prev: float, theta_h_prev: float, theta1: float, theta_h: float) -> bool:
    """The scalar test of :func:`detect_strikes` between two consecutive samples."""
    return theta1_prev > 0.0 and theta1 < 0.0 and theta_h_prev > 0.0 and theta_h < 0.0


def guard_strike_time(model: WalkerModel, prev: Sequence[float], t: float, u1: float, u2: float) -> float:
    """The zero of the guard g = theta1 + theta2 = 2 theta1 - theta_H after sample ``prev``
    (t, theta1, theta_H, theta1', theta_H', ...), the torques (u1, u2) held until the next sample at t.

    Second order: g + g' tau + g'' tau^2 / 2 = 0 with g'' from Eq. (1)/(21), one Newton step from
    the linear estimate (error O(tau^3): nanoseconds at 500 Hz), clamped into the tick.
    """
    t_prev, t1, th, d1, dh = prev[0], prev[1], prev[2], prev[3], prev[4]
    g = 2.0 * t1 - th
    rate = 2.0 * d1 - dh
    span = t - t_prev
    if not rate > 0.0:
        return t_prev + 0.5 * span
    ua = float(vg.applied_ankle_torque(model, t1, u1))
    dd1, dd2 = vg.accelerations(model, t1, t1 - th, d1, d1 - dh, ua, u2)
    acc = float(dd1) + float(dd2)  # g'' = theta1'' + theta2''
    tau = -g / rate
    slope = rate + acc * tau
    if slope > 0.0:
        tau = tau - (g + rate * tau + 0.5 * acc * tau * tau) / slope
    return t_prev + min(max(tau, 0.0), span)


def match_strike_time(t_prev: float, t: float, times: Sequence[float] | Array) -> float | None:
    """The exact heel-strike time in (t_prev, t], if the simulator reported one."""
    arr = np.asarray(times, dtype=np.float64)
    if arr.size == 0:
        return None
    i = int(np.searchsorted(arr, t_prev, side="right"))
    if i < arr.size and arr[i] <= t:
        return float(arr[i])
    return None


# --- extrapolation to the strike ------------------------------------------------------------------
def extrapolate(
    model: WalkerModel, theta1: float, theta_h: float, d1: float, dh: float, u1: float, u2: float, tau: float
) -> tuple[float, float, float, float]:
    """[theta1, theta2, theta1', theta2'] at t + tau: second-order Taylor step with Eq. (1)/(21)."""
    t2, d2 = theta1 - theta_h, d1 - dh
    ua = float(vg.applied_ankle_torque(model, theta1, u1))
    dd1, dd2 = vg.accelerations(model, theta1, t2, d1, d2, ua, u2)
    a1, a2 = float(dd1), float(dd2)
    return (
        theta1 + d1 * tau + 0.5 * a1 * tau * tau,
        t2 + d2 * tau + 0.5 * a2 * tau * tau,
        d1 + a1 * tau,
        d2 + a2 * tau,
    )


def stance_advance(model: WalkerModel, theta1: float, theta2: float) -> float:
    """How far the stance frame's origin moves at a heel strike from (theta1, theta2) (impact.py)."""
    R = model.R
    return float(R * (theta1 - theta2) + (model.l - R) * (np.sin(theta1) - np.sin(theta2)))


@dataclass(frozen=True)
class Strike:
    """A heel strike found in the samples: ``index`` is the first sample after it."""

    index: int
    time: float
    exact: bool


def find_strikes(
    model: WalkerModel, samples: JointSamples, strike_times: Sequence[float] | Array = ()
) -> list[Strike]:
    """Heel strikes in the samples, timed exactly where the simulator reported them."""
    times = np.sort(np.asarray(strike_times, dtype=np.float64))
    out: list[Strike] = []
    for k in detect_strikes(samples.theta1, samples.theta_h):
        k = int(k)
        t_prev, t_k = float(samples.t[k - 1]), float(samples.t[k])
        exact = match_strike_time(t_prev, t_k, times)
        if exact is not None:
            out.append(Strike(k, exact, True))
        else:
            row = samples.row(k - 1)
            ts = guard_strike_time(model, row, t_k, float(samples.u1[k]), float(samples.u2[k]))
            out.append(Strike(k, ts, False))
    return out
