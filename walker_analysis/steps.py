"""Per-step metrics from SAMPLED joint states: heel strikes, period, CoM advance, speed, input
work and energy, impact loss, specific resistance (Eq. 24-27), and the VPDW check (Eq. 11, 27).

The input is what the simulator publishes on ``joint_states`` at every tick: samples
(t, theta1, theta_H, theta1', theta_H', u1, u2). The same functions serve ``walker analyze`` (a
whole bag at once) and the analysis node (:class:`StepTracker`, one sample at a time), so the
per-step records are identical online and offline.

Sampling conventions
--------------------
* The effort of sample k is the torque the simulator held (zero-order hold) over the tick
  (t_{k-1}, t_k] that ended at t_k. The work of a constant torque over a tick is then exact:
  int theta'^T S u dt = u1 (theta1_k - theta1_{k-1}) + u2 (theta_H,k - theta_H,k-1)  (Eq. 3).
* A heel strike shows as the stance/swing swap between samples k-1 and k: theta1 jumps from + to -
  (and theta_H = theta1 - theta2 from + to -). Its time is the exact one from the simulator's
  ``heel_strike`` event when one falls in (t_{k-1}, t_k], else the zero of the guard
  theta1 + theta2 = 2 theta1 - theta_H extrapolated from sample k-1 (error O(dt^2), microseconds).
* States at the strike (T- and T+) are extrapolated to the strike time from the neighbouring
  sample by a second-order Taylor step with theta'' from the equations of motion (Eq. 1/21).
* A step runs from one heel strike to the next (0+ to T-, Eq. 25-27); its impact loss is that of
  the heel strike that ends it (as in :class:`walker_sim.hybrid.StepRecord`).
* CoM advance Delta X_g is X_g(T-) - X_g(0+) from Eq. (33) in the step's stance frame (equal to
  the world CoM x advance: the simulator's com_pose comes from the same kinematics).

Sums use ``math.fsum`` (exactly rounded, order independent), so a step computed from a slice of a
long array and from the node's own buffer is the same number to the last bit.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker_analysis import virtual_gravity as vg
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

Array = NDArray[np.float64]

STEP_FIELDS = (
    "t_start",
    "period",
    "step_length",
    "speed",
    "input_work",
    "impact_loss",
    "specific_resistance",
)
"""The fields of every step record of ``walker analyze`` (and of the node's ``analysis/steps``)."""


@dataclass(frozen=True)
class JointSamples:
    """Columns of joint-state samples (equal-length float arrays), in time order."""

    t: Array
    theta1: Array
    theta_h: Array
    dtheta1: Array
    dtheta_h: Array
    u1: Array
    u2: Array

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"JointSamples.{name} has {len(getattr(self, name))} values, t has {n}")

    @classmethod
    def from_rows(cls, rows: Iterable[Sequence[float]]) -> JointSamples:
        """From rows (t, theta1, theta_H, theta1', theta_H', u1, u2)."""
        a = np.asarray(list(rows), dtype=np.float64).reshape(-1, 7)
        return cls(*(np.ascontiguousarray(a[:, i]) for i in range(7)))

    @classmethod
    def empty(cls) -> JointSamples:
        return cls(*(np.zeros(0) for _ in range(7)))

    def __len__(self) -> int:
        return len(self.t)

    @property
    def theta2(self) -> Array:
        out: Array = self.theta1 - self.theta_h
        return out

    @property
    def dtheta2(self) -> Array:
        out: Array = self.dtheta1 - self.dtheta_h
        return out

    def slice(self, start: int, stop: int) -> JointSamples:
        return JointSamples(*(np.array(getattr(self, n)[start:stop]) for n in _COLUMNS))

    def row(self, k: int) -> tuple[float, float, float, float, float, float, float]:
        return (
            float(self.t[k]),
            float(self.theta1[k]),
            float(self.theta_h[k]),
            float(self.dtheta1[k]),
            float(self.dtheta_h[k]),
            float(self.u1[k]),
            float(self.u2[k]),
        )

    def evaluate(self, model: WalkerModel) -> vg.VirtualGravity:
        """Per-sample virtual gravity of all samples (:func:`walker_analysis.virtual_gravity.evaluate`)."""
        return vg.evaluate(model, self.theta1, self.theta_h, self.dtheta1, self.dtheta_h, self.u1, self.u2)


