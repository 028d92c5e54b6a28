"""The hybrid system: stance phase, heel-strike guard and reset, step by step or tick by tick.

Two drivers share the model, the guard, the reset map and the integrator:

* :func:`simulate_step` runs one walking step under a continuous state-feedback law (offline
  analysis, limit cycles, the CLI), and returns a :class:`StepRecord` or a :class:`Failure`.
* :class:`TickSimulator` advances a fixed tick with the torque held constant (zero-order hold),
  which is what the ROS simulator node does between controller commands. Heel strikes inside a
  tick are located, reset, and the tick continues.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from walker_sim.disturbances import (
    Push,
    PushResult,
    Terrain,
    apply_push,
    hit_riser,
    midstance_event,
    midstance_event_rate,
    step_guard,
    step_guard_rate,
    step_up_armed,
)
from walker_sim.guard import heel_strike_armed, heel_strike_guard, heel_strike_guard_rate
from walker_sim.impact import ImpactResult, heel_strike_reset
from walker_sim.integrator import Deriv, EventArmed, EventRate, EventValue, Integrator, State4, Tolerances
from walker_sim.model import TorqueFn, WalkerModel
from walker_sim.state import WalkerState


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
    z_offset: float = 0.0  # world z of the ground under this step's stance foot [m]
    ground_step: float = 0.0  # h: the ground beyond this step's heel strike is h lower [m]
    push: PushResult | None = None  # the push that acted during this step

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
    # off (fail_on_saturation False) can make the adaptive step crawl; then the step fails.
    max_integration_steps: int = 20_000


DEFAULT_TOLERANCES = Tolerances()
# Falls exactly as the simulator node defines them (its default fall_height, max_leg_angle and
# max_step_time; torques saturate rather than fail), for the robustness measures.
# A step whose integration stalls (saturation chattering, see max_integration_steps) counts as
# fallen too: in such states (stance leg rolling back, law at its limit) the walker is going down.
SIMULATOR_LIMITS = SimulationLimits(
    max_step_time=3.0,
    fail_on_saturation=False,
    fail_on_backward=False,
    fail_on_no_lift_off=False,
    max_integration_steps=1000,
)


def fall_reason(model: WalkerModel, theta1: float, fall_height: float, max_leg_angle: float) -> str | None:
    """Why the walker has fallen (hip too low, or stance leg lying down), or None if it stands."""
    hip_z = model.hip_position(theta1)[1]
    if hip_z < fall_height * model.l:
        return f"the hip fell below {fall_height * model.l:.3g} m ({fall_height:g} l; z_hip = {hip_z:.3f} m)"
    if abs(theta1) > max_leg_angle:
        return f"the stance leg is {theta1:.3f} rad from the ground normal (limit {max_leg_angle:g} rad)"
    return None


def _flagged_torque(
    law_torque: Callable[[float, float, float, float], tuple[float, float, bool]],
) -> TorqueFn:
    def torque(t1: float, t2: float, d1: float, d2: float) -> tuple[float, float]:
        u1, u2, _ = law_torque(t1, t2, d1, d2)
        return (u1, u2)

    return torque


def _as_tuple(state: WalkerState) -> State4:
    return (state.theta1, state.theta2, state.dtheta1, state.dtheta2)


def _segment_event(
    lR: float, ground_step: float, level_passed: bool
) -> tuple[EventValue, EventRate, EventArmed | None, bool]:
    """The heel-strike event for the ground step ahead: (value, rate, armed, final).

    ``final`` is False for the first stage of a step down (the level strike point is passed)."""
    if ground_step == 0.0:
        return heel_strike_guard, heel_strike_guard_rate, heel_strike_armed, True
    if ground_step > 0.0 and not level_passed:
        return heel_strike_guard, heel_strike_guard_rate, heel_strike_armed, False

    def value(y: State4) -> float:
        return step_guard(lR, ground_step, y)

    def rate(y: State4, dy: Deriv) -> float:
        return step_guard_rate(lR, y, dy)

    return value, rate, (None if ground_step > 0.0 else step_up_armed), True


def simulate_step(
    model: WalkerModel,
    torque_flagged: Callable[[float, float, float, float], tuple[float, float, bool]],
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

    ``torque_flagged`` is a law's :meth:`~walker_control.laws.ControlLaw.torque_flagged`.
    If ``trajectory`` is a list, the accepted integration points are appended to it. ``push``
    acts during the step (a zero push is no push at all); the ground beyond the heel strike is
    ``ground_step`` lower (see :mod:`walker_sim.disturbances`); ``z_offset`` is the world z of the
    current ground, for the record.
    """
    lim = limits or SimulationLimits()
    rhs = model.make_rhs(_flagged_torque(torque_flagged))
    integrator = Integrator(tolerances or DEFAULT_TOLERANCES)
    failure: list[Failure] = []
    saturated = [False]
    step_up = ground_step < 0.0

    accepted = [0]

    def watch(t: float, y: State4, dy: Deriv) -> bool:
        st = WalkerState(*y)
        if trajectory is not None:
            trajectory.append((t, st))
        accepted[0] += 1
        if accepted[0] > lim.max_integration_steps:
            failure.append(
                Failure(
                    FailureKind.SINGULARITY,
                    t,
                    st,
                    f"the integration stalled ({lim.max_integration_steps} steps: torques chattering at "
                    "their limit)",
                )
            )
            return True
        if torque_flagged(*y)[2]:
            saturated[0] = True
            if lim.fail_on_saturation:
                failure.append(
                    Failure(
                        FailureKind.SINGULARITY, t, st, "the control law hit its torque limit (singularity)"
                    )
                )
                return True
        fell = fall_reason(model, y[0], lim.fall_height, lim.max_leg_angle)
        if fell is not None:
            failure.append(Failure(FailureKind.FALL, t, st, fell))
            return True
        if y[2] <= 0.0 and lim.fail_on_backward:
            failure.append(
                Failure(FailureKind.BACKWARD, t, st, "the stance leg rotates backwards (theta1' <= 0)")
            )
            return True
        if step_up and hit_riser(y):
            failure.append(
                Failure(
                    FailureKind.FALL,
                    t,
                    st,
                    f"the swing foot hit the riser of the {-ground_step:.4g} m step up (it did not clear it)",
                )
            )
            return True
        return False

    if trajectory is not None:
        trajectory.append((t_start, start))
    pending = push if push is not None and not push.is_zero else None
    pushed: PushResult | None = None
    lR = model.l - model.R
    t_limit = t_start + lim.max_step_time
    t, y = t_start, _as_tuple(start)
    quad: tuple[float, float, float] | None = None  # summed over the segments
    level_passed = False
    event: EventValue
    rate: EventRate
    armed: EventArmed | None
    while True:
        if pending is not None and pending.at is None:  # run to midstance, where the push acts
            event, rate, armed, final = midstance_event, midstance_event_rate, None, False
            t_stop = t_limit
        else:
            event, rate, armed, final = _segment_event(lR, ground_step, level_passed)
            t_stop = t_limit if pending is None or pending.at is None else min(t_limit, t_start + pending.at)
        res = integrator.integrate(
            rhs,
            t,
            y,
            t_stop,
            event=event,
            event_rate=rate,
            armed=armed,
            on_step=watch,
        )
        q = res.quad
        quad = q if quad is None else (quad[0] + q[0], quad[1] + q[1], quad[2] + q[2])
        if failure:
            return failure[0]
        t, y = res.t, res.y
        if pending is not None and (res.event if pending.at is None else not res.event and t < t_limit):
            pushed = apply_push(model, WalkerState(*y), pending.px, pending.pz, t)
            y = _as_tuple(pushed.after)
            pending = None
            if trajectory is not None:
                trajectory.append((t, pushed.after))
            continue
        if not res.event:
            return Failure(
                FailureKind.NO_HEEL_STRIKE,
                res.t,
                WalkerState(*res.y),
                f"no heel strike within {lim.max_step_time:g} s",
            )
        if not final:
            level_passed = True
            continue
        break
    end = WalkerState(*y)
    assert quad is not None
    impact = heel_strike_reset(model, end)
    if not impact.trailing_foot_lifts and lim.fail_on_no_lift_off:
        return Failure(FailureKind.NO_LIFT_OFF, t, end, "the trailing foot does not leave the ground")
    x_g0 = model.com_position(start.theta1, start.theta2)[0] + x_offset
    x_g1 = model.com_position(end.theta1, end.theta2)[0] + x_offset
    return StepRecord(
        t_start=t_start,
        period=t - t_start,
        start=start,
        end=end,
        next_start=impact.state,
        x_offset=x_offset,
        step_length=x_g1 - x_g0,
        input_energy=quad[0],
        input_work=quad[1],
        virtual_ankle_work=quad[2],
        impact_loss=impact.energy_loss,
        saturated=saturated[0],
        impact=impact,
        z_offset=z_offset,
        ground_step=ground_step,
        push=pushed,
    )


