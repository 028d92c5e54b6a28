"""The equations of motion of walker_sim.model against the point-mass mechanics they come from.

Nothing here trusts the model's own formulas. The reference is the geometry of Fig. 1 / Fig. 7
written out from its definition (three point masses; the stance foot's arc of radius R rolls
without slip, so its centre is at (R theta1, R)), differentiated numerically:

* velocities are directional derivatives of the positions (5-point stencil, h = 1e-3: truncation
  ~h^4 = 1e-12, rounding ~1e-16 / h = 1e-13, so ~1e-12 relative);
* the mass matrix is sum_i m_i J_i^T J_i with J_i by the same stencil;
* C(theta, theta') theta' + g(theta) comes from Lagrange's equations, d/dt dL/dtheta' - dL/dtheta,
  by a second level of finite differences (error ~1e-13 / 1e-3 = 1e-10 relative).

Tolerances are stated per test, a few orders above these errors and far below any physics error.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Sequence

import pytest

from walker_sim.hybrid import engine_params
from walker_sim.integrator import integrate
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

Vec = list[float]
Mat = list[list[float]]
H = 1e-3  # finite-difference step (see the module docstring)


# --- the reference mechanics -----------------------------------------------------------------
def positions(p: WalkerParameters, t1: float, t2: float) -> list[tuple[float, float]]:
    """Stance-leg mass, hip, swing-leg mass in the stance frame, from the geometry alone.

    The stance foot is an arc of radius R (the dynamics radius: 0 for flat and virtual-flat feet)
    whose centre rolls without slip: it is at (R theta1, R). The hip is l - R above the centre
    along the stance leg, the stance mass a - R; the swing mass is b below the hip along the
    swing leg. Angles from the ground normal, positive forward.
    """
    R = rolling_radius(p)
    cx, cz = R * t1, R
    hip = (cx + (p.l - R) * math.sin(t1), cz + (p.l - R) * math.cos(t1))
    stance = (cx + (p.a - R) * math.sin(t1), cz + (p.a - R) * math.cos(t1))
    swing = (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))
    return [stance, hip, swing]


def rolling_radius(p: WalkerParameters) -> float:
    """R of the rolling contact: the semicircular feet's radius; flat and virtual-flat roll on a point."""
    return p.radius if p.feet is Feet.SEMICIRCULAR else 0.0


def masses(p: WalkerParameters) -> tuple[float, float, float]:
    return (p.mass_leg, p.mass_hip, p.mass_leg)


def d1(f: Callable[[float], float], h: float = H) -> float:
    """5-point central first derivative at 0."""
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def jacobians(p: WalkerParameters, t1: float, t2: float) -> list[Mat]:
    """J_i = d r_i / d theta (2x2) for each point mass."""
    out: list[Mat] = []
    for i in range(3):
        cols = [
            [d1(lambda s, i=i, k=k: positions(p, t1 + s, t2)[i][k]) for k in range(2)],
            [d1(lambda s, i=i, k=k: positions(p, t1, t2 + s)[i][k]) for k in range(2)],
        ]
        out.append([[cols[0][0], cols[1][0]], [cols[0][1], cols[1][1]]])
    return out


def velocities(p: WalkerParameters, st: Sequence[float]) -> list[tuple[float, float]]:
    """r_i' along theta' (directional derivative of the positions)."""
    t1, t2, w1, w2 = st
    return [
        (
            d1(lambda s, i=i: positions(p, t1 + s * w1, t2 + s * w2)[i][0]),
            d1(lambda s, i=i: positions(p, t1 + s * w1, t2 + s * w2)[i][1]),
        )
        for i in range(3)
    ]


def kinetic(p: WalkerParameters, st: Sequence[float]) -> float:
    return 0.5 * sum(
        m * (vx * vx + vz * vz) for m, (vx, vz) in zip(masses(p), velocities(p, st), strict=True)
    )


def potential(p: WalkerParameters, t1: float, t2: float, x_offset: float = 0.0) -> float:
    """Gravity g at the slope gamma: components g cos(gamma) along -z, g sin(gamma) along +x."""
    gn, gt = p.gravity * math.cos(p.slope), p.gravity * math.sin(p.slope)
    return sum(
        m * (gn * z - gt * (x + x_offset)) for m, (x, z) in zip(masses(p), positions(p, t1, t2), strict=True)
    )


