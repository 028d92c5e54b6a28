"""What an animation shows, as arrays over sim time: the :class:`Track` of a run.

A track is built from joint-state samples (a bag's or an offline run's) plus the events beside
them: heel strikes (step count and per-step speed), controller spans and swaps, pushes. The
world positions follow the paper's geometry in the ground frame (x along the ground, z along its
normal): the stance frame's origin moves by the CoM advance at every heel strike (Eq. 33), the
CoM is Eq. (33) plus that offset, f_g is Eq. (4) (:mod:`walker_analysis.virtual_gravity`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker_analysis.animate.errors import AnimateError
from walker_analysis.steps import JointSamples, analyze_steps, find_strikes, running_quantities
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Swap:
    """A controller swap at sim time ``time`` [s]."""

    time: float
    before: str
    after: str


@dataclass(frozen=True)
class Push:
    """An external push at sim time ``time`` [s]; ``force`` [N] along (x, z) in the ground frame."""

    time: float
    force: tuple[float, float] = (0.0, 0.0)
    duration: float = 0.0
    label: str = "push"


@dataclass
class Track:
    """Per-sample world geometry of a run and its events (all times in sim seconds)."""

    params: WalkerParameters
    t: Array
    theta1: Array
    theta2: Array
    x_offset: Array  # world x of the stance frame's origin [m]
    com_x: Array  # world CoM [m] (Eq. 33 + x_offset)
    com_z: Array
    f_g_x: Array  # generalized virtual gravity at the CoM [N] (Eq. 4), NaN where unknown/singular
    f_g_z: Array
    strike_times: Array  # heel strikes [s], sorted
    step_speeds: Array  # speed of the step ending at strike_times[i] [m/s] (NaN: unknown)
    controllers: list[tuple[float, str]] = field(default_factory=list)  # (from time, active controller)
    swaps: list[Swap] = field(default_factory=list)
    pushes: list[Push] = field(default_factory=list)
    title: str = ""

    def __post_init__(self) -> None:
        n = len(self.t)
        if n < 2:
            raise AnimateError(f"{self.title or 'run'}: {n} joint-state sample(s); at least 2 are needed")
        if not np.all(np.diff(self.t) >= 0.0):
            raise AnimateError(f"{self.title or 'run'}: joint-state stamps are not in time order")

    @property
    def model(self) -> WalkerModel:
        return WalkerModel(self.params)

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def index_at(self, time: float) -> int:
        """The last sample at or before ``time`` (the first one before the start)."""
        k = int(np.searchsorted(self.t, time, side="right")) - 1
        return min(max(k, 0), len(self.t) - 1)

    def steps_at(self, time: float) -> int:
        """Heel strikes at or before ``time``."""
        return int(np.searchsorted(self.strike_times, time, side="right"))

    def speed_at(self, time: float) -> float:
        """The speed of the last step completed at ``time`` (NaN before the first one)."""
        k = self.steps_at(time)
        return float(self.step_speeds[k - 1]) if k > 0 else math.nan

    def controller_at(self, time: float) -> str:
        name = ""
        for t0, c in self.controllers:
            if t0 <= time:
                name = c
        return name


def track_from_samples(
    params: WalkerParameters,
    samples: JointSamples,
    strike_times: Sequence[float] = (),
    *,
    f_g: tuple[Array, Array, Array] | None = None,
    com: tuple[Array, Array, Array] | None = None,
    step_speeds: dict[float, float] | None = None,
    controllers: Sequence[tuple[float, str]] = (),
    swaps: Sequence[Swap] = (),
    pushes: Sequence[Push] = (),
    title: str = "",
) -> Track:
    """A track from joint-state samples.

    ``f_g``: recorded (t, f_g_x, f_g_z) to hold between its stamps (a bag's
    analysis/virtual_gravity); None computes Eq. (4) at every sample. ``step_speeds``: speed by
    strike time (the heel_strike events'); missing ones come from the samples
    (:func:`walker_analysis.steps.analyze_steps`).
    """
    if len(samples) < 2:
        raise AnimateError(f"{title or 'run'}: {len(samples)} joint-state sample(s); at least 2 are needed")
    model = WalkerModel(params)
    running = running_quantities(model, samples)
    r = samples.evaluate(model)
    x_offset = running.x_offset.copy()
    com_x, com_z = r.com_x + x_offset, r.com_z.copy()
    if com is not None and len(com[0]):
        ct, cx, cz = com
        k = np.clip(np.searchsorted(ct, samples.t), 0, len(ct) - 1)
        same = np.abs(ct[k] - samples.t) < 1e-6  # com_pose carries the joint state's stamp
        x_offset[same] = cx[k[same]] - r.com_x[same]
        com_x[same], com_z[same] = cx[k[same]], cz[k[same]]
    if f_g is None:
        fx, fz = r.f_g_x.copy(), r.f_g_z.copy()
    else:
        ft, fxs, fzs = f_g
        fx, fz = np.full(len(samples), np.nan), np.full(len(samples), np.nan)
        if len(ft):
            k = np.searchsorted(ft, samples.t, side="right") - 1
            ok = k >= 0
            # hold a recorded vector for at most 0.1 s (the node skips singular samples)
            ok &= samples.t - ft[np.clip(k, 0, None)] <= 0.1
            fx[ok], fz[ok] = fxs[k[ok]], fzs[k[ok]]
    # the recorded strike times where there are, else located from the samples
    strikes = np.asarray(
        [s.time for s in find_strikes(model, samples, sorted(strike_times))], dtype=np.float64
    )
    speeds = np.full(len(strikes), np.nan)
    known = step_speeds or {}
    computed = {round(s.t_start + s.period, 6): s.speed for s in analyze_steps(model, samples, strikes)}
    for i, ts in enumerate(strikes):
        v = known.get(float(ts))
        if v is None or not math.isfinite(v):
            v = computed.get(round(float(ts), 6), math.nan)
        speeds[i] = v
    return Track(
        params=params,
        t=samples.t,
        theta1=samples.theta1,
        theta2=samples.theta2,
        x_offset=x_offset,
        com_x=com_x,
        com_z=com_z,
        f_g_x=fx,
        f_g_z=fz,
        strike_times=strikes,
        step_speeds=speeds,
        controllers=sorted(controllers),
        swaps=sorted(swaps, key=lambda s: s.time),
        pushes=sorted(pushes, key=lambda p: p.time),
        title=title,
    )
