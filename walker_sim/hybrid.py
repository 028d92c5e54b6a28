"""The hybrid system: stance phase, heel-strike guard and reset, step by step or tick by tick.

Two drivers, both thin wrappers over the compiled engine (walker_sim.engine.walking):

* :func:`simulate_step` runs one walking step under a control law (offline analysis, limit
  cycles, the CLI), and returns a :class:`StepRecord` or a :class:`Failure`; :func:`simulate`
  walks N steps in one compiled call.
* :class:`TickSimulator` advances a fixed tick with the torque held constant (zero-order hold),
  which is what the ROS simulator node does between controller commands. Heel strikes inside a
  tick are located, reset, and the tick continues.

Disturbances (walker_sim.disturbances): a push at the hip during a step (at midstance or a given
time after the heel strike), and ground steps at the heel strikes (a terrain), compiled too.

A law is passed as its ``torque_flagged`` bound method; the engine runs the law's compiled twin,
named by its ``engine_law()`` (walker_sim.laws.ControlLaw): (code, M g tan(phi), mu, torque limit).
A failed integration raises IntegrationError, which says why (walker_sim.integration_errors).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker_sim.disturbances import Push, PushResult, Terrain, apply_push, hit_riser, push_result
from walker_sim.engine import walking as _w
from walker_sim.engine.layout import (
    BACKWARD,
    FALL,
    GROUND_STEP,
    LAW_HELD,
    NO_HEEL_STRIKE,
    NO_LIFT_OFF,
    OK,
    PUSH_AT,
    PUSH_ON,
    PUSH_PX,
    PUSH_PZ,
    RISER,
    SINGULARITY,
    STALLED,
    TOO_MANY_STEPS,
    TRAJECTORY_FULL,
    U1,
    U2,
    UNDERFLOW,
    set_law,
    set_limits,
)
from walker_sim.impact import ImpactResult
from walker_sim.integration_errors import FAILURES, integration_error, raise_if_failed, section_text
from walker_sim.integrator import Tolerances
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState

TorqueFlagged = Callable[[float, float, float, float], tuple[float, float, bool]]


class FailureKind(enum.Enum):
    """The ways a gait fails."""

    FALL = "fall"  # the hip dropped below fall_height, or the stance leg lies beyond max_leg_angle
    BACKWARD = "backward"  # the stance leg rotates backwards: the walker will not pass midstance
    SINGULARITY = "singularity"  # the control law hit its torque limit (singular denominator)
    NO_HEEL_STRIKE = "no-heel-strike"  # no heel strike within max_step_time
    NO_LIFT_OFF = "no-lift-off"  # the trailing foot would be pulled into the ground at impact


@dataclass(frozen=True)
class Failure:
    kind: FailureKind
    time: float
    state: WalkerState
    message: str


@dataclass(frozen=True)
class StepRecord:
    """One step from just after a heel strike to just after the next (Eq. 24-27 per step)."""

    t_start: float
    period: float  # T [s]
    start: WalkerState  # theta(0+)
    end: WalkerState  # theta(T-), just before impact
    next_start: WalkerState  # theta(T+), after impact and leg swap
    x_offset: float  # world x of the stance frame's origin during this step [m]
    step_length: float  # Delta X_g, the CoM advance [m]
    input_energy: float  # int |theta'^T S u| dt per joint (Eq. 25 numerator) [J]
    # int theta'^T S u dt of the real actuators [J]: E(T-) - E(0+) (Eq. 3), plus
    # virtual_ankle_work with virtual-flat feet (their E(T-) - E(0+) is the sum of the two)
    input_work: float
    virtual_ankle_work: float  # int theta1' (-M R g sin theta1) dt (Eq. 31) [J]
    impact_loss: float  # kinetic energy lost at the heel strike [J]
    saturated: bool  # the torque limit was hit during the step
    impact: ImpactResult = field(repr=False)
    z_offset: float = 0.0  # world z of the ground under this step's stance foot [m]
    ground_step: float = 0.0  # h: the ground beyond this step's heel strike is h lower [m]
    push: PushResult | None = None  # the push that acted during this step
    # run with the law sampled every SimulationLimits.stall_tick s: its integration had stalled
    sampled: bool = False

    @property
    def speed(self) -> float:
        """v = Delta X_g / T (Eq. 26) [m/s]."""
        return self.step_length / self.period

    def specific_resistance(self, total_mass: float, gravity: float) -> float:
        """p / (M g v) = int |p| dt / (M g Delta X_g) (Eq. 24, 27)."""
        if self.step_length <= 0.0:
            return math.nan
        return self.input_energy / (total_mass * gravity * self.step_length)


@dataclass(frozen=True)
class SimulationLimits:
    """When a step is declared failed."""

    fall_height: float = 0.5  # hip height below fall_height * l [-]
    # |theta1| beyond this is a fall too: with round feet of R >= fall_height * l the hip never
    # drops below fall_height * l (it stays at least R high), however far the walker rolls over.
    max_leg_angle: float = 1.2  # rad
    max_step_time: float = 5.0  # s without heel strike
    fail_on_saturation: bool = True
    # The simulator node falls only by fall_reason and max_step_time (SIMULATOR_LIMITS): a stance
    # leg turning back, or an impact that would not lift the trailing foot, do not stop it.
    fail_on_backward: bool = True
    fail_on_no_lift_off: bool = True
    # Accepted integration steps per walking step (a few dozen normally): a law saturating on and
    # off (fail_on_saturation False) can make the adaptive step crawl; then the step fails, or,
    # with stall_tick > 0, is run again with the law sampled every stall_tick s and held between
    # samples (the zero-order hold of the simulator node, which resolves the sliding mode).
    max_integration_steps: int = 20_000
    stall_tick: float = 0.0  # s; 0: a stalled step is a failure


DEFAULT_TOLERANCES = Tolerances()
# Falls exactly as the simulator node defines them (its default fall_height, max_leg_angle and
# max_step_time; torques saturate rather than fail), for the robustness measures.
# A step whose integration stalls (the UVPDW/CTR torque flipping between +limit and -limit at
# its singularity, a sliding mode) is run again with the law sampled at the simulator node's
# default rate (500 Hz), as the node runs every step: whether the walker falls there is the
# simulator's answer, not an artefact of the adaptive step size.
SIMULATOR_LIMITS = SimulationLimits(
    max_step_time=3.0,
    fail_on_saturation=False,
    fail_on_backward=False,
    fail_on_no_lift_off=False,
    max_integration_steps=1000,
    stall_tick=0.002,
)


def fall_reason(model: WalkerModel, theta1: float, fall_height: float, max_leg_angle: float) -> str | None:
    """Why the walker has fallen (hip too low, or stance leg lying down), or None if it stands."""
    hip_z = model.hip_position(theta1)[1]
    if hip_z < fall_height * model.l:
        return f"the hip fell below {fall_height * model.l:.3g} m ({fall_height:g} l; z_hip = {hip_z:.3f} m)"
    if abs(theta1) > max_leg_angle:
        return f"the stance leg is {theta1:.3f} rad from the ground normal (limit {max_leg_angle:g} rad)"
    return None


_KINDS = {
    FALL: FailureKind.FALL,
    RISER: FailureKind.FALL,
    STALLED: FailureKind.SINGULARITY,
    BACKWARD: FailureKind.BACKWARD,
    SINGULARITY: FailureKind.SINGULARITY,
    NO_HEEL_STRIKE: FailureKind.NO_HEEL_STRIKE,
    NO_LIFT_OFF: FailureKind.NO_LIFT_OFF,
}


def law_spec(torque_flagged: TorqueFlagged) -> tuple[float, float, float, float]:
    """(law code, M g tan(phi), mu, torque limit) of a law's ``torque_flagged`` bound method."""
    spec = getattr(getattr(torque_flagged, "__self__", None), "engine_law", None)
    if spec is None:
        raise TypeError(
            f"{torque_flagged!r} is not a control law's torque_flagged: the engine runs the laws of "
            "walker_control.laws (an object with engine_law() -> (code, force, mu, torque_limit))"
        )
    code, force, mu, limit = spec()
    return (float(code), float(force), float(mu), float(limit))