def simulate(
    model: WalkerModel,
    torque_flagged: Callable[[float, float, float, float], tuple[float, float, bool]],
    start: WalkerState,
    steps: int,
    limits: SimulationLimits | None = None,
    tolerances: Tolerances | None = None,
    pushes: Mapping[int, Push] | None = None,
    terrain: Terrain | None = None,
) -> tuple[list[StepRecord], Failure | None]:
    """Walk ``steps`` steps from ``start``; stops at the first failure.

    ``pushes[i]`` acts during step i; ``terrain.height(i)`` is the ground step at the heel strike
    ending step i. The stance frame's world origin (x_offset, z_offset) follows the heel strikes.
    """
    records: list[StepRecord] = []
    t, x_offset, z_offset, state = 0.0, 0.0, 0.0, start
    for i in range(steps):
        h = terrain.height(i) if terrain is not None else 0.0
        push = pushes.get(i) if pushes else None
        out = simulate_step(
            model,
            torque_flagged,
            state,
            t,
            x_offset,
            limits,
            tolerances,
            push=push,
            ground_step=h,
            z_offset=z_offset,
        )
        if isinstance(out, Failure):
            return records, out
        records.append(out)
        t += out.period
        x_offset += out.impact.x_offset_advance
        z_offset -= h
        state = out.next_start
    return records, None