def mass_matrix(p: WalkerParameters, t1: float, t2: float) -> Mat:
    out = [[0.0, 0.0], [0.0, 0.0]]
    for m, J in zip(masses(p), jacobians(p, t1, t2), strict=True):
        for r in range(2):
            for c in range(2):
                out[r][c] += m * (J[0][r] * J[0][c] + J[1][r] * J[1][c])
    return out


def lagrange_bias(p: WalkerParameters, st: Sequence[float]) -> tuple[Vec, Vec]:
    """(C theta', g) from Lagrange's equations with L = 1/2 theta'^T M theta' - P.

    d/dt (dL/dtheta') at theta'' = 0 is d/ds [M(theta + s theta') theta'], and dL/dtheta is
    d/dtheta (1/2 theta'^T M theta') - dP/dtheta, all by finite differences of the point masses.
    """
    t1, t2, w1, w2 = st

    def momentum(s: float, k: int) -> float:
        Ms = mass_matrix(p, t1 + s * w1, t2 + s * w2)
        return Ms[k][0] * w1 + Ms[k][1] * w2

    def kin(a1: float, a2: float) -> float:
        Ms = mass_matrix(p, a1, a2)
        return 0.5 * (Ms[0][0] * w1 * w1 + 2 * Ms[0][1] * w1 * w2 + Ms[1][1] * w2 * w2)

    dT = [d1(lambda s: kin(t1 + s, t2)), d1(lambda s: kin(t1, t2 + s))]
    coriolis = [d1(lambda s, k=k: momentum(s, k)) - dT[k] for k in range(2)]
    grav = [d1(lambda s: potential(p, t1 + s, t2)), d1(lambda s: potential(p, t1, t2 + s))]
    return coriolis, grav


def solve2(A: Sequence[Sequence[float]], b: Sequence[float]) -> Vec:
    det = A[0][0] * A[1][1] - A[0][1] * A[1][0]
    return [(A[1][1] * b[0] - A[0][1] * b[1]) / det, (A[0][0] * b[1] - A[1][0] * b[0]) / det]


PARAMS = [
    WalkerParameters(feet=Feet.FLAT, radius=0.0),
    WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=-0.1),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0, slope=0.03),
    # a < R: the stance mass sits below the arc centre; other masses, g, leg split
    WalkerParameters(
        feet=Feet.SEMICIRCULAR, radius=0.9, mass_hip=7.0, mass_leg=3.0, a=0.3, b=0.7, gravity=3.7
    ),
    WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5, slope=0.02),
]
IDS = [f"{p.feet.value}-R{p.radius}-slope{p.slope}-a{p.a}" for p in PARAMS]


def random_states(n: int, seed: int = 7) -> list[WalkerState]:
    rng = random.Random(seed)
    return [
        WalkerState(rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-2, 2), rng.uniform(-2, 2))
        for _ in range(n)
    ]


STATES = random_states(6)


# --- geometry ------------------------------------------------------------------------------------
@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_point_masses_and_com_match_geometry(p: WalkerParameters) -> None:
    # Same closed-form geometry evaluated two ways: agreement to rounding (1e-14 m).
    model = WalkerModel(p)
    R = rolling_radius(p)
    for st in STATES:
        ref = positions(p, st.theta1, st.theta2)
        got = model.point_masses(st.theta1, st.theta2)
        for r, g in zip(ref, got, strict=True):
            assert g == pytest.approx(r, abs=1e-14)
        assert model.hip_position(st.theta1) == pytest.approx(ref[1], abs=1e-14)
        # link lengths: both leg masses the model places are b from the hip
        for i in (0, 2):
            assert math.dist(got[i], got[1]) == pytest.approx(p.b, abs=1e-14)
        # CoM = sum m_i r_i / M (Eq. 33)
        com = [sum(m * r[k] for m, r in zip(masses(p), ref, strict=True)) / p.total_mass for k in range(2)]
        assert model.com_position(st.theta1, st.theta2) == pytest.approx(com, abs=1e-14)
        # contact point: directly below the stance arc's centre, at X = R theta1
        assert model.contact_x(st.theta1) == pytest.approx(R * st.theta1, abs=1e-15)
        # swing foot: lowest point of its arc above the ground
        hz = ref[1][1]
        centre_z = hz - (p.l - R) * math.cos(st.theta2)
        assert model.swing_foot_height(st.theta1, st.theta2) == pytest.approx(centre_z - R, abs=1e-14)


