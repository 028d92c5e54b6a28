"""Per-sample quantities that depend on the step a sample belongs to: the stance frame's world x
(reconstructed from the samples), E, the hip work since the step's first sample, Eq. (31), (32).

:class:`walker_analysis.steps.StepTracker` computes the same numbers for the latest sample, with
the same arithmetic (the node publishes them on ``analysis/scalars``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from walker_analysis import virtual_gravity as vg
from walker_analysis.samples import Array, JointSamples
from walker_analysis.strikes import detect_strikes, extrapolate, guard_strike_time, stance_advance
from walker_sim.model import WalkerModel


@dataclass(frozen=True)
class Running:
    """Per-sample quantities that depend on the step a sample belongs to."""

    step_index: NDArray[np.intp]  # -1 before the first detected heel strike
    x_offset: Array  # world x of the stance frame's origin [m] (reconstructed from the samples)
    energy: Array  # E (Eq. 2) with the slope's potential in world x [J]
    hip_work: Array  # int theta_H' u_H dt since the step's first sample [J]
    energy_restored: Array  # Eq. (32): E(step's first sample) + hip_work [J]
    virtual_ankle_work: Array  # Eq. (31) since the step's first sample [J]


def strike_advances(model: WalkerModel, samples: JointSamples, indices: Sequence[int]) -> list[float]:
    """Stance-frame advance at each strike, from the guard-extrapolated pre-impact state.

    Only the samples are used (never the heel_strike events), so the node, which cannot wait for
    an event before publishing, reconstructs the same world x as the offline analysis.
    """
    out: list[float] = []
    for k in indices:
        row = samples.row(k - 1)
        ts = guard_strike_time(model, row, float(samples.t[k]), float(samples.u1[k]), float(samples.u2[k]))
        pre = extrapolate(model, *row[1:5], float(samples.u1[k]), float(samples.u2[k]), ts - row[0])
        out.append(stance_advance(model, pre[0], pre[1]))
    return out


def running_quantities(model: WalkerModel, samples: JointSamples, x_offset0: float = 0.0) -> Running:
    """Eq. (31), Eq. (32), E and the stance frame's world x for every sample."""
    n = len(samples)
    idx = [int(k) for k in detect_strikes(samples.theta1, samples.theta_h)]
    adv = strike_advances(model, samples, idx)
    step_index = np.full(n, -1, dtype=np.intp)
    x_offset = np.full(n, x_offset0)
    starts = [0, *idx]
    offset = x_offset0
    for i, k in enumerate(idx):
        step_index[k:] = i
        offset = offset + adv[i]
        x_offset[k:] = offset
    t2, d2 = samples.theta2, samples.dtheta2
    energy = vg.mechanical_energy(model, samples.theta1, t2, samples.dtheta1, d2, x_offset)
    inc = np.zeros(n)
    if n > 1:
        inc[1:] = samples.u2[1:] * np.diff(samples.theta_h)
    hip_work = np.zeros(n)
    theta1_start = np.empty(n)
    e_start = np.empty(n)
    for s, e in zip(starts, [*idx, n], strict=True):
        if e <= s:
            continue
        seg = inc[s:e].copy()
        seg[0] = 0.0
        hip_work[s:e] = np.cumsum(seg)
        theta1_start[s:e] = samples.theta1[s]
        e_start[s:e] = energy[s]
    virtual = (
        vg.rolling_ankle_work(model, samples.theta1, theta1_start)
        if model.params.radius > 0.0
        else np.zeros(n)
    )
    return Running(step_index, x_offset, energy, hip_work, vg.energy_restoration(e_start, hip_work), virtual)