def engine_params(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    limits: SimulationLimits | None = None,
    tolerances: Tolerances | None = None,
) -> NDArray[np.float64]:
    """The engine's parameter array for a model, a law, limits and tolerances."""
    lim = limits or SimulationLimits()
    p = model.engine_array.copy()
    set_law(p, *law_spec(torque_flagged))
    set_limits(
        p,
        lim.fall_height,
        lim.max_leg_angle,
        lim.max_step_time,
        lim.fail_on_saturation,
        lim.fail_on_backward,
        lim.fail_on_no_lift_off,
        lim.max_integration_steps,
        lim.stall_tick,
    )
    (tolerances or DEFAULT_TOLERANCES).apply(p)
    return p


def _failure(
    model: WalkerModel, code: int, v: list[float], limits: SimulationLimits, ground_step: float = 0.0
) -> Failure:
    """The Failure of a step whose kernel returned ``code`` with out[] values ``v``."""
    t = v[_w.S_TIME]
    st = WalkerState(v[1], v[2], v[3], v[4])
    kind = _KINDS[code]
    if code == STALLED:
        message = (
            f"the integration stalled ({limits.max_integration_steps} steps: "
            "torques chattering at their limit)"
        )
    elif code == RISER:
        message = f"the swing foot hit the riser of the {-ground_step:.4g} m step up (it did not clear it)"
    elif kind is FailureKind.FALL:
        message = fall_reason(model, st.theta1, limits.fall_height, limits.max_leg_angle) or "fell"
    elif kind is FailureKind.SINGULARITY:
        message = "the control law hit its torque limit (singularity)"
    elif kind is FailureKind.BACKWARD:
        message = "the stance leg rotates backwards (theta1' <= 0)"
    elif kind is FailureKind.NO_HEEL_STRIKE:
        message = f"no heel strike within {limits.max_step_time:g} s"
    else:
        message = "the trailing foot does not leave the ground"
    return Failure(kind, t, st, message)


