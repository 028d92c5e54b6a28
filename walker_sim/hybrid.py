"""The hybrid system: stance phase, heel-strike guard and reset, step by step or tick by tick.

Two drivers, both thin wrappers over the compiled engine (walker_sim.engine.walking):

* :func:`simulate_step` runs one walking step under a control law (offline analysis, limit
  cycles, the CLI), and returns a :class:`StepRecord` or a :class:`Failure`; :func:`simulate`
  walks N steps in one compiled call.
* :class:`TickSimulator` advances a fixed tick with the torque held constant (zero-order hold),
  which is what the ROS simulator node does between controller commands. Heel strikes inside a
  tick are located, reset, and the tick continues.

A law is passed as its ``torque_flagged`` bound method; the engine runs the law's compiled twin,
named by the law's ``engine_law()`` (walker_control.laws.ControlLaw): (code, M g tan(phi), mu,
torque limit).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine import walking as _w
from walker_sim.engine.layout import (
    BACKWARD,
    FALL,
    LAW_HELD,
    NO_HEEL_STRIKE,
    NO_LIFT_OFF,
    OK,
    SINGULAR_IMPACT,
    SINGULARITY,
    TRAJECTORY_FULL,
    U1,
    U2,
    UNDERFLOW,
    set_law,
    set_limits,
)
from walker_sim.impact import ImpactResult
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
    input_work: float  # int theta'^T S u dt = E(T-) - E(0+) (Eq. 3) [J]
    virtual_ankle_work: float  # int theta1' (-M R g sin theta1) dt (Eq. 31) [J]
    impact_loss: float  # kinetic energy lost at the heel strike [J]
    saturated: bool  # the torque limit was hit during the step
    impact: ImpactResult = field(repr=False)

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


DEFAULT_TOLERANCES = Tolerances()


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
    set_limits(p, lim.fall_height, lim.max_leg_angle, lim.max_step_time, lim.fail_on_saturation)
    (tolerances or DEFAULT_TOLERANCES).apply(p)
    return p


def _failure(model: WalkerModel, code: int, v: list[float], limits: SimulationLimits) -> Failure:
    """The Failure of a step whose kernel returned ``code`` with out[] values ``v``."""
    t = v[_w.S_TIME]
    st = WalkerState(v[1], v[2], v[3], v[4])
    if code == UNDERFLOW:
        raise FloatingPointError(f"step size underflow at t={t:.9f} s, state={tuple(st)}")
    if code == SINGULAR_IMPACT:
        raise ZeroDivisionError("singular matrix in impact solve")
    kind = _KINDS[code]
    if kind is FailureKind.FALL:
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


def _record(v: list[float], start: WalkerState, t_start: float, x_offset: float) -> StepRecord:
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
) -> StepRecord | Failure:
    """Integrate one step from just after a heel strike (``start``) to the next heel strike.

    ``torque_flagged`` is a law's :meth:`~walker_control.laws.ControlLaw.torque_flagged`.
    If ``trajectory`` is a list, the accepted integration points are appended to it.
    """
    lim = limits or SimulationLimits()
    p = engine_params(model, torque_flagged, lim, tolerances)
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
        return _failure(model, code, v, lim)
    return _record(v, st, float(t_start), float(x_offset))


def simulate(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    start: WalkerState,
    steps: int,
    limits: SimulationLimits | None = None,
    tolerances: Tolerances | None = None,
) -> tuple[list[StepRecord], Failure | None]:
    """Walk ``steps`` steps from ``start`` (one compiled call); stops at the first failure."""
    lim = limits or SimulationLimits()
    p = engine_params(model, torque_flagged, lim, tolerances)
    st, y0 = _state(start)
    rows = np.empty((steps, _w.STEP_SIZE))
    fail = np.empty(_w.STEP_SIZE)
    done, code = _w.walk(p, y0, int(steps), rows, fail)
    records: list[StepRecord] = []
    t, x_offset = 0.0, 0.0
    for v in rows[:done].tolist():
        rec = _record(v, st, t, x_offset)
        records.append(rec)
        t += rec.period
        x_offset += rec.impact.x_offset_advance
        st = rec.next_start
    if code != OK:
        return records, _failure(model, code, fail.tolist(), lim)
    return records, None


@dataclass
class TickResult:
    """What happened during one tick."""

    heel_strikes: list[tuple[float, ImpactResult]]
    input_energy: float
    input_work: float
    virtual_ankle_work: float


_MAX_STRIKES_PER_TICK = 64


class TickSimulator:
    """Fixed-tick hybrid integration under zero-order-hold torques (the simulator node's core).

    The state (theta, x_offset, time) is only replaced when a tick completes without error, so a
    bad command or a numerical failure never corrupts it.
    """

    def __init__(self, model: WalkerModel, state: WalkerState, tolerances: Tolerances | None = None) -> None:
        self.model = model
        self.state = WalkerState(*(float(v) for v in state))
        self.time = 0.0
        self.x_offset = 0.0
        self.steps = 0
        self._p = model.engine_array.copy()
        set_law(self._p, LAW_HELD)
        (tolerances or DEFAULT_TOLERANCES).apply(self._p)
        self._h_guess = 1e-3
        self._strikes = np.empty((_MAX_STRIKES_PER_TICK, 1 + 11))
        self._out = np.empty(_w.TICK_SIZE)

    def reset(self, state: WalkerState) -> None:
        self.state = WalkerState(*(float(v) for v in state))
        self.time = 0.0
        self.x_offset = 0.0
        self.steps = 0

    def applied_torque(self, command: tuple[float, float]) -> tuple[float, float]:
        return self.model.applied_torque(self.state, command)

    def advance(self, dt: float, command: tuple[float, float]) -> TickResult:
        """Advance by dt with the command held; locate, reset and continue at heel strikes."""
        p = self._p
        p[U1] = command[0]
        p[U2] = command[1]
        out = self._out
        code, n = _w.tick(
            p,
            np.array(self.state),
            self.time,
            float(dt),
            self.x_offset,
            self.steps,
            self._h_guess,
            self._strikes,
            out,
        )
        v: list[float] = out.tolist()
        self._h_guess = v[_w.T_H]
        if code == UNDERFLOW:
            st = tuple(v[_w.T_ERROR_Y : _w.T_ERROR_Y + 4])
            raise FloatingPointError(f"step size underflow at t={v[_w.T_ERROR_T]:.9f} s, state={st}")
        if code == _w.NON_FINITE:
            raise FloatingPointError(f"non-finite state at t={v[_w.T_ERROR_T]:.6f} s")
        if code == SINGULAR_IMPACT:
            raise ZeroDivisionError("singular matrix in impact solve")
        if code == _w.TOO_MANY_STRIKES:
            raise FloatingPointError(f"more than {_MAX_STRIKES_PER_TICK} heel strikes in one tick")
        strikes = [(row[0], ImpactResult.from_values(row[1:])) for row in self._strikes[:n].tolist()]
        self.state = WalkerState(v[0], v[1], v[2], v[3])
        self.time = self.time + float(dt)
        self.x_offset = v[_w.T_X_OFFSET]
        self.steps = int(v[_w.T_STEPS])
        return TickResult(strikes, v[_w.T_WORK], v[_w.T_WORK + 1], v[_w.T_WORK + 2])