@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_rolling_contact_point_is_at_rest(p: WalkerParameters) -> None:
    # The material point of the stance foot at the contact has zero velocity (no slip): centre
    # velocity (from the geometry, by FD) plus omega x (contact - centre), omega = -theta1'.
    # FD accuracy 1e-12 m/s.
    R = rolling_radius(p)
    for st in STATES:
        w1 = st.dtheta1

        def centre(s: float, k: int, st: WalkerState = st) -> float:
            t1, t2, w1, w2 = st
            hip = positions(p, t1 + s * w1, t2 + s * w2)[1]
            ang = t1 + s * w1
            return (hip[0] - (p.l - R) * math.sin(ang), hip[1] - (p.l - R) * math.cos(ang))[k]

        vc = (d1(lambda s: centre(s, 0)), d1(lambda s: centre(s, 1)))
        # omega x r for r = (0, -R) and planar angular velocity omega = -theta1' (x fwd, z up)
        v_contact = (vc[0] + (-w1) * R, vc[1])
        assert v_contact == pytest.approx((0.0, 0.0), abs=1e-11)


@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_com_jacobian_velocity_and_delta_g(p: WalkerParameters) -> None:
    # J_g against the FD of the point-mass CoM (1e-10); X_g' of Eq. (34); det J_g of Eq. (6).
    model = WalkerModel(p)
    M = p.total_mass
    for st in STATES:
        Js = jacobians(p, st.theta1, st.theta2)
        ref = [
            [sum(m * J[r][c] for m, J in zip(masses(p), Js, strict=True)) / M for c in range(2)]
            for r in range(2)
        ]
        got = model.com_jacobian(st.theta1, st.theta2)
        for r in range(2):
            assert got[r] == pytest.approx(ref[r], abs=1e-10)
        vel = velocities(p, st)
        vg = [sum(m * v[k] for m, v in zip(masses(p), vel, strict=True)) / M for k in range(2)]
        assert model.com_velocity(st) == pytest.approx(vg, abs=1e-10)
        mjx = model.mass_weighted_com_jacobian_x(st.theta1, st.theta2)
        assert mjx == pytest.approx([M * ref[0][0], M * ref[0][1]], abs=1e-9)
        det = ref[0][0] * ref[1][1] - ref[0][1] * ref[1][0]
        assert model.delta_g(st.theta1, st.theta2) == pytest.approx(det, abs=1e-10)
        if rolling_radius(p) == 0.0:
            # Eq. (6): Delta_g = -m b (m_H l + m a + m l) sin(theta1 - theta2) / M^2
            k0 = p.mass_hip * p.l + p.mass_leg * p.a + p.mass_leg * p.l
            eq6 = -p.mass_leg * p.b * k0 * math.sin(st.theta1 - st.theta2) / M**2
            assert model.delta_g(st.theta1, st.theta2) == pytest.approx(eq6, abs=1e-13)


# --- energies (Eq. 2) ---------------------------------------------------------------------------
@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_energies_equal_point_mass_energies(p: WalkerParameters) -> None:
    # 1/2 sum m v^2 and sum m g.r from the point masses; FD velocities are good to ~1e-12.
    model = WalkerModel(p)
    for st in STATES:
        ke = kinetic(p, st)
        assert model.kinetic_energy(st) == pytest.approx(ke, rel=1e-10, abs=1e-12)
        for x_off in (0.0, 1.7):
            pe = potential(p, st.theta1, st.theta2, x_off)
            assert model.potential_energy(st, x_off) == pytest.approx(pe, abs=1e-11)
            assert model.mechanical_energy(st, x_off) == pytest.approx(ke + pe, abs=1e-10)


# --- Eq. (1)/(21): M, C theta', g against the point masses and Lagrange's equations ------------
@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_mass_matrix_equals_point_mass_kinematics(p: WalkerParameters) -> None:
    # sum_i m_i J_i^T J_i by FD (1e-12 relative): tolerance 1e-10 kg m^2.
    model = WalkerModel(p)
    for st in STATES:
        ref = mass_matrix(p, st.theta1, st.theta2)
        got = model.mass_matrix(st.theta1, st.theta2)
        for r in range(2):
            assert got[r] == pytest.approx(ref[r], abs=1e-10)