def _set_disturbances(p: NDArray[np.float64], push: Push | None, ground_step: float) -> None:
    on = push is not None and not push.is_zero
    p[PUSH_ON] = 1.0 if on else 0.0
    p[PUSH_PX] = push.px if push is not None else 0.0
    p[PUSH_PZ] = push.pz if push is not None else 0.0
    p[PUSH_AT] = math.nan if push is None or push.at is None else push.at
    p[GROUND_STEP] = ground_step


def _push_record(model: WalkerModel, v: list[float], push: Push | None) -> PushResult | None:
    if push is None or v[_w.S_PUSHED] == 0.0:
        return None
    b, a = _w.S_PUSH_BEFORE, _w.S_PUSH_AFTER
    before = WalkerState(v[b], v[b + 1], v[b + 2], v[b + 3])
    after = WalkerState(v[a], v[a + 1], v[a + 2], v[a + 3])
    return push_result(model, v[_w.S_PUSH_TIME], push.px, push.pz, before, after)


def _record(
    model: WalkerModel,
    v: list[float],
    start: WalkerState,
    t_start: float,
    x_offset: float,
    z_offset: float = 0.0,
    ground_step: float = 0.0,
    push: Push | None = None,
) -> StepRecord:
    nxt = WalkerState(v[5], v[6], v[7], v[8])
    impact = ImpactResult(nxt, v[_w.S_ADVANCE], (v[10], v[11]), v[_w.S_LOSS], v[_w.S_LIFTS] != 0.0)
    return StepRecord(
        t_start=t_start,
        period=v[_w.S_PERIOD],
        start=start,
        end=WalkerState(v[1], v[2], v[3], v[4]),
        next_start=nxt,
        x_offset=x_offset,
        step_length=v[_w.S_STEP_LENGTH],
        input_energy=v[_w.S_INPUT_ENERGY],
        input_work=v[_w.S_INPUT_WORK],
        virtual_ankle_work=v[_w.S_VIRTUAL_WORK],
        impact_loss=v[_w.S_LOSS],
        saturated=v[_w.S_SATURATED] != 0.0,
        impact=impact,
        z_offset=z_offset,
        ground_step=ground_step,
        push=_push_record(model, v, push),
        sampled=v[_w.S_SAMPLED] != 0.0,
    )


def _state(start: WalkerState) -> tuple[WalkerState, NDArray[np.float64]]:
    """The start as Python floats (a numpy float64 start would slow every Python op after it)."""
    st = WalkerState(*(float(v) for v in start))
    return st, np.array(st)