@dataclass
class TickResult:
    """What happened during one tick."""

    heel_strikes: list[tuple[float, ImpactResult]]
    input_energy: float
    input_work: float
    virtual_ankle_work: float
    ground_steps: list[float] = field(default_factory=list)  # h at each heel strike [m]


class TickSimulator:
    """Fixed-tick hybrid integration under zero-order-hold torques (the simulator node's core).

    The state (theta, x_offset, z_offset, time) is only replaced when a tick completes without
    error, so a bad command or a numerical failure never corrupts it. Disturbances: a push
    (:meth:`apply_push`, between ticks) and ground steps at the heel strikes (``terrain``, and
    ``ground_steps`` for single heel strikes by index, which take precedence).
    """

    def __init__(self, model: WalkerModel, state: WalkerState, tolerances: Tolerances | None = None) -> None:
        self.model = model
        self.state = state
        self.time = 0.0
        self.x_offset = 0.0
        self.z_offset = 0.0  # world z of the stance ground [m]
        self.steps = 0
        self.terrain: Terrain | None = None
        self.ground_steps: dict[int, float] = {}
        self.tripped: str | None = None  # the swing foot hit a step up's riser
        self._level_passed = False  # a step down's first stage is behind (see disturbances)
        self._integrator = Integrator(tolerances or DEFAULT_TOLERANCES)
        self._u = (0.0, 0.0)

        def held(t1: float, t2: float, d1: float, d2: float) -> tuple[float, float]:
            return self._u

        self._rhs = model.make_rhs(held)

    def reset(self, state: WalkerState) -> None:
        self.state = state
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
        self._u = command
        t, t_end = self.time, self.time + dt
        y: State4 = tuple(self.state)  # type: ignore[assignment]
        x_offset, z_offset, steps = self.x_offset, self.z_offset, self.steps
        level_passed = self._level_passed
        lR = self.model.l - self.model.R
        strikes: list[tuple[float, ImpactResult]] = []
        heights: list[float] = []
        w = [0.0, 0.0, 0.0]
        while True:
            h = self.next_ground_step(steps)
            event, rate, armed, final = _segment_event(lR, h, level_passed)
            res = self._integrator.integrate(
                self._rhs, t, y, t_end, event=event, event_rate=rate, armed=armed
            )
            w = [w[i] + res.quad[i] for i in range(3)]
            if not all(math.isfinite(v) for v in res.y):
                raise FloatingPointError(f"non-finite state at t={res.t:.6f} s")
            if not res.event:
                y = res.y
                break
            if not final:  # a step down: past the level strike point, now down to -h
                level_passed = True
                t, y = res.t, res.y
                if t_end - t <= 1e-12:
                    break
                continue
            impact = heel_strike_reset(self.model, WalkerState(*res.y))
            strikes.append((res.t, impact))
            heights.append(h)
            x_offset += impact.x_offset_advance
            z_offset -= h
            steps += 1
            level_passed = False
            t, y = res.t, tuple(impact.state)  # type: ignore[assignment]
            if t_end - t <= 1e-12:
                break
        if self.next_ground_step(steps) < 0.0 and hit_riser(y):
            self.tripped = f"the swing foot hit the riser of a {-self.next_ground_step(steps):.4g} m step up"
        self.state = WalkerState(*y)
        self.time, self.x_offset, self.z_offset, self.steps = t_end, x_offset, z_offset, steps
        self._level_passed = level_passed
        for i in [i for i in self.ground_steps if i < steps]:
            del self.ground_steps[i]
        return TickResult(strikes, w[0], w[1], w[2], heights)
