"""Heel strike: the inelastic impact, the leg swap and the stance-foot bookkeeping.

Floating-base impulse method (design.md; Hurmuzlu & Marghitu; Grizzle's "impact model"). Free
coordinates q = [x_h, z_h, theta1, theta2] (hip position and both leg angles). Just before impact
the old stance foot rolls without slip, so q'^- follows from theta'^-. The new contact point is the
material point of the swing foot's arc that touches the ground; with J its velocity Jacobian,

    M_e(q) (q'^+ - q'^-) = J^T Lambda,     J q'^+ = 0,

i.e. a perfectly inelastic impact with no slip and no bounce. No impulse acts at the hip, so the
trailing leg's angular momentum about the hip and the whole robot's about the new contact point are
conserved (checked in the tests). R = 0 is Goswami's compass gait. Then the legs swap roles.

The arithmetic is the compiled kernel walker_sim.engine.impact.heel_strike; this module wraps it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from walker_sim.engine.impact import IMPACT_SIZE, heel_strike
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState


@dataclass(frozen=True)
class ImpactResult:
    """The post-impact state (legs swapped) and what the impact did."""

    state: WalkerState
    x_offset_advance: float  # how far the stance frame's origin moved along the ground [m]
    impulse: tuple[float, float]  # ground impulse [Lambda_x, Lambda_z] on the new stance foot [N s]
    energy_loss: float  # kinetic energy dissipated [J] (>= 0)
    trailing_foot_lifts: bool  # the old stance foot leaves the ground (no double support)

    @classmethod
    def from_values(cls, v: list[float]) -> ImpactResult:
        """From the kernel's out[] as Python floats."""
        return cls(WalkerState(v[0], v[1], v[2], v[3]), v[4], (v[5], v[6]), v[7], v[8] != 0.0)


def _impact(model: WalkerModel, state: WalkerState) -> list[float]:
    out = np.empty(IMPACT_SIZE)
    t1, t2, d1, d2 = (float(v) for v in state)
    if not heel_strike(model.engine_array, t1, t2, d1, d2, out):
        raise ZeroDivisionError("singular matrix in impact solve")
    values: list[float] = out.tolist()
    return values


def impact_velocities(model: WalkerModel, state: WalkerState) -> tuple[list[float], tuple[float, float]]:
    """Solve the impulse equations; returns (q'^+, Lambda) in the pre-impact leg labelling."""
    v = _impact(model, state)
    return [v[9], v[10], v[3], v[2]], (v[5], v[6])


def heel_strike_reset(model: WalkerModel, state: WalkerState) -> ImpactResult:
    """The reset map of the hybrid system: impact, leg swap and the stance frame's advance."""
    return ImpactResult.from_values(_impact(model, state))


def impact_pre_state(model: WalkerModel, impact: ImpactResult) -> WalkerState:
    """The state just before a heel strike, recovered from ImpactResult (which keeps the post state).

    The impact keeps the angles and maps the velocities linearly, post = A(theta) pre; A is
    obtained from the reset map itself applied to unit velocities, then inverted (2x2).
    """
    post = impact.state
    t1, t2 = post.theta2, post.theta1  # the legs swap at impact
    c1 = heel_strike_reset(model, WalkerState(t1, t2, 1.0, 0.0)).state
    c2 = heel_strike_reset(model, WalkerState(t1, t2, 0.0, 1.0)).state
    a11, a12, a21, a22 = c1.dtheta1, c2.dtheta1, c1.dtheta2, c2.dtheta2
    det = a11 * a22 - a12 * a21
    if det == 0.0:
        return WalkerState(t1, t2, 0.0, 0.0)
    d1 = (a22 * post.dtheta1 - a12 * post.dtheta2) / det
    d2 = (a11 * post.dtheta2 - a21 * post.dtheta1) / det
    return WalkerState(t1, t2, d1, d2)
