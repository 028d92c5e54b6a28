"""Disturbances: a push at the hip, and steps in the ground (terrain).

Push. An impulse P = (P_x, P_z) [N s] acts at the hip, instantaneously. The stance foot keeps its
contact (no slip, no lift-off; rolling X = R theta1 for round feet), so the legs' angles do not
jump and the generalised momentum jumps by the generalised impulse of P:

    M(theta) (theta'^+ - theta'^-) = J_H(theta)^T P,      J_H = d r_H / d (theta1, theta2)

with r_H = [R theta1 + (l - R) sin theta1, R + (l - R) cos theta1] (the stance-frame hip position
of :meth:`WalkerModel.hip_position`), so J_H = [[R + (l - R) cos theta1, 0], [-(l - R) sin theta1, 0]].
The ground supplies the rest of the change of the walker's linear momentum (the contact impulse,
reported). R is the radius of the model's own kinematics (0 for the virtual-flat model, whose
dynamics are Eq. 1's).

Ground step. The ground beyond the next heel strike is h lower (h > 0: a step down, h < 0: a step
up) and stays there. The swing sole's lowest point is (l - R)(cos theta1 - cos theta2) above the
current ground, so the heel strike is

    (l - R)(cos theta1 - cos theta2) + h = 0,

which for h = 0 is the level guard theta1 + theta2 = 0 (walker_sim.engine.dop853.event_value,
used unchanged then). A step down is found in two stages: the swing foot first passes the level strike point
(theta1 + theta2 crossing 0, as on level ground), then descends to -h. A step up lands while the
swing foot is ahead and still above the level strike point (theta1 > 0, theta2 < theta1); a
swing foot that reaches the level strike point without having landed has hit the riser (a fall).
The impact map of :mod:`walker_sim.impact` holds for any configuration, so the asymmetric one needs
nothing new; the stance frame's origin moves by the same advance, and its ground drops by h.

The velocity jump of a push is the compiled kernel walker_sim.engine.pushes.push_velocity_change
and the ground-step guards are the engine's event modes (walker_sim.engine.dop853); the Python
functions here state them for the analysis and the tests.
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass

from walker_sim.engine.pushes import push_velocity_change as _push_velocity_change
from walker_sim.errors import WalkerSimError
from walker_sim.model import Mat2, Vec2, WalkerModel
from walker_sim.state import WalkerState

State4 = tuple[float, float, float, float]

# Bounds of the inputs (a disturbance beyond them is a usage error, not a physics question).
MAX_PUSH = 1000.0  # N s: 50 times the default walker's momentum at walking speed
MAX_STEP_HEIGHT_FRACTION = 0.5  # |h| < 0.5 l


class DisturbanceError(WalkerSimError, ValueError):
    """A push or a ground step is malformed (NaN, too large); the message names it and the range."""


@dataclass(frozen=True)
class Push:
    """An impulse at the hip: at midstance (``at`` None: theta1 crossing 0) or ``at`` s after the
    step's heel strike."""

    px: float  # N s, forward along the ground
    pz: float = 0.0  # N s, along the ground normal
    at: float | None = None

    def __post_init__(self) -> None:
        check_push(self.px, self.pz)
        if self.at is not None and (not math.isfinite(self.at) or self.at < 0.0):
            raise DisturbanceError(f"push time at={self.at!r}: expected a finite number >= 0 s")

    @property
    def is_zero(self) -> bool:
        return self.px == 0.0 and self.pz == 0.0


@dataclass(frozen=True)
class PushResult:
    """What a push did."""

    time: float  # s
    impulse: Vec2  # (P_x, P_z) [N s]
    before: WalkerState
    after: WalkerState
    energy_change: float  # kinetic energy added (> 0) or removed (< 0) [J]
    contact_impulse: Vec2  # the ground's impulse on the stance foot [N s]


def check_push(px: float, pz: float, max_push: float = MAX_PUSH) -> None:
    """Finite components and |P| <= max_push, else DisturbanceError."""
    if not (math.isfinite(px) and math.isfinite(pz)):
        raise DisturbanceError(f"push ({px!r}, {pz!r}) N s: expected finite components")
    if math.hypot(px, pz) > max_push:
        raise DisturbanceError(
            f"push ({px:g}, {pz:g}) N s: |P| = {math.hypot(px, pz):g} exceeds the limit {max_push:g} N s"
        )


def validate_push(frame_id: str, x: float, y: float, z: float, max_push: float) -> Vec2 | str:
    """A push message (geometry_msgs/Vector3Stamped): (P_x, P_z), or the reason to reject it.

    Frame ``world`` (or empty), finite components, y = 0 (the model is planar), |P| <= max_push.
    """
    if frame_id not in ("world", ""):
        return f"frame_id {frame_id[:40]!r}: expected 'world' (x forward, z along the ground normal)"
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        return f"impulse ({x!r}, {y!r}, {z!r}) N s: expected finite components"
    if y != 0.0:
        return f"impulse y = {y!r} N s: expected 0 (the walker is planar: x forward, z normal)"
    if math.hypot(x, z) > max_push:
        return f"impulse |P| = {math.hypot(x, z):g} N s: expected at most max_push = {max_push:g} N s"
    return (x, z)


