"""Equations of motion of the compass-like biped, Eq. (1) and Eq. (21).

One class serves the three foot models. With rolling radius R (R = 0 for flat and virtual-flat
feet) the semicircular model of Eq. (21) contains the flat one of Eq. (1) as R = 0, and

    M(theta) theta'' + C(theta, theta') theta' + g(theta) = S u,   S = [[1, 1], [0, -1]]      (1), (21)

with u = [u1 (ankle), u2 (hip)]. The semicircular model has no ankle actuator, S = [1, -1]^T u_H,
which is the same S with u1 = 0. The virtual-flat model (Sec. V-B) is Eq. (1) whose ankle torque
is the virtual one, u1 = -M R g sin(theta1) (Eq. 30).

Ground frame: x forward along the ground, z along its normal. On a slope gamma (positive
downhill) gravity has the components g_n = g cos(gamma) along -z and g_t = g sin(gamma) along +x,
so the slope adds the uniform "virtual gravity" term of Eq. (8) with g tan(phi) -> g_t.

Everything here is plain float arithmetic (closed-form 2x2 algebra) for the analysis; the
integration runs in the compiled engine (walker_sim.engine), whose parameter array is
:attr:`WalkerModel.engine_array` and whose right-hand side :meth:`WalkerModel.make_rhs` wraps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine.dynamics import stance_rhs
from walker_sim.engine.layout import LAW, LAW_HELD, U1, U2, model_array
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

Vec2 = tuple[float, float]
Mat2 = tuple[tuple[float, float], tuple[float, float]]
TorqueFn = Callable[[float, float, float, float], tuple[float, float]]
# (theta', theta'', ankle power, hip power, virtual ankle power): see make_rhs.
Deriv = tuple[float, float, float, float, float, float, float]
Rhs = Callable[[float, float, float, float], Deriv]

# S of Eq. (1); S @ S = I, so S^-1 = S.
S: Mat2 = ((1.0, 1.0), (0.0, -1.0))


class WalkerModel:
    """Mass matrix, bias term, energies and CoM kinematics for one parameter record."""

    def __init__(self, params: WalkerParameters) -> None:
        self.params = params
        p = params
        self.feet = p.feet
        self.R = p.dynamics_radius
        self.m_h = p.mass_hip
        self.m = p.mass_leg
        self.a = p.a
        self.b = p.b
        self.l = p.l
        self.M = p.total_mass
        self.g = p.gravity
        self.g_n = p.gravity * math.cos(p.slope)
        self.g_t = p.gravity * math.sin(p.slope)
        R, m, m_h, a, b, l = self.R, self.m, self.m_h, self.a, self.b, self.l
        # K0 = m_H l + m a + m l (Eq. 6, 33); K = K0 - M R is the gravity arm of Eq. (21).
        self.K0 = m_h * l + m * a + m * l
        self.K = self.K0 - self.M * R
        # M11 = A0 + A1 cos(theta1)  (Eq. 21)
        self.A0 = m * (R * R + (a - R) ** 2) + (m_h + m) * (R * R + (l - R) ** 2)
        self.A1 = 2.0 * R * (m * (a - R) + (m_h + m) * (l - R))
        self.mb = m * b
        self.M22 = m * b * b
        # Virtual ankle torque gain M R g_n (Eq. 30), only in the virtual-flat model.
        self.virtual_gain = self.M * p.radius * self.g_n if p.feet is Feet.VIRTUAL_FLAT else 0.0

    # --- Eq. (21): the terms of the equation of motion -------------------------------------
    def mass_matrix(self, theta1: float, theta2: float) -> Mat2:
        """M(theta) of Eq. (21); R = 0 gives Eq. (1)."""
        m12 = -self.mb * (self.R * math.cos(theta2) + (self.l - self.R) * math.cos(theta1 - theta2))
        return ((self.A0 + self.A1 * math.cos(theta1), m12), (m12, self.M22))

    def coriolis_term(self, state: WalkerState) -> Vec2:
        """C(theta, theta') theta' of Eq. (21)."""
        t1, t2, d1, d2 = state
        s_h = math.sin(t1 - t2)
        h1 = (
            -0.5 * self.A1 * math.sin(t1) * d1 * d1
            + self.mb * (self.R * math.sin(t2) - (self.l - self.R) * s_h) * d2 * d2
        )
        h2 = self.mb * (self.l - self.R) * s_h * d1 * d1
        return (h1, h2)

    def gravity_term(self, theta1: float, theta2: float) -> Vec2:
        """g(theta) of Eq. (21), generalised to a slope: dP/dtheta with P as in potential_energy."""
        jx1, jx2 = self._mass_weighted_jx(theta1, theta2)
        return (
            -self.K * self.g_n * math.sin(theta1) - self.g_t * jx1,
            self.mb * self.g_n * math.sin(theta2) - self.g_t * jx2,
        )

    def bias_term(self, state: WalkerState) -> Vec2:
        """C(theta, theta') theta' + g(theta): everything on the left of Eq. (21) but M theta''."""
        c1, c2 = self.coriolis_term(state)
        g1, g2 = self.gravity_term(state.theta1, state.theta2)
        return (c1 + g1, c2 + g2)

    def virtual_ankle_torque(self, theta1: float) -> float:
        """-M R g sin(theta1) (Eq. 30) in the virtual-flat model, else 0."""
        return -self.virtual_gain * math.sin(theta1)

    def applied_torque(self, state: WalkerState, command: Vec2) -> Vec2:
        """The torques [u1, u2] acting on the robot: the command, plus the virtual ankle torque."""
        if self.feet is Feet.VIRTUAL_FLAT:
            return (self.virtual_ankle_torque(state.theta1), command[1])
        if self.feet is Feet.SEMICIRCULAR:
            return (0.0, command[1])
        return command

    def accelerations(self, state: WalkerState, u: Vec2) -> Vec2:
        """theta'' = M^-1 (S u - C theta' - g), u the applied torques."""
        (m11, m12), (_, m22) = self.mass_matrix(state.theta1, state.theta2)
        c1, c2 = self.bias_term(state)
        r1 = u[0] + u[1] - c1
        r2 = -u[1] - c2
        det = m11 * m22 - m12 * m12
        return ((m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det)

    def time_derivatives(self, state: WalkerState, u: Vec2) -> WalkerState:
        """[theta', theta''] for applied torques u (use :meth:`applied_torque` first)."""
        dd1, dd2 = self.accelerations(state, u)
        return WalkerState(state.dtheta1, state.dtheta2, dd1, dd2)

    @cached_property
    def engine_array(self) -> NDArray[np.float64]:
        """The compiled engine's parameter array of this model (law slots: passive)."""
        return model_array(self)

    def make_rhs(self, torque: TorqueFn) -> Rhs:
        """(t1, t2, d1, d2) -> (d1, d2, dd1, dd2, p_ankle, p_hip, p_virtual), the engine's stance_rhs.

        ``torque`` returns the commanded [u1, u2], held for the evaluation; the engine adds the
        virtual ankle torque (virtual-flat) or drops u1 (semicircular), as :meth:`applied_torque`
        does. The powers are the real actuators' theta1' u1 and theta_H' u2 (their sum is
        theta'^T S u, Eq. 3) and the virtual ankle's theta1' u1 (Eq. 31), all signed.
        """
        p = self.engine_array.copy()
        p[LAW] = LAW_HELD

        def rhs(t1: float, t2: float, d1: float, d2: float) -> Deriv:
            u1, u2 = torque(t1, t2, d1, d2)
            p[U1] = u1
            p[U2] = u2
            out: Deriv = stance_rhs(p, float(t1), float(t2), float(d1), float(d2))
            return out

        return rhs

    # --- Eq. (2): energies -------------------------------------------------------------------
    def kinetic_energy(self, state: WalkerState) -> float:
        (m11, m12), (_, m22) = self.mass_matrix(state.theta1, state.theta2)
        d1, d2 = state.dtheta1, state.dtheta2
        return 0.5 * (m11 * d1 * d1 + 2.0 * m12 * d1 * d2 + m22 * d2 * d2)

    def potential_energy(self, state: WalkerState, x_offset: float = 0.0) -> float:
        """P = g_n sum(m_i z_i) - g_t M X_g; x_offset is the stance frame's world x (slope only)."""
        x_g, z_g = self.com_position(state.theta1, state.theta2)
        return self.M * (self.g_n * z_g - self.g_t * (x_g + x_offset))

    def mechanical_energy(self, state: WalkerState, x_offset: float = 0.0) -> float:
        """E of Eq. (2)."""
        return self.kinetic_energy(state) + self.potential_energy(state, x_offset)

    # --- Eq. (33)-(34): centre of mass ---------------------------------------------------------
    def com_position(self, theta1: float, theta2: float) -> Vec2:
        """r_g = [X_g, Z_g] in the stance frame (origin: the contact point at theta1 = 0), Eq. (33)."""
        R, M = self.R, self.M
        x_g = R * (theta1 - math.sin(theta1)) + (self.K0 * math.sin(theta1) - self.mb * math.sin(theta2)) / M
        z_g = R + (self.K * math.cos(theta1) - self.mb * math.cos(theta2)) / M
        return (x_g, z_g)

    def com_jacobian(self, theta1: float, theta2: float) -> Mat2:
        """J_g with r_g' = J_g theta' (Sec. II-B)."""
        R, M = self.R, self.M
        return (
            (R * (1.0 - math.cos(theta1)) + self.K0 / M * math.cos(theta1), -self.mb / M * math.cos(theta2)),
            (-self.K / M * math.sin(theta1), self.mb / M * math.sin(theta2)),
        )

    def com_velocity(self, state: WalkerState) -> Vec2:
        """r_g' = [X_g', Z_g'] (Eq. 34 for X_g')."""
        (j11, j12), (j21, j22) = self.com_jacobian(state.theta1, state.theta2)
        return (j11 * state.dtheta1 + j12 * state.dtheta2, j21 * state.dtheta1 + j22 * state.dtheta2)

    def delta_g(self, theta1: float, theta2: float) -> float:
        """det(J_g); Eq. (6) for R = 0, zero at the singularity theta1 = theta2."""
        (j11, j12), (j21, j22) = self.com_jacobian(theta1, theta2)
        return j11 * j22 - j12 * j21

    def _mass_weighted_jx(self, theta1: float, theta2: float) -> Vec2:
        """M J_Xg = sum_i m_i J_Xi (Eq. 8 and 9): the generalised force of a unit force along x."""
        c1 = math.cos(theta1)
        return (self.M * self.R * (1.0 - c1) + self.K0 * c1, -self.mb * math.cos(theta2))

    def mass_weighted_com_jacobian_x(self, theta1: float, theta2: float) -> Vec2:
        """sum_i m_i J_Xi(theta)^T of Eq. (8)."""
        return self._mass_weighted_jx(theta1, theta2)

    # --- geometry (stance frame) ---------------------------------------------------------------
    def contact_x(self, theta1: float) -> float:
        """X of the stance foot's contact point, R theta1 (Sec. IV-C); the ZMP of this model."""
        return self.R * theta1

    def hip_position(self, theta1: float) -> Vec2:
        return (
            self.R * theta1 + (self.l - self.R) * math.sin(theta1),
            self.R + (self.l - self.R) * math.cos(theta1),
        )

    def point_masses(self, theta1: float, theta2: float) -> tuple[Vec2, Vec2, Vec2]:
        """Stance-leg mass, hip, swing-leg mass positions in the stance frame."""
        R = self.R
        s1, c1 = math.sin(theta1), math.cos(theta1)
        hx, hz = self.hip_position(theta1)
        stance = (R * theta1 + (self.a - R) * s1, R + (self.a - R) * c1)
        swing = (hx - self.b * math.sin(theta2), hz - self.b * math.cos(theta2))
        return stance, (hx, hz), swing

    def swing_foot_height(self, theta1: float, theta2: float) -> float:
        """Lowest point of the swing foot above the ground: (l - R)(cos theta1 - cos theta2)."""
        return (self.l - self.R) * (math.cos(theta1) - math.cos(theta2))