_COLUMNS = ("t", "theta1", "theta_h", "dtheta1", "dtheta_h", "u1", "u2")


@dataclass(frozen=True)
class StepMetrics:
    """One step from heel strike to heel strike, from sampled data (SI units)."""

    t_start: float  # time of the heel strike that starts the step [s]
    period: float  # T [s]
    step_length: float  # Delta X_g, CoM advance [m] (Eq. 26)
    speed: float  # v = Delta X_g / T [m/s] (Eq. 26)
    input_work: float  # int theta'^T S u dt of the real actuators = E(T-) - E(0+) (Eq. 3) [J]
    impact_loss: float  # K(T-) - K(T+) of the heel strike ending the step [J]
    specific_resistance: float  # int |p| dt / (M g Delta X_g) (Eq. 24-27), NaN if Delta X_g <= 0
    input_energy: float  # int |theta1' u1| + |theta_H' u2| dt of the real actuators (Eq. 25) [J]
    input_power: float  # p = input_energy / T (Eq. 25) [W]
    virtual_ankle_work: float  # int theta1' (-M R g sin theta1) dt (Eq. 31) [J], ~0 per step
    tan_phi_effective: float  # input_work / (M g Delta X_g): tan(phi) in VPDW (dE = M g tan(phi) dX_g)
    energy_start: float  # E(0+) (stance frame potential) [J]
    energy_end: float  # E(T-) [J]
    samples: int  # joint-state samples inside the step
    exact_times: bool  # both strike times came from the simulator's heel_strike events

    def record(self) -> dict[str, Any]:
        """The JSON record (``walker analyze --json`` and ``analysis/steps``): NaN -> null."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()
        }

    def vpdw_error(self, model: WalkerModel, phi: float) -> float:
        """input_work - M g tan(phi) Delta X_g: zero in (U)VPDW (Eq. 11, 22) [J]."""
        return self.input_work - model.M * model.g * math.tan(phi) * self.step_length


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


def parse_heel_strike(text: str) -> float | None:
    """The strike time [s] from a ``heel_strike`` std_msgs/String JSON payload, or None.

    Accepted: ``{"time": t}``, ``{"t": t}``, ``{"stamp": t}`` or ``{"sim_time": t}`` with t in
    seconds, or a stamp object ``{"sec": s, "nanosec": ns}`` under any of these keys.
    """
    try:
        data = json.loads(text)
    except (ValueError, TypeError):
        return None
    if isinstance(data, int | float) and not isinstance(data, bool):
        try:
            return float(data) if math.isfinite(data) else None
        except OverflowError:
            return None
    if not isinstance(data, dict):
        return None
    for key in ("time", "t", "stamp", "sim_time"):
        value = data.get(key)
        try:
            if isinstance(value, dict) and "sec" in value:
                t = float(value["sec"]) + float(value.get("nanosec", 0)) * 1e-9
                return t if math.isfinite(t) else None
            if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
                return float(value)
        except (TypeError, ValueError, OverflowError):  # e.g. an integer too large for a float
            return None
    return None


def params_from_description(text_or_dict: str | dict[str, Any]) -> WalkerParameters:
    """The model of the simulator's ``model_description`` JSON (its WalkerParameters fields).

    The simulator adds run settings (rate, dt, mode, torque_limit, initial_state, ...) beside
    the model's fields; only the model's fields are read. Raises ValueError/TypeError if invalid.
    """
    data = json.loads(text_or_dict) if isinstance(text_or_dict, str) else text_or_dict
    if not isinstance(data, dict):
        raise ValueError("model_description is not a JSON object")
    known = {f.name for f in fields(WalkerParameters)}
    return WalkerParameters.from_dict({k: v for k, v in data.items() if k in known})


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


# --- one step ----------------------------------------------------------------------------------
def compute_step(
    model: WalkerModel, seg: JointSamples, t_strike_start: float, t_strike_end: float, exact: bool = False
) -> StepMetrics:
    """Metrics of the step whose samples are ``seg[0:n]`` (after the strike at ``t_strike_start``)
    and whose ending strike at ``t_strike_end`` lies between ``seg[n-1]`` and ``seg[n]``.

    ``seg`` therefore holds the step's n samples plus the first sample after its last heel strike.
    """
    n = len(seg) - 1
    if n < 1:
        raise ValueError("a step needs at least one sample and the sample after its heel strike")
    t1, th = seg.theta1, seg.theta_h
    u1, u2 = seg.u1, seg.u2
    flat = model.feet is Feet.FLAT
    # States at 0+ (from sample 0, back), T- (from sample n-1, forward), T+ (from sample n, back).
    first = seg.row(0)
    s0 = extrapolate(model, *first[1:], t_strike_start - first[0])
    last = seg.row(n - 1)
    post = seg.row(n)
    # During the tick of the strike the simulator held the torque of sample n.
    s1 = extrapolate(model, *last[1:5], post[5], post[6], t_strike_end - last[0])
    s2 = extrapolate(model, *post[1:], t_strike_end - post[0])
    # Work of the held torques (Eq. 3), tick by tick: interior ticks 1..n-1, then the two partial ticks.
    dth1 = np.diff(t1[:n])
    dthh = np.diff(th[:n])
    hip = u2[1:n] * dthh
    hip_first = float(u2[0]) * (float(th[0]) - (s0[0] - s0[1]))
    hip_last = float(u2[n]) * ((s1[0] - s1[1]) - float(th[n - 1]))
    hip_work = math.fsum(hip) + hip_first + hip_last
    hip_abs = math.fsum(np.abs(hip)) + abs(hip_first) + abs(hip_last)
    if flat:
        ank = u1[1:n] * dth1
        ank_first = float(u1[0]) * (float(t1[0]) - s0[0])
        ank_last = float(u1[n]) * (s1[0] - float(t1[n - 1]))
        ankle_work = math.fsum(ank) + ank_first + ank_last
        ankle_abs = math.fsum(np.abs(ank)) + abs(ank_first) + abs(ank_last)
    else:
        ankle_work = ankle_abs = 0.0
    input_work = hip_work + ankle_work
    input_energy = hip_abs + ankle_abs
    x0 = float(vg.com_position(model, s0[0], s0[1])[0])
    x1 = float(vg.com_position(model, s1[0], s1[1])[0])
    step_length = x1 - x0
    period = t_strike_end - t_strike_start
    mg = model.M * model.g
    impact_loss = _kinetic_at(model, last, post[5], post[6], s1) - _kinetic_at(
        model, post, post[5], post[6], s2
    )
    virtual = float(vg.rolling_ankle_work(model, s1[0], s0[0])) if model.params.radius > 0.0 else 0.0
    return StepMetrics(
        t_start=t_strike_start,
        period=period,
        step_length=step_length,
        speed=step_length / period if period > 0.0 else math.nan,
        input_work=input_work,
        impact_loss=impact_loss,
        specific_resistance=input_energy / (mg * step_length) if step_length > 0.0 else math.nan,
        input_energy=input_energy,
        input_power=input_energy / period if period > 0.0 else math.nan,
        virtual_ankle_work=virtual,
        tan_phi_effective=input_work / (mg * step_length) if step_length > 0.0 else math.nan,
        energy_start=_energy_at(model, first, first[5], first[6], s0),
        energy_end=_energy_at(model, last, post[5], post[6], s1),
        samples=n,
        exact_times=exact,
    )


def _energy_at(
    model: WalkerModel, row: Sequence[float], u1: float, u2: float, at: tuple[float, float, float, float]
) -> float:
    """E at the extrapolated state ``at`` near sample ``row`` by the energy balance of Eq. (3):

    E(at) = E(row) + W(row -> at), with the exact work of the held torques (and Eq. 31 for the
    virtual ankle torque). Only the positions of ``at`` enter, so this is more accurate (O(tau^3))
    than the energy of the extrapolated velocities.
    """
    t1, th, d1, dh = row[1], row[2], row[3], row[4]
    e = float(vg.mechanical_energy(model, t1, t1 - th, d1, d1 - dh))
    work = u2 * ((at[0] - at[1]) - th)
    if model.feet is Feet.FLAT:
        work += u1 * (at[0] - t1)
    elif model.feet is Feet.VIRTUAL_FLAT:
        work += float(vg.rolling_ankle_work(model, at[0], t1))
    return e + work


def _kinetic_at(
    model: WalkerModel, row: Sequence[float], u1: float, u2: float, at: tuple[float, float, float, float]
) -> float:
    """K = E - P at the extrapolated state (see :func:`_energy_at`)."""
    return _energy_at(model, row, u1, u2, at) - float(vg.potential_energy(model, at[0], at[1]))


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


def analyze_steps(
    model: WalkerModel, samples: JointSamples, strike_times: Sequence[float] | Array = ()
) -> list[StepMetrics]:
    """Every complete step (between two detected heel strikes) of a sample sequence."""
    strikes = find_strikes(model, samples, strike_times)
    steps: list[StepMetrics] = []
    for a, b in itertools.pairwise(strikes):
        seg = samples.slice(a.index, b.index + 1)
        steps.append(compute_step(model, seg, a.time, b.time, a.exact and b.exact))
    return steps


# --- running per-sample quantities (Eq. 31, 32, the stance frame's world x) ----------------------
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


# --- the incremental version for the node ----------------------------------------------------------
class StepTracker:
    """Feed joint-state samples one at a time; returns each step's metrics once it is complete.

    A strike is detected from the samples; its step is finished when the simulator's heel_strike
    event for it has arrived, or ``strike_wait`` samples later without it (guard estimate then).
    The step samples are kept in preallocated arrays (grown by doubling), so a sample costs no
    allocation. Also tracks the running quantities of :func:`running_quantities` for the latest
    sample, with the same arithmetic.
    """

    def __init__(
        self, model: WalkerModel, strike_wait: int = 3, capacity: int = 4096, max_samples: int = 200_000
    ) -> None:
        self.model = model
        self.max_samples = max_samples
        self.strike_wait = max(0, strike_wait)
        self._buf = np.zeros((7, capacity))
        self._n = 0  # samples in the buffer (from the current step's first sample)
        self._strike_times: list[float] = []
        self._step_start: Strike | None = None  # strike that started the buffered step
        self._pending: tuple[int, float, float] | None = None  # (buffer index, t_prev, t_k) of a strike
        self._pending_age = 0
        self._prev: tuple[float, ...] | None = None
        # running quantities
        self.x_offset = 0.0
        self.hip_work = 0.0
        self.energy_start = math.nan
        self.theta1_start = math.nan
        self.step_index = -1

    def add_heel_strike(self, time: float) -> None:
        self._strike_times.append(time)
        if len(self._strike_times) > 64:
            del self._strike_times[:32]

    def _append(self, row: Sequence[float]) -> None:
        if self._n >= self._buf.shape[1]:
            grown = np.zeros((7, 2 * self._buf.shape[1]))
            grown[:, : self._n] = self._buf[:, : self._n]
            self._buf = grown
        self._buf[:, self._n] = row
        self._n += 1

    def _segment(self, stop: int) -> JointSamples:
        return JointSamples(*(np.array(self._buf[i, :stop]) for i in range(7)))

    def add_sample(
        self, t: float, theta1: float, theta_h: float, d1: float, dh: float, u1: float, u2: float
    ) -> list[StepMetrics]:
        """Add one sample; returns the steps completed by it (zero or one)."""
        row = (t, theta1, theta_h, d1, dh, u1, u2)
        prev = self._prev
        self._prev = row
        done: list[StepMetrics] = []
        struck = prev is not None and is_strike(prev[1], prev[2], theta1, theta_h)
        if struck and self._pending is not None:
            done.extend(self._finish(force=True))
        self._append(row)
        if struck and prev is not None:
            self._pending = (self._n - 1, prev[0], t)
            self._pending_age = 0
            self._running_strike(prev, row)
        elif self._pending is not None:
            self._pending_age += 1
        if self._pending is not None:
            done.extend(self._finish(force=False))
        if self._pending is None and (self._step_start is None or self._n > self.max_samples):
            # Before the first heel strike (or after a step too long to be walking): keep only the
            # latest sample, which a strike detected at the next sample needs.
            self._buf[:, 0] = self._buf[:, self._n - 1]
            self._n = 1
            if self._step_start is not None:
                self._step_start = None
        self._running_sample(row, prev, struck or prev is None)
        return done

    def _running_strike(self, prev: Sequence[float], row: Sequence[float]) -> None:
        ts = guard_strike_time(self.model, prev, row[0], row[5], row[6])
        pre = extrapolate(self.model, prev[1], prev[2], prev[3], prev[4], row[5], row[6], ts - prev[0])
        self.x_offset = self.x_offset + stance_advance(self.model, pre[0], pre[1])
        self.step_index += 1

    def _running_sample(self, row: Sequence[float], prev: Sequence[float] | None, first: bool) -> None:
        if first or prev is None:
            self.hip_work = 0.0
            self.theta1_start = row[1]
            self.energy_start = self.energy(row)
        else:
            # the same operations as running_quantities: u2_k (theta_H,k - theta_H,k-1), summed in order
            self.hip_work = self.hip_work + row[6] * (row[2] - prev[2])

    def energy(self, row: Sequence[float]) -> float:
        """E of a sample with the reconstructed world x (as :func:`running_quantities`)."""
        t1, th, d1, dh = row[1], row[2], row[3], row[4]
        e = vg.mechanical_energy(
            self.model,
            np.array([t1]),
            np.array([t1 - th]),
            np.array([d1]),
            np.array([d1 - dh]),
            np.array([self.x_offset]),
        )
        return float(e[0])

    def running(self, theta1: float) -> tuple[float, float, float, float]:
        """(x_offset, hip_work, energy_restored (Eq. 32), virtual_ankle_work (Eq. 31)), latest sample."""
        restored = float(vg.energy_restoration(self.energy_start, self.hip_work))
        if self.model.params.radius > 0.0:
            virtual = float(
                vg.rolling_ankle_work(self.model, np.array([theta1]), np.array([self.theta1_start]))[0]
            )
        else:
            virtual = 0.0
        return self.x_offset, self.hip_work, restored, virtual

    def _finish(self, force: bool) -> list[StepMetrics]:
        assert self._pending is not None
        k, t_prev, t_k = self._pending
        exact = match_strike_time(t_prev, t_k, sorted(self._strike_times))
        if exact is None and not force and self._pending_age < self.strike_wait:
            return []
        if exact is not None:
            strike = Strike(k, exact, True)
        else:
            p = [float(v) for v in self._buf[:, k - 1]]
            u1, u2 = float(self._buf[5, k]), float(self._buf[6, k])
            strike = Strike(k, guard_strike_time(self.model, p, t_k, u1, u2), False)
        self._pending = None
        out: list[StepMetrics] = []
        start = self._step_start
        if start is not None:
            seg = self._segment(k + 1)
            out.append(compute_step(self.model, seg, start.time, strike.time, start.exact and strike.exact))
        # Drop the finished step's samples: the buffer restarts at the strike's first sample.
        m = self._n - k
        self._buf[:, :m] = self._buf[:, k : self._n]
        self._n = m
        self._step_start = Strike(0, strike.time, strike.exact)
        return out


def steps_to_json(steps: Sequence[StepMetrics]) -> str:
    return json.dumps({"steps": [s.record() for s in steps]})
