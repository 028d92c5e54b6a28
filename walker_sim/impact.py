"""Heel strike: the inelastic impact, the leg swap and the stance-foot bookkeeping.

Floating-base impulse method (design.md; Hurmuzlu & Marghitu; Grizzle's "impact model"). Free
coordinates q = [x_h, z_h, theta1, theta2] (hip position and both leg angles). Just before impact
the old stance foot rolls without slip, so q'^- follows from theta'^-. The new contact point is the
material point of the swing foot's arc that touches the ground; with J its velocity Jacobian,

    M_e(q) (q'^+ - q'^-) = J^T Lambda,     J q'^+ = 0,

i.e. a perfectly inelastic impact with no slip and no bounce. No impulse acts at the hip, so the
trailing leg's angular momentum about the hip and the whole robot's about the new contact point are
conserved (checked in the tests). R = 0 is Goswami's compass gait. Then the legs swap roles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from walker_sim.linalg import solve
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


def floating_base_mass_matrix(model: WalkerModel, theta1: float, theta2: float) -> list[list[float]]:
    """M_e of the point masses with the hip free: legs' masses at hip - b [sin, cos](theta_i)."""
    M, m, b = model.M, model.m, model.b
    c1, s1, c2, s2 = math.cos(theta1), math.sin(theta1), math.cos(theta2), math.sin(theta2)
    mb = m * b
    return [
        [M, 0.0, -mb * c1, -mb * c2],
        [0.0, M, mb * s1, mb * s2],
        [-mb * c1, mb * s1, mb * b, 0.0],
        [-mb * c2, mb * s2, 0.0, mb * b],
    ]


def contact_jacobian(model: WalkerModel, theta: float, radius: float) -> list[list[float]]:
    """Velocity Jacobian of the lowest material point of a foot of radius R on a leg at angle theta."""
    lR = model.l - radius
    return [[1.0, 0.0, 0.0, -lR * math.cos(theta) - radius], [0.0, 1.0, 0.0, lR * math.sin(theta)]]


def pre_impact_velocity(model: WalkerModel, state: WalkerState, radius: float) -> list[float]:
    """q'^- = [x_h', z_h', theta1', theta2'] with the stance foot rolling (radius R) without slip."""
    lR = model.l - radius
    d1 = state.dtheta1
    return [
        (radius + lR * math.cos(state.theta1)) * d1,
        -lR * math.sin(state.theta1) * d1,
        d1,
        state.dtheta2,
    ]


def impact_velocities(model: WalkerModel, state: WalkerState) -> tuple[list[float], tuple[float, float]]:
    """Solve the impulse equations; returns (q'^+, Lambda) in the pre-impact leg labelling."""
    radius = model.params.impact_radius
    me = floating_base_mass_matrix(model, state.theta1, state.theta2)
    jc = contact_jacobian(model, state.theta2, radius)
    qd = pre_impact_velocity(model, state, radius)
    # [[M_e, -J^T], [J, 0]] [q'^+, Lambda] = [M_e q'^-, 0]
    a = [[*me[i], -jc[0][i], -jc[1][i]] for i in range(4)]
    a += [[*jc[0], 0.0, 0.0], [*jc[1], 0.0, 0.0]]
    rhs = [sum(me[i][j] * qd[j] for j in range(4)) for i in range(4)] + [0.0, 0.0]
    x = solve(a, rhs)
    return x[:4], (x[4], x[5])


def heel_strike_reset(model: WalkerModel, state: WalkerState) -> ImpactResult:
    """The reset map of the hybrid system: impact, leg swap and the stance frame's advance."""
    qd_plus, impulse = impact_velocities(model, state)
    t1, t2 = state.theta1, state.theta2
    post = WalkerState(t2, t1, qd_plus[3], qd_plus[2])
    # Trailing foot: velocity of its lowest point after impact must point away from the ground.
    radius = model.params.impact_radius
    jt = contact_jacobian(model, t1, radius)
    vz_trailing = sum(jt[1][j] * qd_plus[j] for j in range(4))
    # Stance frame (origin = contact point at theta1 = 0) in the dynamics' own kinematics.
    R = model.R
    advance = R * (t1 - t2) + (model.l - R) * (math.sin(t1) - math.sin(t2))
    loss = model.kinetic_energy(state) - model.kinetic_energy(post)
    return ImpactResult(post, advance, impulse, loss, vz_trailing >= 0.0)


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