@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_coriolis_and_gravity_equal_lagrange(p: WalkerParameters) -> None:
    # Two levels of FD: ~1e-10 relative on terms of size ~1-200 N m; tolerance 1e-7 N m. A
    # dropped or mis-signed Coriolis entry is O(0.1-10) N m at these velocities.
    model = WalkerModel(p)
    for st in STATES:
        cor, grav = lagrange_bias(p, st)
        assert model.coriolis_term(st) == pytest.approx(cor, abs=1e-7)
        assert model.gravity_term(st.theta1, st.theta2) == pytest.approx(grav, abs=1e-7)
        bias = model.bias_term(st)
        assert bias == pytest.approx([cor[0] + grav[0], cor[1] + grav[1]], abs=2e-7)


def _law(u1: float, u2: float) -> Callable[[float, float, float, float], tuple[float, float]]:
    """A state-dependent command, so that the rhs really evaluates the torque at each state."""

    def torque(t1: float, t2: float, w1: float, w2: float) -> tuple[float, float]:
        return (u1 * math.cos(t1) + 0.1 * w2, u2 + 0.3 * t2 - 0.05 * w1)

    return torque


@pytest.mark.parametrize("p", PARAMS, ids=IDS)
def test_rhs_equals_accelerations_and_lagrange(p: WalkerParameters) -> None:
    # make_rhs (the integrator's fast closure) against model.accelerations (to rounding, 1e-12)
    # and against M^-1 (S u - C theta' - g) from the point masses (FD, 1e-7 rad/s^2). The applied
    # torque is the command for flat feet, drops u1 for semicircular feet, and replaces u1 by the
    # virtual ankle torque -M R g_n sin(theta1) for virtual-flat feet (Sec. V-B); the powers are
    # theta1' u1 + theta_H' u2 of the real actuators and theta1' u1_virtual (Eq. 3, 31).
    model = WalkerModel(p)
    law = _law(1.3, -0.7)
    rhs = model.make_rhs(law)
    gn = p.gravity * math.cos(p.slope)
    for st in STATES:
        c1, c2 = law(*st)
        if p.feet is Feet.FLAT:
            u = (c1, c2)
        elif p.feet is Feet.SEMICIRCULAR:
            u = (0.0, c2)
        else:
            u = (-p.total_mass * p.radius * gn * math.sin(st.theta1), c2)
        assert model.applied_torque(st, (c1, c2)) == pytest.approx(u, abs=1e-14)
        out = rhs(*st)
        assert out[0:2] == (st.dtheta1, st.dtheta2)
        acc = model.accelerations(st, u)
        assert out[2:4] == pytest.approx(acc, rel=1e-12, abs=1e-12)
        assert tuple(model.time_derivatives(st, u)) == pytest.approx((*st[2:], *acc), rel=1e-12, abs=1e-12)
        cor, grav = lagrange_bias(p, st)
        Su = (u[0] + u[1], -u[1])
        ref = solve2(mass_matrix(p, st.theta1, st.theta2), [Su[k] - cor[k] - grav[k] for k in range(2)])
        assert out[2:4] == pytest.approx(ref, abs=1e-7)
        p_hip = (st.dtheta1 - st.dtheta2) * u[1]
        if p.feet is Feet.FLAT:
            p_ankle = st.dtheta1 * u[0]
            assert out[4:7] == pytest.approx((p_ankle, p_hip, 0.0), abs=1e-13)
        else:
            assert out[4:7] == pytest.approx((0.0, p_hip, st.dtheta1 * u[0]), abs=1e-13)


def test_semicircular_r0_equals_flat_with_zero_ankle_torque() -> None:
    # Eq. (21) with R = 0 is Eq. (1) with u1 = 0: identical arithmetic up to rounding (1e-12).
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.04))
    semi = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0, slope=0.04))
    law = _law(2.0, 0.8)

    def no_ankle(t1: float, t2: float, w1: float, w2: float) -> tuple[float, float]:
        return (0.0, law(t1, t2, w1, w2)[1])

    rf, rs = flat.make_rhs(no_ankle), semi.make_rhs(law)  # semicircular must drop law's u1
    for st in random_states(20, seed=3):
        assert rs(*st) == pytest.approx(rf(*st), rel=1e-12, abs=1e-12)
        assert semi.mass_matrix(st.theta1, st.theta2) == flat.mass_matrix(st.theta1, st.theta2)
        assert semi.mechanical_energy(st) == pytest.approx(flat.mechanical_energy(st), rel=1e-14)


