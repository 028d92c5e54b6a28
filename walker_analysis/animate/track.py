"""What an animation shows, as arrays over sim time: the :class:`Track` of a run.

A track is built from joint-state samples (a bag's or an offline run's) plus the events beside
them: heel strikes (step count, per-step speed, the ground step at each), controller spans and
swaps, pushes. The world positions follow the paper's geometry in the ground frame (x along the
ground, z along its normal): the stance frame's origin moves by the CoM advance at every heel
strike (Eq. 33) and drops by h at a ground step (:mod:`walker_sim.disturbances`), the CoM is
Eq. (33) plus that origin, f_g is Eq. (4) (:mod:`walker_analysis.virtual_gravity`).

The ground is piecewise level: a :class:`GroundEdge` per heel strike with a step (h != 0). Where
the edge lies is not part of the model (only the height at the strike is), so it is put where the
swing foot clears it: the middle of the stretch, just before the strike, over which the swing
sole is at or above the higher of the two levels (for a step down, before it descends past the old
level; for a step up, after it rose above the new one).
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


@dataclass(frozen=True)
class GroundEdge:
    """A ground step at the heel strike at sim time ``time``: at world x ``x`` [m] the ground goes
    from ``z_before`` to ``z_after`` = z_before - h [m] (h > 0 a step down)."""

    time: float
    x: float
    z_before: float
    z_after: float

    @property
    def height(self) -> float:
        return self.z_before - self.z_after


@dataclass
class Track:
    """Per-sample world geometry of a run and its events (all times in sim seconds)."""

    params: WalkerParameters
    t: Array
    theta1: Array
    theta2: Array
    x_offset: Array  # world x of the stance frame's origin [m]
    com_x: Array  # world CoM [m] (Eq. 33 + the stance origin)
    com_z: Array
    f_g_x: Array  # generalized virtual gravity at the CoM [N] (Eq. 4), NaN where unknown/singular
    f_g_z: Array
    strike_times: Array  # heel strikes [s], sorted
    step_speeds: Array  # speed of the step ending at strike_times[i] [m/s] (NaN: unknown)
    z_offset: Array | None = None  # world z of the stance ground [m] (None: 0, level ground)
    ground_steps: Array | None = None  # h at strike_times[i] [m] (> 0 a step down; None: all 0)
    ground: list[GroundEdge] = field(default_factory=list)  # the steps of the ground, in time order
    resets: list[float] = field(default_factory=list)  # sim times of the simulator's resets
    falls: list[tuple[float, str]] = field(default_factory=list)  # (sim time, reason)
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
        if self.z_offset is None:
            self.z_offset = np.zeros(n)
        if self.ground_steps is None:
            self.ground_steps = np.zeros(len(self.strike_times))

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

    def episode_at(self, time: float) -> int:
        """Resets at or before ``time`` (a reset puts the walker back at the world origin)."""
        return int(np.searchsorted(np.asarray(self.resets, dtype=np.float64), time, side="right"))

    def ground_at(self, time: float) -> list[GroundEdge]:
        """The ground steps of the episode (between resets) that ``time`` is in, in x order."""
        e = self.episode_at(time)
        return sorted((g for g in self.ground if self.episode_at(g.time) == e), key=lambda g: g.x)

    def fall_at(self, time: float) -> str | None:
        """The reason of a fall at or before ``time`` in its episode (None: walking)."""
        e = self.episode_at(time)
        reasons = [r for t, r in self.falls if t <= time and self.episode_at(t) == e]
        return reasons[-1] if reasons else None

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
    ground_steps: dict[float, float] | None = None,
    resets: Sequence[float] = (),
    falls: Sequence[tuple[float, str]] = (),
    controllers: Sequence[tuple[float, str]] = (),
    swaps: Sequence[Swap] = (),
    pushes: Sequence[Push] = (),
    title: str = "",
) -> Track:
    """A track from joint-state samples.

    ``f_g``: recorded (t, f_g_x, f_g_z) to hold between its stamps (a bag's
    analysis/virtual_gravity); None computes Eq. (4) at every sample. ``com``: the recorded world
    CoM (t, x, z) (a bag's com_pose, or an offline run's as the simulator publishes it): where its
    stamps are the samples', it places the stance origin (x and z).
    ``step_speeds`` and ``ground_steps``: speed and h by strike time (the heel_strike events');
    missing speeds come from the samples (:func:`walker_analysis.steps.analyze_steps`), missing
    heights from the jump of the stance ground's z at the strike.
    """
    if len(samples) < 2:
        raise AnimateError(f"{title or 'run'}: {len(samples)} joint-state sample(s); at least 2 are needed")
    model = WalkerModel(params)
    running = running_quantities(model, samples)
    r = samples.evaluate(model)
    x_offset = running.x_offset.copy()
    # the strikes: the recorded times where there are, else located from the samples
    strikes = np.asarray(
        [s.time for s in find_strikes(model, samples, sorted(strike_times))], dtype=np.float64
    )
    heights = _lookup(strikes, ground_steps or {}, 0.0)
    # without a recorded CoM: the ground drops by the recorded h at each strike
    z_off = np.concatenate([[0.0], -np.cumsum(heights)])[np.searchsorted(strikes, samples.t, "right")]
    if com is not None and len(com[0]):
        ct, cx, cz = com
        k = np.clip(np.searchsorted(ct, samples.t), 0, len(ct) - 1)
        same = np.abs(ct[k] - samples.t) < 1e-6  # com_pose carries the joint state's stamp
        x_offset[same] = cx[k[same]] - r.com_x[same]
        z_off[same] = cz[k[same]] - r.com_z[same]
    com_x, com_z = r.com_x + x_offset, r.com_z + z_off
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
    speeds = np.full(len(strikes), np.nan)
    known = step_speeds or {}
    computed = {round(s.t_start + s.period, 6): s.speed for s in analyze_steps(model, samples, strikes)}
    for i, ts in enumerate(strikes):
        v = known.get(float(ts))
        if v is None or not math.isfinite(v):
            v = computed.get(round(float(ts), 6), math.nan)
        speeds[i] = v
    after = np.searchsorted(samples.t, strikes, side="right")  # the first sample after each strike
    known_h = heights_known(strikes, ground_steps)
    for i, k in enumerate(after):  # unrecorded heights: the ground's drop at the strike
        if i not in known_h and 0 < k < len(samples):
            heights[i] = _snap(float(z_off[k - 1] - z_off[k]))
    ground = ground_edges(model, samples, strikes, heights, x_offset, z_off)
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
        z_offset=z_off,
        ground_steps=heights,
        ground=ground,
        resets=sorted(resets),
        falls=sorted(falls),
        controllers=sorted(controllers),
        swaps=sorted(swaps, key=lambda s: s.time),
        pushes=sorted(pushes, key=lambda p: p.time),
        title=title,
    )


def _lookup(times: Array, by_time: dict[float, float], default: float) -> Array:
    """by_time's value for each of ``times`` (matched within 1 us), else ``default``."""
    keys = np.asarray(sorted(by_time), dtype=np.float64)
    out = np.full(len(times), default)
    if not len(keys):
        return out
    for i, t in enumerate(times):
        j = int(np.argmin(np.abs(keys - t)))
        v = by_time[float(keys[j])]
        if abs(keys[j] - t) < 1e-6 and math.isfinite(v):
            out[i] = v
    return out


def heights_known(strikes: Array, ground_steps: dict[float, float] | None) -> set[int]:
    """Indices of the strikes whose h was recorded."""
    if not ground_steps:
        return set()
    keys = np.asarray(sorted(ground_steps), dtype=np.float64)
    return {i for i, t in enumerate(strikes) if np.min(np.abs(keys - t)) < 1e-6}


def _snap(h: float) -> float:
    """A drop of the stance ground below 1 um is rounding (com_pose minus Eq. 33), not a step."""
    return h if abs(h) >= 1e-6 else 0.0


def ground_edges(
    model: WalkerModel,
    samples: JointSamples,
    strikes: Array,
    heights: Array,
    x_offset: Array,
    z_offset: Array,
) -> list[GroundEdge]:
    """A :class:`GroundEdge` per strike with h != 0, placed where the swing foot clears it (see
    the module's text). The swing sole's lowest point, in the stance frame, is at
    x = R theta1 + (l - R)(sin theta1 - sin theta2), z = (l - R)(cos theta1 - cos theta2)
    (:meth:`walker_sim.model.WalkerModel.swing_foot_height`)."""
    lR, R = model.l - model.R, model.R
    th1, th2 = samples.theta1, samples.theta2
    out: list[GroundEdge] = []
    after = np.searchsorted(samples.t, strikes, side="right")
    before = np.concatenate([[0], after[:-1]]) if len(after) else after
    for i, h in enumerate(heights):
        if h == 0.0:
            continue
        k0, k1 = int(before[i]), int(after[i])  # the samples of the step ending at this strike
        if k1 <= k0:
            continue
        sole_x = x_offset[k0:k1] + R * th1[k0:k1] + lR * (np.sin(th1[k0:k1]) - np.sin(th2[k0:k1]))
        sole_z = lR * (np.cos(th1[k0:k1]) - np.cos(th2[k0:k1]))
        level = max(0.0, -float(h))
        j = len(sole_z) - 1
        while j >= 0 and sole_z[j] < level:  # a step down: the last descent below the old level
            j -= 1
        last = j
        while j >= 0 and sole_z[j] >= level:  # the swing sole at or above both levels
            j -= 1
        z0 = float(z_offset[k1 - 1])
        if last >= 0:
            x = 0.5 * (float(sole_x[j + 1]) + float(sole_x[last]))
        elif k1 < len(samples):  # no sample of the foot above: at the new stance foot's contact
            x = float(x_offset[k1] + R * th1[k1])
        else:
            continue
        out.append(GroundEdge(float(strikes[i]), x, z0, z0 - float(h)))
    return out