def simulate_step(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    start: WalkerState,
    t_start: float = 0.0,
    x_offset: float = 0.0,
    limits: SimulationLimits | None = None,
    tolerances: Tolerances | None = None,
    trajectory: list[tuple[float, WalkerState]] | None = None,
    push: Push | None = None,
    ground_step: float = 0.0,
    z_offset: float = 0.0,
) -> StepRecord | Failure:
    """Integrate one step from just after a heel strike (``start``) to the next heel strike.

    ``torque_flagged`` is a law's :meth:`~walker_sim.laws.ControlLaw.torque_flagged`.
    If ``trajectory`` is a list, the accepted integration points are appended to it. ``push``
    acts during the step (a zero push is no push at all); the ground beyond the heel strike is
    ``ground_step`` lower (see :mod:`walker_sim.disturbances`); ``z_offset`` is the world z of the
    current ground, for the record.
    """
    lim = limits or SimulationLimits()
    p = engine_params(model, torque_flagged, lim, tolerances)
    _set_disturbances(p, push, float(ground_step))
    st, y0 = _state(start)
    out = np.empty(_w.STEP_SIZE)
    cap = 256 if trajectory is not None else 0
    while True:
        traj = np.empty((cap, 5))
        code, n = _w.step(p, y0, float(t_start), float(x_offset), traj, out)
        if code != TRAJECTORY_FULL:
            break
        cap *= 4
    if trajectory is not None:
        trajectory.extend((row[0], WalkerState(row[1], row[2], row[3], row[4])) for row in traj[:n].tolist())
    v: list[float] = out.tolist()
    if code != OK:
        raise_if_failed(code, p, v[_w.S_TIME], v[1:5], f"in the step from {section_text(st)}")
        return _failure(model, code, v, lim, ground_step)
    return _record(model, v, st, float(t_start), float(x_offset), float(z_offset), float(ground_step), push)


def simulate(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    start: WalkerState,
    steps: int,
    limits: SimulationLimits | None = None,
    tolerances: Tolerances | None = None,
    pushes: Mapping[int, Push] | None = None,
    terrain: Terrain | None = None,
) -> tuple[list[StepRecord], Failure | None]:
    """Walk ``steps`` steps from ``start`` (one compiled call); stops at the first failure.

    ``pushes[i]`` acts during step i; ``terrain.height(i)`` is the ground step at the heel strike
    ending step i. The stance frame's world origin (x_offset, z_offset) follows the heel strikes.
    """
    lim = limits or SimulationLimits()
    p = engine_params(model, torque_flagged, lim, tolerances)
    st, y0 = _state(start)
    n_push = max(pushes) + 1 if pushes else 0
    push_rows = np.zeros((max(0, min(n_push, steps)), 4))
    for i, push in (pushes or {}).items():
        if 0 <= i < push_rows.shape[0]:
            push_rows[i] = (
                0.0 if push.is_zero else 1.0,
                push.px,
                push.pz,
                math.nan if push.at is None else push.at,
            )
    heights = [terrain.height(i) for i in range(steps)] if terrain is not None else []
    rows = np.empty((steps, _w.STEP_SIZE))
    fail = np.empty(_w.STEP_SIZE)
    done, code = _w.walk(p, y0, int(steps), push_rows, np.array(heights, dtype=np.float64), rows, fail)
    records: list[StepRecord] = []
    t, x_offset, z_offset = 0.0, 0.0, 0.0
    for i, v in enumerate(rows[:done].tolist()):
        h = heights[i] if heights else 0.0
        rec = _record(model, v, st, t, x_offset, z_offset, h, pushes.get(i) if pushes else None)
        records.append(rec)
        t += rec.period
        x_offset += rec.impact.x_offset_advance
        z_offset -= h
        st = rec.next_start
    if code != OK:
        h, v = heights[done] if heights else 0.0, fail.tolist()
        raise_if_failed(code, p, v[_w.S_TIME], v[1:5], f"in step {done + 1}", done + 1, records)
        return records, _failure(model, code, v, lim, h)
    return records, None


@dataclass
class TickResult:
    """What happened during one tick."""

    heel_strikes: list[tuple[float, ImpactResult]]
    input_energy: float
    input_work: float
    virtual_ankle_work: float
    ground_steps: list[float] = field(default_factory=list)  # h at each heel strike [m]


_MAX_STRIKES_PER_TICK = 64
_LEVEL = np.zeros(_MAX_STRIKES_PER_TICK)