# --- Eq. (2)-(3): energy conservation in the passive swing --------------------------------------
SWINGS = [
    (WalkerParameters(feet=Feet.FLAT, radius=0.0), (-0.25, 0.25, 1.2, 0.3)),
    (WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525), (-0.2713, 0.2713, 1.0929, 0.3761)),
    (WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5), (-0.3, 0.3, 1.12, 0.84)),
    (WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=0.05), (-0.3, 0.3, 1.12, 0.84)),
    (WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), (-0.3, 0.3, 1.08, 0.81)),
]


@pytest.mark.parametrize(
    ("p", "y0"), SWINGS, ids=[f"{p.feet.value}-R{p.radius}-slope{p.slope}" for p, _ in SWINGS]
)
def test_energy_conserved_in_passive_swing(
    p: WalkerParameters, y0: tuple[float, float, float, float]
) -> None:
    # Zero torque from just after a heel strike to the next, integrated by the Integrator with
    # its default tolerances (rtol = atol = 1e-11). E is computed from the point masses (not by
    # the model), so a wrong term in the equations of motion shows up as drift. Tolerance: drift
    # < 1e-8 of the initial kinetic energy (stricter than of E, which contains an arbitrary
    # potential offset); measured ~1e-12. For virtual-flat feet the virtual ankle torque
    # -M R g_n sin(theta1) is conservative with potential -M R g_n cos(theta1): E + that is kept.
    model = WalkerModel(p)
    params = engine_params(model, make_law("passive", model).torque_flagged)
    gn = p.gravity * math.cos(p.slope)
    virtual = p.radius if p.feet is Feet.VIRTUAL_FLAT else 0.0

    def energy(y: Sequence[float]) -> float:
        return kinetic(p, y) + potential(p, y[0], y[1]) - p.total_mass * virtual * gn * math.cos(y[0])

    res = integrate(params, 0.0, y0, 2.0, event="armed", trajectory=True)
    pts = res.trajectory[1:]
    assert res.event, "the swing should end in a heel strike"
    assert res.t > 0.5 and len(pts) >= 15
    e0, ke0 = energy(y0), kinetic(p, y0)
    drift = max(abs(energy(y) - e0) for _, y in pts)
    assert drift < 1e-8 * ke0, drift / ke0
    # the passive swing did exchange energy between kinetic and potential: not a trivial pass
    assert max(abs(kinetic(p, y) - ke0) for _, y in pts) > 0.05 * ke0


# --- Sec. V-A: linearisation around theta = theta' = 0 --------------------------------------------
def _jac(f: Callable[[Sequence[float]], Sequence[float]], x0: Sequence[float], h: float = H) -> Mat:
    """Numerical Jacobian by the 5-point stencil (error ~h^4 = 1e-12 relative)."""
    cols = []
    for k in range(len(x0)):

        def fk(s: float, k: int = k) -> list[float]:
            x = list(x0)
            x[k] += s
            return list(f(x))

        n = len(fk(0.0))
        cols.append([d1(lambda s, i=i, fk=fk: fk(s)[i], h) for i in range(n)])
    return [[cols[c][r] for c in range(len(x0))] for r in range(len(cols[0]))]


@pytest.mark.parametrize("R", [0.0, 0.1, 0.5, 0.9])
def test_mass_matrix_at_zero_is_eq29_for_any_radius(R: float) -> None:
    # Eq. (29): M0 = [[m_H l^2 + m a^2 + m l^2, -m b l], [-m b l, m b^2]], free of R. Closed-form
    # algebra: rounding only (1e-12 kg m^2).
    p = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R)
    mh, m, a, b, l = p.mass_hip, p.mass_leg, p.a, p.b, p.l
    m0 = [[mh * l * l + m * a * a + m * l * l, -m * b * l], [-m * b * l, m * b * b]]
    got = WalkerModel(p).mass_matrix(0.0, 0.0)
    for r in range(2):
        assert got[r] == pytest.approx(m0[r], abs=1e-12)
    # and the point-mass mass matrix agrees (the R-dependence really cancels at theta = 0)
    ref = mass_matrix(p, 0.0, 0.0)
    for r in range(2):
        assert ref[r] == pytest.approx(m0[r], abs=1e-10)