def check_step_height(h: float, leg_length: float) -> None:
    """A finite ground step with |h| < 0.5 l, else DisturbanceError."""
    limit = MAX_STEP_HEIGHT_FRACTION * leg_length
    if not math.isfinite(h) or abs(h) >= limit:
        raise DisturbanceError(
            f"ground step h={h!r} m: expected a finite number with |h| < {limit:g} m (0.5 l)"
        )


# --- push -------------------------------------------------------------------------------------
def hip_jacobian(model: WalkerModel, theta1: float) -> Mat2:
    """J_H = d r_H / d(theta1, theta2) of :meth:`WalkerModel.hip_position` (rolling X = R theta1)."""
    lR = model.l - model.R
    return ((model.R + lR * math.cos(theta1), 0.0), (-lR * math.sin(theta1), 0.0))


def push_velocity_change(model: WalkerModel, state: WalkerState, px: float, pz: float) -> Vec2:
    """dtheta' = M(theta)^-1 J_H(theta)^T P (the engine's kernel)."""
    d1, d2 = _push_velocity_change(
        model.engine_array, float(state.theta1), float(state.theta2), float(px), float(pz)
    )
    return (d1, d2)


def linear_momentum(model: WalkerModel, state: WalkerState) -> Vec2:
    """M r_g' [N s] (stance frame = world directions)."""
    vx, vz = model.com_velocity(state)
    return (model.M * vx, model.M * vz)


def push_result(
    model: WalkerModel, time: float, px: float, pz: float, before: WalkerState, after: WalkerState
) -> PushResult:
    """What the push P did between ``before`` and ``after`` (energy change, contact impulse)."""
    p0, p1 = linear_momentum(model, before), linear_momentum(model, after)
    return PushResult(
        time,
        (px, pz),
        before,
        after,
        model.kinetic_energy(after) - model.kinetic_energy(before),
        (p1[0] - p0[0] - px, p1[1] - p0[1] - pz),
    )


def apply_push(model: WalkerModel, state: WalkerState, px: float, pz: float, time: float = 0.0) -> PushResult:
    """The state just after the push P at ``time``; a zero push returns ``state`` itself."""
    if px == 0.0 and pz == 0.0:
        return PushResult(time, (px, pz), state, state, 0.0, (0.0, 0.0))
    dd1, dd2 = push_velocity_change(model, state, px, pz)
    after = WalkerState(state.theta1, state.theta2, state.dtheta1 + dd1, state.dtheta2 + dd2)
    return push_result(model, time, px, pz, state, after)


# --- ground step ------------------------------------------------------------------------------
def hit_riser(y: State4) -> bool:
    """On a step up: the swing foot reached the level strike point without landing on the step."""
    return y[0] > 0.0 and y[0] + y[1] >= 0.0


# --- terrain ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Terrain:
    """Ground steps at the heel strikes: ``steps[i]`` is h at the heel strike that ends step i
    (0 beyond the list). ``sigma``/``seed`` record how a random terrain was drawn."""

    steps: tuple[float, ...] = ()
    sigma: float = 0.0
    seed: int | None = None

    def height(self, index: int) -> float:
        return self.steps[index] if 0 <= index < len(self.steps) else 0.0

    def describe(self) -> dict[str, object]:
        if self.seed is not None:
            return {"kind": "random", "sigma": self.sigma, "seed": self.seed, "steps": len(self.steps)}
        if any(self.steps):
            return {"kind": "steps", "steps": list(self.steps)}
        return {"kind": "level"}


def terrain_from_steps(steps: Sequence[float], leg_length: float) -> Terrain:
    for h in steps:
        check_step_height(h, leg_length)
    return Terrain(tuple(float(h) for h in steps))


def random_terrain(sigma: float, seed: int, count: int, leg_length: float) -> Terrain:
    """``count`` steps h ~ N(0, sigma^2) from Python's Mersenne Twister seeded with ``seed``
    (reproducible on every platform), each clipped to |h| < 0.5 l."""
    if not math.isfinite(sigma) or not 0.0 <= sigma < MAX_STEP_HEIGHT_FRACTION * leg_length / 3.0:
        raise DisturbanceError(
            f"terrain sigma={sigma!r} m: expected a finite number in [0, {leg_length / 6.0:g}) m (l / 6)"
        )
    rng = random.Random(seed)
    limit = MAX_STEP_HEIGHT_FRACTION * leg_length * (1.0 - 1e-9)
    steps = tuple(max(-limit, min(limit, rng.gauss(0.0, sigma))) for _ in range(count))
    return Terrain(steps, sigma, seed)


def world_com(model: WalkerModel, state: WalkerState, x_offset: float, z_offset: float) -> Vec2:
    """The CoM in the world frame: the stance frame's origin is at (x_offset, z_offset)."""
    x_g, z_g = model.com_position(state.theta1, state.theta2)
    return (x_g + x_offset, z_g + z_offset)