class TickSimulator:
    """Fixed-tick hybrid integration under zero-order-hold torques (the simulator node's core).

    The state (theta, x_offset, z_offset, time) is only replaced when a tick completes without
    error, so a bad command or a numerical failure never corrupts it. Disturbances: a push
    (:meth:`apply_push`, between ticks) and ground steps at the heel strikes (``terrain``, and
    ``ground_steps`` for single heel strikes by index, which take precedence).
    """

    def __init__(self, model: WalkerModel, state: WalkerState, tolerances: Tolerances | None = None) -> None:
        self.model = model
        self.state = WalkerState(*(float(v) for v in state))
        self.time = 0.0
        self.x_offset = 0.0
        self.z_offset = 0.0  # world z of the stance ground [m]
        self.steps = 0
        self.terrain: Terrain | None = None
        self.ground_steps: dict[int, float] = {}
        self.tripped: str | None = None  # the swing foot hit a step up's riser
        self._level_passed = False  # a step down's first stage is behind (see disturbances)
        self._p = model.engine_array.copy()
        set_law(self._p, LAW_HELD)
        (tolerances or DEFAULT_TOLERANCES).apply(self._p)
        self._h_guess = 0.0  # the first tick: Hairer's initial-step estimate, as walking.step
        self._strikes = np.empty((_MAX_STRIKES_PER_TICK, 1 + 11))
        self._out = np.empty(_w.TICK_SIZE)

    def reset(self, state: WalkerState) -> None:
        self.state = WalkerState(*(float(v) for v in state))
        self.time = 0.0
        self.x_offset = 0.0
        self.z_offset = 0.0
        self.steps = 0
        self.ground_steps.clear()
        self.tripped = None
        self._level_passed = False

    def applied_torque(self, command: tuple[float, float]) -> tuple[float, float]:
        return self.model.applied_torque(self.state, command)

    def next_ground_step(self, index: int | None = None) -> float:
        """h at heel strike ``index`` (default: the next one)."""
        i = self.steps if index is None else index
        if i in self.ground_steps:
            return self.ground_steps[i]
        return self.terrain.height(i) if self.terrain is not None else 0.0

    def apply_push(self, px: float, pz: float) -> PushResult:
        """An impulse at the hip now (validate it first: :func:`walker_sim.disturbances.check_push`)."""
        res = apply_push(self.model, self.state, px, pz, self.time)
        self.state = res.after
        return res

    def advance(self, dt: float, command: tuple[float, float]) -> TickResult:
        """Advance by dt with the command held; locate, reset and continue at heel strikes."""
        p = self._p
        p[U1] = command[0]
        p[U2] = command[1]
        out = self._out
        level = self.terrain is None and not self.ground_steps
        n_heights = 4
        while True:
            heights = (
                _LEVEL
                if level
                else np.array([self.next_ground_step(self.steps + i) for i in range(n_heights)])
            )
            code, n = _w.tick(
                p,
                np.array(self.state),
                self.time,
                float(dt),
                self.x_offset,
                self.z_offset,
                self.steps,
                self._level_passed,
                self._h_guess,
                heights,
                self._strikes,
                out,
            )
            if code != _w.NEED_HEIGHTS or n_heights >= _MAX_STRIKES_PER_TICK:
                break
            n_heights = _MAX_STRIKES_PER_TICK
        v: list[float] = out.tolist()
        self._h_guess = v[_w.T_H]
        if code in FAILURES:  # where it failed, else the tick's start
            t, st = (
                (v[_w.T_ERROR_T], v[_w.T_ERROR_Y : _w.T_ERROR_Y + 4])
                if code in (UNDERFLOW, TOO_MANY_STEPS)
                else (self.time, self.state)
            )
            raise integration_error(code, p, t, st, f"in the tick from t = {self.time:.6f} s")
        if code in (_w.TOO_MANY_STRIKES, _w.NEED_HEIGHTS):
            raise FloatingPointError(f"more than {_MAX_STRIKES_PER_TICK} heel strikes in one tick")
        strikes = [(row[0], ImpactResult.from_values(row[1:])) for row in self._strikes[:n].tolist()]
        heights_used = [0.0] * n if level else [self.next_ground_step(self.steps + i) for i in range(n)]
        y = WalkerState(v[0], v[1], v[2], v[3])
        steps = int(v[_w.T_STEPS])
        next_h = self.ground_steps.get(steps) if steps in self.ground_steps else None
        if next_h is None:
            next_h = self.terrain.height(steps) if self.terrain is not None else 0.0
        if next_h < 0.0 and hit_riser((y.theta1, y.theta2, y.dtheta1, y.dtheta2)):
            self.tripped = f"the swing foot hit the riser of a {-next_h:.4g} m step up"
        self.state = y
        self.time = self.time + float(dt)
        self.x_offset = v[_w.T_X_OFFSET]
        self.z_offset = v[_w.T_Z_OFFSET]
        self.steps = steps
        self._level_passed = v[_w.T_LEVEL_PASSED] != 0.0
        for i in [i for i in self.ground_steps if i < steps]:
            del self.ground_steps[i]
        return TickResult(strikes, v[_w.T_WORK], v[_w.T_WORK + 1], v[_w.T_WORK + 2], heights_used)