@pytest.mark.parametrize("R", [0.1, 0.5, 0.9])
def test_gravity_linearisation_is_eq30(R: float) -> None:
    # Eq. (30): the semicircular gravity term is the flat one plus [M R g sin(theta1), 0]; to
    # first order, d g / d theta at 0 = [[-(m_H l + m l + m a) g + M R g, 0], [0, m b g]]. The
    # numerical Jacobian is good to ~1e-9 N m/rad on entries of ~170 N m/rad: tolerance 1e-7.
    semi = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R))
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    vflat = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=R))
    p = semi.params
    mh, m, a, b, l, g, M = p.mass_hip, p.mass_leg, p.a, p.b, p.l, p.gravity, p.total_mass
    k0 = mh * l + m * l + m * a
    flat_lin = [[-k0 * g, 0.0], [0.0, m * b * g]]
    semi_lin = [[-k0 * g + M * R * g, 0.0], [0.0, m * b * g]]
    j_semi = _jac(lambda th: semi.gravity_term(th[0], th[1]), [0.0, 0.0])
    j_flat = _jac(lambda th: flat.gravity_term(th[0], th[1]), [0.0, 0.0])
    for r in range(2):
        assert j_semi[r] == pytest.approx(semi_lin[r], abs=1e-7)
        assert j_flat[r] == pytest.approx(flat_lin[r], abs=1e-7)
    # semicircular = flat + virtual ankle torque: g_vf(theta) - S [u_virtual(theta1), 0]
    j_virtual = _jac(
        lambda th: (
            vflat.gravity_term(th[0], th[1])[0] - vflat.virtual_ankle_torque(th[0]),
            vflat.gravity_term(th[0], th[1])[1],
        ),
        [0.0, 0.0],
    )
    for r in range(2):
        assert j_virtual[r] == pytest.approx(semi_lin[r], abs=1e-7)
    assert vflat.virtual_ankle_torque(0.2) == pytest.approx(-M * R * g * math.sin(0.2), rel=1e-14)


@pytest.mark.parametrize("R", [0.0, 0.5])
def test_coriolis_linearisation_is_zero(R: float) -> None:
    # C(theta, theta') theta' is quadratic in theta': its Jacobian at 0 vanishes (Sec. V-A), for
    # both models. FD of a quadratic at 0: exact up to rounding (1e-12).
    for feet in (Feet.SEMICIRCULAR, Feet.VIRTUAL_FLAT):
        model = WalkerModel(WalkerParameters(feet=feet, radius=R))
        j = _jac(lambda x, model=model: model.coriolis_term(WalkerState(*x)), [0.0, 0.0, 0.0, 0.0])
        for row in j:
            assert row == pytest.approx([0.0] * 4, abs=1e-12)
        # ... and it is really quadratic: halving theta' quarters it
        st = WalkerState(0.2, -0.1, 1.0, 0.8)
        half = WalkerState(0.2, -0.1, 0.5, 0.4)
        assert model.coriolis_term(half) == pytest.approx(
            [0.25 * c for c in model.coriolis_term(st)], rel=1e-12
        )


@pytest.mark.parametrize("R", [0.3, 0.5])
def test_linearised_semicircular_equals_virtual_flat(R: float) -> None:
    # The state matrices d rhs / d x at x = 0 of the passive semicircular model and of the
    # virtual-flat model (flat dynamics + virtual ankle torque) coincide (Sec. V-A), and differ
    # from plain flat feet by the rolling effect. Tolerance 1e-8 on entries of O(10) 1/s^2.
    def state_matrix(p: WalkerParameters) -> Mat:
        rhs = WalkerModel(p).make_rhs(lambda *_: (0.0, 0.0))
        return _jac(lambda x: rhs(*x)[:4], [0.0, 0.0, 0.0, 0.0])

    a_semi = state_matrix(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R))
    a_vf = state_matrix(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=R))
    a_flat = state_matrix(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    for r in range(4):
        assert a_semi[r] == pytest.approx(a_vf[r], abs=1e-8)
    assert max(abs(a_semi[r][c] - a_flat[r][c]) for r in range(4) for c in range(4)) > 1.0
