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
* Step numbering (the one definition, used by the tables, ``walker analyze``, analysis/steps and
  every CSV; the simulator's heel_strike events count the same way): step k is the motion that
  ends with heel strike k, counting from the start or the last reset; step 1 begins at the start
  (the first sample) or at the reset, not at a heel strike, and is flagged ``partial``. Every
  later step runs from one heel strike to the next (0+ to T-, Eq. 25-27). A step's impact loss is
  that of the heel strike that ends it (as in :class:`walker_sim.hybrid.StepRecord`). The motion
  cut short by a reset ends with no heel strike and is no step. Samples that begin mid-run (a
  node restarted, a recorder started late) are numbered from the simulator's heel_strike events,
  their first step partial (walker_analysis.step_numbering).
* CoM advance Delta X_g is X_g(T-) - X_g(0+) from Eq. (33) in the step's stance frame (equal to
  the world CoM x advance: the simulator's com_pose comes from the same kinematics).

Sums use ``math.fsum`` (exactly rounded, order independent), so a step computed from a slice of a
long array and from the node's own buffer is the same number to the last bit.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from walker_analysis import virtual_gravity as vg
from walker_analysis.running import Running, running_quantities, strike_advances  # re-exported
from walker_analysis.samples import (  # re-exported: steps.py was their home
    Array,
    JointSamples,
    params_from_description,
    parse_heel_strike,
    parse_reset,
)
from walker_analysis.step_numbering import StepCounter  # re-exported: steps.py was its home
from walker_analysis.strikes import (  # re-exported: steps.py was their home
    Strike,
    detect_strikes,
    extrapolate,
    find_strikes,
    guard_strike_time,
    is_strike,
    match_strike_time,
    stance_advance,
)
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet

__all__ = [
    "STEP_FIELDS",
    "JointSamples",
    "Running",
    "StepCounter",
    "StepMetrics",
    "StepTracker",
    "Strike",
    "analyze_steps",
    "detect_strikes",
    "extrapolate",
    "find_strikes",
    "guard_strike_time",
    "is_strike",
    "match_strike_time",
    "params_from_description",
    "parse_heel_strike",
    "parse_reset",
    "running_quantities",
    "stance_advance",
    "strike_advances",
]

STEP_FIELDS = (
    "step",
    "partial",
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
class StepMetrics:
    """One step, ending with a heel strike, from sampled data (SI units)."""

    step: int  # k: the step ends with heel strike k since the start or the last reset (StepCounter)
    partial: bool  # step 1: begins at the start or a reset (the first sample), not at a heel strike
    t_start: float  # time of the heel strike that starts the step (partial: of its first sample) [s]
    period: float  # T [s]
    step_length: float  # Delta X_g, CoM advance [m] (Eq. 26)
    speed: float  # v = Delta X_g / T [m/s] (Eq. 26)
    # int theta'^T S u dt of the real actuators [J]: E(T-) - E(0+) (Eq. 3); with virtual-flat
    # feet E(T-) - E(0+) = input_work + the virtual ankle's work (Eq. 31)
    input_work: float
    impact_loss: float  # K(T-) - K(T+) of the heel strike ending the step [J]
    specific_resistance: float  # int |p| dt / (M g Delta X_g) (Eq. 24-27), NaN if Delta X_g <= 0
    input_energy: float  # int |theta1' u1| + |theta_H' u2| dt of the real actuators (Eq. 25) [J]
    input_power: float  # p = input_energy / T (Eq. 25) [W]
    virtual_ankle_work: float  # int theta1' (-M R g sin theta1) dt (Eq. 31) [J], ~0 per step
    tan_phi_effective: float  # input_work / (M g Delta X_g): tan(phi) in VPDW (dE = M g tan(phi) dX_g)
    energy_start: float  # E(0+) (stance frame potential) [J]
    energy_end: float  # E(T-) [J]
    samples: int  # joint-state samples inside the step
    exact_times: bool  # strike times from the simulator's heel_strike events (partial: the end one)

    def record(self) -> dict[str, Any]:
        """The JSON record (``walker analyze --json`` and ``analysis/steps``): NaN -> null."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()
        }

    def vpdw_error(self, model: WalkerModel, phi: float) -> float:
        """input_work - M g tan(phi) Delta X_g: zero in (U)VPDW (Eq. 11, 22) [J]."""
        return self.input_work - model.M * model.g * math.tan(phi) * self.step_length


# --- one step ----------------------------------------------------------------------------------
def compute_step(
    model: WalkerModel,
    seg: JointSamples,
    t_strike_start: float,
    t_strike_end: float,
    exact: bool = False,
    *,
    step: int,
    partial: bool,
) -> StepMetrics:
    """Metrics of step ``step`` whose samples are ``seg[0:n]`` (after the strike at
    ``t_strike_start``; for a partial step ``t_strike_start`` is ``seg.t[0]``, so its 0+ state is
    sample 0 itself) and whose ending strike at ``t_strike_end`` lies between ``seg[n-1]`` and
    ``seg[n]``.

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
        step=step,
        partial=partial,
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


def episode_starts(t: Array, reset_times: Sequence[float] | Array = ()) -> list[int]:
    """Indices of the first sample of each episode: 0, and the first sample at or after each reset
    (the simulator stamps its first state after a reset with the reset's time)."""
    starts = {0}
    for tr in reset_times:
        i = int(np.searchsorted(t, float(tr) - RESET_TOLERANCE, side="left"))
        if 0 < i < len(t):
            starts.add(i)
    return sorted(starts)


RESET_TOLERANCE = 1e-9  # s: a reset's time and its joint state's stamp are the same tick


def time_went_back(previous: float, t: float) -> bool:
    """Whether a stamp ``t`` after ``previous`` [s] goes back: a new simulator run (one restarted
    without a reset starts at 0 again). StepTracker and load_bag split runs by it."""
    return t < previous - RESET_TOLERANCE


def analyze_steps(
    model: WalkerModel,
    samples: JointSamples,
    strike_times: Sequence[float] | Array = (),
    reset_times: Sequence[float] | Array = (),
    strike_steps: Mapping[float, int] | None = None,
) -> list[StepMetrics]:
    """Every step of a sample sequence, numbered by :class:`StepCounter`: in each episode (from
    the first sample or a reset) the partial step 1 up to the first heel strike, then one step per
    heel strike; ``strike_steps`` (strike time -> the simulator's number) numbers the steps of a
    recording that began mid-run as the simulator did. The same records as :class:`StepTracker`
    fed the same samples and events."""
    n = len(samples)
    starts = episode_starts(samples.t, reset_times)
    steps: list[StepMetrics] = []
    for s, e in zip(starts, [*starts[1:], n], strict=True):
        episode = samples if (s, e) == (0, n) else samples.slice(s, e)
        if len(episode) == 0:
            continue
        counter = StepCounter()
        start = Strike(0, float(episode.t[0]), True)
        for b in find_strikes(model, episode, strike_times):
            number, partial = counter.strike(strike_steps.get(b.time) if strike_steps and b.exact else None)
            seg = episode.slice(start.index, b.index + 1)
            exact = b.exact if partial else start.exact and b.exact
            steps.append(compute_step(model, seg, start.time, b.time, exact, step=number, partial=partial))
            start = b
    return steps


# --- the incremental version for the node ----------------------------------------------------------
# Samples a strike found in the joint states waits for its heel_strike event (1 s at 500 Hz).
# The event leaves the simulator right after its tick's state but on another topic: at load 10
# it reached the analysis node more than 3, once more than 50 samples late (a lockstep run at 5x
# real time makes 50 samples 20 ms of wall time; a sample dropped by a full UDP socket buffer is
# repaired after the next 5 ms heartbeat), and the step was timed from the samples (within
# 1e-9 s, but no longer equal to the offline analysis of the same bag). Waiting costs only when
# the event never comes (a bag played without heel_strike): the record then comes 1 s later.
STRIKE_WAIT = 500


class StepTracker:
    """Feed joint-state samples one at a time; returns each step's metrics once it is complete.

    A strike is detected from the samples; its step is finished when the simulator's heel_strike
    event for it has arrived, or ``strike_wait`` samples later without it (guard estimate then).
    Steps are numbered by :class:`StepCounter`, the first one (from the first sample or a reset)
    partial, exactly as :func:`analyze_steps` numbers them. The step samples are kept in
    preallocated arrays (grown by doubling), so a sample costs no allocation. Also tracks the
    running quantities of :func:`running_quantities` for the latest sample, with the same
    arithmetic.

    Memory is bounded over any run (issue 9): the buffer holds the current step's samples only
    (at most ``max_samples``), and the event times kept are the latest ``EVENT_WINDOW``.
    """

    EVENT_WINDOW = 64  # heel-strike and reset times kept (a strike waits a few samples for its event)

    def __init__(
        self,
        model: WalkerModel,
        strike_wait: int = STRIKE_WAIT,
        capacity: int = 4096,
        max_samples: int = 200_000,
    ) -> None:
        self.model = model
        self.max_samples = max_samples
        self.strike_wait = max(0, strike_wait)
        self._buf = np.zeros((7, capacity))
        self._n = 0  # samples in the buffer (from the current step's first sample)
        # the simulator's heel_strike events: (time, its number or None)
        self._strikes: deque[tuple[float, int | None]] = deque(maxlen=self.EVENT_WINDOW)
        self._reset_times: deque[float] = deque(maxlen=self.EVENT_WINDOW)
        self._step_start: Strike | None = None  # where the buffered step began (strike or first sample)
        self._pending: tuple[int, float, float] | None = None  # (buffer index, t_prev, t_k) of a strike
        self._pending_age = 0
        self._prev: tuple[float, ...] | None = None
        self.counter = StepCounter()
        self.resets = 0
        self.restarts = 0  # times the samples' time went back (a new simulator run)
        self.last_restart: tuple[float, float] | None = None  # (time before, time after)
        # running quantities
        self.x_offset = 0.0
        self.hip_work = 0.0
        self.energy_start = math.nan
        self.theta1_start = math.nan
        self.step_index = -1

    def kept_items(self) -> int:
        """Samples and event times held (a bounded number, whatever the run's length)."""
        return self._n + len(self._strikes) + len(self._reset_times)

    def add_heel_strike(self, time: float, step: int | None = None) -> None:
        """The simulator's heel_strike event: its time and, if given, its number (StepCounter)."""
        self._strikes.append((time, step))

    def add_reset(self, time: float) -> list[StepMetrics]:
        """The simulator reset at ``time`` (the stamp of its first state after the reset).

        Normally the reset event comes before that state (the simulator publishes it first); if it
        comes later, the buffered samples from ``time`` on are replayed into the new episode. Steps
        already returned from them cannot be taken back (a reset event overtaken by a whole step).
        """
        self._reset_times.append(time)
        if self._prev is None or self._prev[0] < time - RESET_TOLERANCE:
            return []
        later = [tuple(float(v) for v in self._buf[:, i]) for i in range(self._n)]
        later = [r for r in later if r[0] >= time - RESET_TOLERANCE]
        self._start_episode()
        done: list[StepMetrics] = []
        for row in later:
            done.extend(self.add_sample(*row))
        return done

    def _start_episode(self, restart: bool = False) -> None:
        self._n = 0
        self._prev = None
        self._pending = None
        self._step_start = None
        self.counter.reset()
        if restart:
            self.restarts += 1
        else:
            self.resets += 1
        self.x_offset = 0.0
        self.step_index = -1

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
        if self._prev is not None and time_went_back(self._prev[0], t):
            # A new simulator run: its steps start afresh; the old run's events would pair with
            # its times.
            self.last_restart = (self._prev[0], t)
            self._strikes.clear()
            self._reset_times.clear()
            self._start_episode(restart=True)
        elif self._prev is not None and any(
            self._prev[0] < tr - RESET_TOLERANCE <= t for tr in self._reset_times
        ):
            self._start_episode()
        row = (t, theta1, theta_h, d1, dh, u1, u2)
        prev = self._prev
        self._prev = row
        done: list[StepMetrics] = []
        struck = prev is not None and is_strike(prev[1], prev[2], theta1, theta_h)
        if struck and self._pending is not None:
            done.extend(self._finish(force=True))
        self._append(row)
        if prev is None:
            self._step_start = Strike(0, t, True)  # the partial step 1 begins at this sample
        if struck and prev is not None:
            self._pending = (self._n - 1, prev[0], t)
            self._pending_age = 0
            self._running_strike(prev, row)
        elif self._pending is not None:
            self._pending_age += 1
        if self._pending is not None:
            done.extend(self._finish(force=False))
        if self._pending is None and self._n > self.max_samples:
            # A step too long to be walking: keep only the latest sample, which a strike detected
            # at the next sample needs; that step gets its number but no record.
            self._buf[:, 0] = self._buf[:, self._n - 1]
            self._n = 1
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
        exact = match_strike_time(t_prev, t_k, sorted(t for t, _ in self._strikes))
        if exact is None and not force and self._pending_age < self.strike_wait:
            return []
        if exact is not None:
            strike = Strike(k, exact, True)
        else:
            p = [float(v) for v in self._buf[:, k - 1]]
            u1, u2 = float(self._buf[5, k]), float(self._buf[6, k])
            strike = Strike(k, guard_strike_time(self.model, p, t_k, u1, u2), False)
        self._pending = None
        known = [n for t, n in self._strikes if t == exact and n is not None]
        number, partial = self.counter.strike(known[-1] if known else None)
        out: list[StepMetrics] = []
        start = self._step_start
        if start is not None:
            seg = self._segment(k + 1)
            both = strike.exact if partial else start.exact and strike.exact
            out.append(
                compute_step(self.model, seg, start.time, strike.time, both, step=number, partial=partial)
            )
        # Drop the finished step's samples: the buffer restarts at the strike's first sample.
        m = self._n - k
        self._buf[:, :m] = self._buf[:, k : self._n]
        self._n = m
        self._step_start = Strike(0, strike.time, strike.exact)
        return out


def steps_to_json(steps: Sequence[StepMetrics]) -> str:
    return json.dumps({"steps": [s.record() for s in steps]})
