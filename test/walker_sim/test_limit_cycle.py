"""Limit cycles (walker_sim.limit_cycle) and the paper's gait-level claims.

Each limit-cycle search costs 0.1-0.5 s, so the cycles are module-scoped fixtures shared by the
tests. The passive slope gait and the UVPDW gait are also re-derived end to end by an
independent implementation at the bottom of this file: point-mass Newton-Euler dynamics,
SciPy's solve_ivp and an impact solved from the two angular-momentum conservation laws.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from walker_sim.hybrid import Failure, StepRecord, simulate_step
from walker_sim.laws import make_law
from walker_sim.limit_cycle import (
    RESIDUAL_TOLERANCE,
    LimitCycle,
    PoincareMap,
    find_limit_cycle,
    to_section,
    to_state,
)
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState


class Gait:
    """A model, its law and the limit cycle found from the default grid."""

    def __init__(
        self,
        params: WalkerParameters,
        law: str,
        phi: float = 0.01,
        mu: float = 2.5,
        guess: tuple[float, float, float] | None = None,
    ) -> None:
        self.params = params
        self.model = WalkerModel(params)
        self.law = make_law(law, self.model, phi=phi, mu=mu)
        self.phi = phi
        self.cycle: LimitCycle = find_limit_cycle(self.model, self.law.torque_flagged, guess=guess)

    @property
    def step(self) -> StepRecord:
        assert self.cycle.converged, self.cycle.reason
        assert self.cycle.step is not None
        return self.cycle.step

    def pmap(self) -> PoincareMap:
        return PoincareMap(self.model, self.law.torque_flagged)


def flat(slope: float = 0.0) -> WalkerParameters:
    return WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=slope)


def semi(R: float) -> WalkerParameters:
    return WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R)


@functools.cache
def gait(params: WalkerParameters, law: str, phi: float = 0.01, mu: float = 2.5) -> Gait:
    """Each search runs once per test session and is shared by the tests that need it."""
    return Gait(params, law, phi, mu)


@pytest.fixture(scope="module")
def passive_0525() -> Gait:
    return gait(flat(0.0525), "passive")


@pytest.fixture(scope="module", params=[0.01, 0.02], ids=["phi0.01", "phi0.02"])
def uvpdw(request: pytest.FixtureRequest) -> Gait:
    return gait(semi(0.5), "uvpdw", phi=request.param)


@pytest.fixture(scope="module")
def virtual_flat() -> Gait:
    return gait(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), "uvpdw", phi=0.01)


@pytest.fixture(scope="module")
def ctr() -> dict[float, Gait]:
    return {mu: gait(flat(), "ctr", phi=0.02, mu=mu) for mu in (2.5, 8.0)}


# --- the Newton search itself --------------------------------------------------------------------
def _check_cycle(g: Gait) -> None:
    c = g.cycle
    assert c.converged and c.reason is None
    assert c.residual < RESIDUAL_TOLERANCE == 1e-9
    z = np.array(to_section(c.fixed_point))  # type: ignore[arg-type]
    # the fixed point on the section: just after heel strike, theta2 = -theta1, stance leg behind
    assert c.fixed_point == to_state(z)
    assert c.fixed_point.theta2 == -c.fixed_point.theta1  # type: ignore[union-attr]
    assert z[0] < 0.0
    # recomputed here: P(z) - z below 1e-9, and the stored step starts at z and ends on z
    pz = g.pmap()(z)
    assert not isinstance(pz, Failure)
    assert float(np.max(np.abs(np.asarray(pz) - z))) < 1e-9
    assert to_section(g.step.start) == pytest.approx(tuple(z), abs=0.0)
    assert to_section(g.step.next_start) == pytest.approx(tuple(z), abs=1e-9)
    assert len(c.multipliers) == 3
    assert c.max_multiplier == max(abs(m) for m in c.multipliers)
    assert [abs(m) for m in c.multipliers] == sorted((abs(m) for m in c.multipliers), reverse=True)


def test_passive_slope_gait_is_a_stable_fixed_point(passive_0525: Gait) -> None:
    # Goswami's / Drake's compass gait on 0.0525 rad (Table I masses): a stable period-1 gait
    # (all Floquet multipliers inside the unit circle; measured 0.58, 0.58, 0.13).
    _check_cycle(passive_0525)
    c = passive_0525.cycle
    assert c.stable
    assert 0.3 < c.max_multiplier < 0.9
    assert c.step is not None and c.step.input_work == 0.0
    # energy balance on the cycle: the potential drop M g sin(slope) dX_g feeds the impact loss
    p, s = passive_0525.params, passive_0525.step
    assert s.impact_loss == pytest.approx(
        p.total_mass * p.gravity * math.sin(p.slope) * s.step_length, rel=1e-8
    )


def test_guess_converges_to_same_cycle(passive_0525: Gait) -> None:
    # Newton from a rough guess lands on the grid's fixed point (to 1e-8: residual 1e-9 / (1 - 0.6)).
    c = find_limit_cycle(passive_0525.model, passive_0525.law.torque_flagged, guess=(-0.3, 1.2, 0.4))
    assert c.converged
    assert to_section(c.fixed_point) == pytest.approx(to_section(passive_0525.cycle.fixed_point), abs=1e-8)  # type: ignore[arg-type]


def test_newton_finds_unstable_cycles() -> None:
    # On a 0.08 rad slope the period-1 compass gait has lost stability (a multiplier of modulus
    # 1.18): Newton still finds it, `stable` is False, and iterating the map moves away from it.
    g = Gait(flat(0.08), "passive", guess=(-0.3, 1.2, 0.4))
    _check_cycle(g)
    assert not g.cycle.stable
    assert g.cycle.max_multiplier > 1.05
    pmap = g.pmap()
    z = np.array(to_section(g.cycle.fixed_point))  # type: ignore[arg-type]
    a = z + 1e-7 * np.array([1.0, 1.0, 1.0])
    for _ in range(12):
        out = pmap(a)
        assert not isinstance(out, Failure)
        a = out
    assert float(np.linalg.norm(a - z)) > 1e-6  # grew by > 10 x (1.18^12 = 7.3 along the mode)


def test_multipliers_predict_contraction(uvpdw: Gait) -> None:
    # UVPDW R = 0.5: one dominant real multiplier (0.77 / 0.62) and two tiny ones (< 0.03). After a
    # perturbation of 1e-6, the difference d_k = P^k(z + d) - P^k(z) aligns with the dominant mode
    # (the others decay relatively as (0.03 / 0.62)^k: measured 4e-5 after 5 steps), and from
    # then on each step scales |d_k| by max |multiplier|: to 2e-4 for steps 6-8 (nonlinear terms
    # are O(1e-6), the map's noise ~1e-11 / 1e-8 at the last step).
    c = uvpdw.cycle
    _check_cycle(uvpdw)
    assert c.stable
    assert abs(c.multipliers[0].imag) < 1e-12 and abs(c.multipliers[1]) < 0.1
    pmap = uvpdw.pmap()
    z = np.array(to_section(c.fixed_point))  # type: ignore[arg-type]
    a, b = z + 1e-6 * np.array([0.6, -0.5, 0.62]), z.copy()
    norms = [1e-6 * math.sqrt(0.6**2 + 0.5**2 + 0.62**2)]
    for _ in range(8):
        a, b = np.asarray(pmap(a)), np.asarray(pmap(b))
        norms.append(float(np.linalg.norm(a - b)))
    for k in range(6, 9):
        assert norms[k] / norms[k - 1] == pytest.approx(c.max_multiplier, abs=2e-4)
    # and over all 8 steps the perturbation shrank, by no more than max |multiplier|^8 allows
    assert norms[8] < norms[0]
    assert (norms[8] / norms[0]) ** (1 / 8) < c.max_multiplier * 1.05


def test_multipliers_are_eigenvalues_of_iterated_map(passive_0525: Gait) -> None:
    # Passive gait: a complex pair (|0.58|) and 0.13. The plain contraction factor
    # (|d_12| / |d_0|)^(1/12) approaches max |multiplier| only slowly with a rotating pair (within
    # 20 %); exactly, the iterates d_k = P^k(z + d) - P^k(z) obey the characteristic polynomial of
    # DP (Cayley-Hamilton), so its roots from a least-squares fit over d_0..d_8 must be the
    # multipliers: to 1e-4 (measured 1e-5: nonlinear terms O(1e-6), map noise 1e-11 / 1e-9).
    c = passive_0525.cycle
    pmap = passive_0525.pmap()
    z = np.array(to_section(c.fixed_point))  # type: ignore[arg-type]
    d0 = 1e-6
    a, b = z + d0 * np.array([1.0, -0.5, 0.7]) / math.sqrt(1.74), z.copy()
    ds = [a - b]
    for _ in range(12):
        a, b = np.asarray(pmap(a)), np.asarray(pmap(b))
        ds.append(a - b)
    rate = (float(np.linalg.norm(ds[12])) / d0) ** (1 / 12)
    assert rate == pytest.approx(c.max_multiplier, rel=0.2)
    A = np.column_stack([np.concatenate([ds[j + i] for j in range(6)]) for i in range(3)])
    coef = np.linalg.lstsq(A, np.concatenate([ds[j + 3] for j in range(6)]), rcond=None)[0]
    roots = sorted(np.roots([1.0, -coef[2], -coef[1], -coef[0]]), key=lambda r: (-abs(r), r.imag))
    mult = sorted(c.multipliers, key=lambda r: (-abs(r), r.imag))
    for r, m in zip(roots, mult, strict=True):
        assert abs(r - m) < 1e-4, (roots, mult)


# --- Eq. (27): UVPDW is maximally efficient --------------------------------------------------------
def test_uvpdw_specific_resistance_is_tan_phi(uvpdw: Gait) -> None:
    # Eq. (27): theta_H' u_H > 0 all along, so p / (M g v) = dE / (M g dX_g) = tan(phi); the
    # cycle's residual (1e-9) and quadrature (1e-11) allow 1e-6 relative easily (measured 1e-9).
    p, s = uvpdw.params, uvpdw.step
    assert s.specific_resistance(p.total_mass, p.gravity) == pytest.approx(math.tan(uvpdw.phi), rel=1e-6)
    assert s.input_energy == pytest.approx(s.input_work, rel=1e-12)
    assert s.speed == pytest.approx(s.step_length / s.period, rel=1e-15)
    # Sec. IV-B: theta1' > theta2' (theta_H' > 0) and u_H > 0 during the whole cycle
    traj: list[tuple[float, WalkerState]] = []
    simulate_step(uvpdw.model, uvpdw.law.torque_flagged, s.start, trajectory=traj)
    assert len(traj) > 10
    for _, st in traj:
        assert st.dtheta_h > 0.0
        assert uvpdw.law.torque(*st)[1] > 0.0


def test_uvpdw_reference_gait() -> None:
    # Regression against the documented gait (docs/core-api.md, R = 0.5, phi = 0.01): T = 0.824602 s,
    # step 0.595776 m, v = 0.722502 m/s, to the 6 digits given.
    s = gait(semi(0.5), "uvpdw", phi=0.01).step
    assert s.period == pytest.approx(0.824602, abs=1e-6)
    assert s.step_length == pytest.approx(0.595776, abs=1e-6)
    assert s.speed == pytest.approx(0.722502, abs=1e-6)


def test_cycle_energy_balance(uvpdw: Gait, virtual_flat: Gait) -> None:
    # On a cycle E(0+) repeats: what the hip (and virtual ankle) put in, the impact takes out, and
    # for VPDW-type laws that is M g tan(phi) dX_g (Eq. 11 integrated). 1e-8 relative.
    for g in (uvpdw, virtual_flat):
        p, s = g.params, g.step
        assert s.input_work + s.virtual_ankle_work == pytest.approx(s.impact_loss, rel=1e-8)
        assert s.input_work == pytest.approx(
            p.total_mass * p.gravity * math.tan(g.phi) * s.step_length, rel=1e-8
        )


# --- Eq. (31): the virtual ankle torque does no net work --------------------------------------------
def test_virtual_ankle_does_no_net_work(virtual_flat: Gait) -> None:
    # int theta1' (-M R g sin theta1) dt = M R g (cos theta1(T-) - cos theta1(0+)) = 0 because
    # theta1(0+) = -theta1(T-) on the cycle: |W| < 1e-6 J (measured ~1e-10), while the work up to
    # midstance, M R g (1 - cos theta1(0+)), is ~4 J: the torque is far from negligible.
    _check_cycle(virtual_flat)
    p, s = virtual_flat.params, virtual_flat.step
    assert abs(s.virtual_ankle_work) < 1e-6
    assert s.end.theta1 == pytest.approx(-s.start.theta1, abs=1e-9)
    half = p.total_mass * p.radius * p.gravity * (1.0 - math.cos(s.start.theta1))
    assert half > 1.0
    # Fig. 12: a gait like the semicircular one (step within 1 %, measured 0.1 %)
    sc = WalkerModel(semi(0.5))
    c = find_limit_cycle(sc, make_law("uvpdw", sc, phi=0.01).torque_flagged, guess=to_section(s.start))
    assert c.converged and c.step is not None
    assert s.step_length == pytest.approx(c.step.step_length, rel=1e-2)
    # and UVPDW on the virtual-flat model is as efficient: specific resistance tan(phi)
    assert s.specific_resistance(p.total_mass, p.gravity) == pytest.approx(math.tan(0.01), rel=1e-6)


# --- the rolling effect is what makes UVPDW walk ------------------------------------------------------
def test_uvpdw_point_feet_have_no_gait() -> None:
    # R = 0: no rolling effect, no virtual ankle torque, and the hip's central force cannot carry
    # the CoM over midstance (Sec. IV-C): no gait, and a reason saying why.
    model = WalkerModel(semi(0.0))
    law = make_law("uvpdw", model, phi=0.01)
    c = find_limit_cycle(model, law.torque_flagged)
    assert not c.converged
    assert not c.stable
    assert c.fixed_point is None and c.step is None and c.multipliers == []
    assert isinstance(c.reason, str) and c.reason.startswith("no gait")
    assert "because" in c.reason
    # even from the R = 0.5 gait's fixed point, Newton fails with a reason
    c2 = find_limit_cycle(model, law.torque_flagged, guess=(-0.3001, 1.1186, 0.8408))
    assert not c2.converged and isinstance(c2.reason, str) and c2.reason


def test_larger_radius_loses_less_at_impact_along_cycles() -> None:
    # Along the UVPDW cycles (phi = 0.01) the fraction of the pre-impact kinetic energy lost at
    # heel strike falls with R (measured 0.165, 0.143, 0.123; Sec. V-B), and the walker is faster.
    # (The absolute loss per step grows with the step length, as M g tan(phi) dX_g must.)
    fractions, speeds = [], []
    for R in (0.1, 0.3, 0.5):
        g = gait(semi(R), "uvpdw", phi=0.01)
        s = g.step
        fractions.append(s.impact_loss / g.model.kinetic_energy(s.end))
        speeds.append(s.speed)
    assert fractions[0] > fractions[1] + 0.01 > fractions[2] + 0.02
    assert speeds[0] < speeds[1] < speeds[2]


# --- Sec. III-B: CTR ---------------------------------------------------------------------------------
def test_ctr_faster_with_larger_mu(ctr: dict[float, Gait]) -> None:
    # Fig. 3 and [4]: at phi = 0.02 the walker is faster with mu = 8 than 2.5 (measured 0.573 vs
    # 0.498 m/s, i.e. 15 %). Both are VPDW: dE = M g tan(phi) dX_g over a step (Eq. 11, 1e-8).
    for g in ctr.values():
        _check_cycle(g)
        p, s = g.params, g.step
        assert s.input_work == pytest.approx(
            p.total_mass * p.gravity * math.tan(0.02) * s.step_length, rel=1e-8
        )
    assert ctr[8.0].step.speed > 1.05 * ctr[2.5].step.speed


# --- Sec. III-A: VPDW on level ground is passive walking on the virtual slope -------------------------
@pytest.mark.parametrize("phi", [0.02, 0.0525])
def test_vpdw_reproduces_passive_slope_walking(phi: float) -> None:
    # Uniform virtual gravity g tan(phi) along X on level ground is the slope walker in gravity
    # g / cos(phi): the same path, time scaled by sqrt(cos(phi)). Step length to 1e-8 relative,
    # period ratio sqrt(cos phi) to 1e-7, fixed point theta1 to 1e-8 and rates scaled by
    # 1/sqrt(cos phi) to 1e-7 (both cycles have residuals < 1e-9).
    slope = gait(flat(phi), "passive")
    vpdw = gait(flat(0.0), "vpdw", phi=phi)
    a, b = slope.step, vpdw.step
    assert b.step_length == pytest.approx(a.step_length, rel=1e-8)
    assert b.period / a.period == pytest.approx(math.sqrt(math.cos(phi)), rel=1e-7)
    za, zb = to_section(a.start), to_section(b.start)
    assert zb[0] == pytest.approx(za[0], abs=1e-8)
    scale = 1.0 / math.sqrt(math.cos(phi))
    assert zb[1] == pytest.approx(za[1] * scale, rel=1e-7)
    assert zb[2] == pytest.approx(za[2] * scale, rel=1e-7)
    assert vpdw.cycle.max_multiplier == pytest.approx(slope.cycle.max_multiplier, abs=1e-5)


# --- an independent implementation of the hybrid map ---------------------------------------------------
Pt = tuple[float, float]


class PointMassWalker:
    """Three point masses with a rolling stance foot of radius R, written out here (no model).

    Newton-Euler: M = sum m_i J_i^T J_i, bias = sum m_i J_i^T (J_i' theta') + dP/dtheta, with J_i
    and J_i' theta' in closed form from the positions
        stance = c + (a - R) e(theta1), hip = c + (l - R) e(theta1), swing = hip - b e(theta2),
        c = (R theta1, R), e(t) = (sin t, cos t).
    """

    def __init__(self, p: WalkerParameters) -> None:
        self.p = p
        # stance-phase rolling radius (flat and virtual-flat: a point); the heel strike of the
        # virtual-flat model is the semicircular feet's (Sec. V-B), so it rolls on p.radius
        self.R = p.radius if p.feet is Feet.SEMICIRCULAR else 0.0
        self.R_impact = p.radius
        self.virtual_gain = p.total_mass * p.radius * p.gravity * math.cos(p.slope)
        if p.feet is not Feet.VIRTUAL_FLAT:
            self.virtual_gain = 0.0
        self.ms = (p.mass_leg, p.mass_hip, p.mass_leg)
        self.gn, self.gt = p.gravity * math.cos(p.slope), p.gravity * math.sin(p.slope)

    def positions(self, t1: float, t2: float, R: float | None = None) -> list[Pt]:
        p, R = self.p, self.R if R is None else R
        hip = (R * t1 + (p.l - R) * math.sin(t1), R + (p.l - R) * math.cos(t1))
        st = (R * t1 + (p.a - R) * math.sin(t1), R + (p.a - R) * math.cos(t1))
        return [st, hip, (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))]

    def jac_and_drift(
        self, t1: float, t2: float, w1: float, w2: float, R: float | None = None
    ) -> list[tuple[list[list[float]], Pt]]:
        """Per mass: J (2x2) and the velocity-product acceleration J' theta'."""
        p, R = self.p, self.R if R is None else R
        s1, c1, s2, c2 = math.sin(t1), math.cos(t1), math.sin(t2), math.cos(t2)
        out = []
        for arm in (p.a - R, p.l - R):
            out.append(([[R + arm * c1, 0.0], [-arm * s1, 0.0]], (-arm * s1 * w1 * w1, -arm * c1 * w1 * w1)))
        (jh, ah) = out[1]
        js = [[jh[0][0], -p.b * c2], [jh[1][0], p.b * s2]]
        out.append((js, (ah[0] + p.b * s2 * w2 * w2, ah[1] + p.b * c2 * w2 * w2)))
        return out

    def velocities(self, t1: float, t2: float, w1: float, w2: float, R: float | None = None) -> list[Pt]:
        return [
            (J[0][0] * w1 + J[0][1] * w2, J[1][0] * w1 + J[1][1] * w2)
            for J, _ in self.jac_and_drift(t1, t2, w1, w2, R)
        ]

    def com_x_rate(self, y: Sequence[float]) -> float:
        v = self.velocities(*y)
        return sum(m * vi[0] for m, vi in zip(self.ms, v, strict=True)) / self.p.total_mass

    def rhs(
        self, u: Callable[[Sequence[float]], tuple[float, float]]
    ) -> Callable[[float, np.ndarray], list[float]]:
        def f(_t: float, y: np.ndarray) -> list[float]:
            t1, t2, w1, w2 = y
            M = np.zeros((2, 2))
            bias = np.zeros(2)
            for m, (J, acc) in zip(self.ms, self.jac_and_drift(t1, t2, w1, w2), strict=True):
                Jm = np.array(J)
                M += m * Jm.T @ Jm
                # inertial drift + gravity (force m (g_t, -g_n) moved to the left-hand side)
                bias += m * Jm.T @ (np.array(acc) - np.array([self.gt, -self.gn]))
            u1, u2 = u(y)
            if self.virtual_gain:
                u1 = -self.virtual_gain * math.sin(t1)  # the virtual ankle torque, Eq. (30)
            dd = np.linalg.solve(M, np.array([u1 + u2, -u2]) - bias)
            return [w1, w2, float(dd[0]), float(dd[1])]

        return f

    def impact(self, y: Sequence[float]) -> tuple[float, float, float]:
        """Post-impact section point (theta1+, theta1'+, theta2'+) from the conservation of the
        whole robot's angular momentum about the contact point and of the trailing leg's about
        the hip (post-impact velocities: the new stance foot rolls; linear in them: 2x2 solve)."""
        p, R = self.p, self.R_impact
        t1, t2 = y[0], y[1]
        r = self.positions(t1, t2, R)
        hip = r[1]
        P = (hip[0] - (p.l - R) * math.sin(t2), 0.0)  # lowest point of the swing foot's arc

        def moments(v: Sequence[Pt]) -> tuple[float, float]:
            # v labelled [old stance leg, hip, old swing leg]
            lp = sum(
                m * ((ri[0] - P[0]) * vi[1] - (ri[1] - P[1]) * vi[0])
                for m, ri, vi in zip(self.ms, r, v, strict=True)
            )
            lt = self.ms[0] * ((r[0][0] - hip[0]) * v[0][1] - (r[0][1] - hip[1]) * v[0][0])
            return (lp, lt)

        def post_velocities(o1: float, o2: float) -> list[Pt]:
            # new frame: stance angle t2 (old swing leg), swing angle t1 (old stance leg)
            new = self.velocities(t2, t1, o1, o2, R)
            return [new[2], new[1], new[0]]

        target = moments(self.velocities(*y, R=R))
        col1, col2 = moments(post_velocities(1.0, 0.0)), moments(post_velocities(0.0, 1.0))
        o = np.linalg.solve(np.array([[col1[0], col2[0]], [col1[1], col2[1]]]), np.array(target))
        return (t2, float(o[0]), float(o[1]))

    def step(
        self, z: Sequence[float], u: Callable[[Sequence[float]], tuple[float, float]]
    ) -> tuple[tuple[float, float, float], float, float]:
        """One step from section point z: (P(z), period, CoM advance)."""
        f = self.rhs(u)
        y0 = [z[0], -z[0], z[1], z[2]]

        def past_midstance(_t: float, y: np.ndarray) -> float:
            return float(y[0] - 0.05)

        def strike(_t: float, y: np.ndarray) -> float:
            return float(y[0] + y[1])

        past_midstance.terminal = True  # type: ignore[attr-defined]
        past_midstance.direction = 1  # type: ignore[attr-defined]
        strike.terminal = True  # type: ignore[attr-defined]
        strike.direction = 1  # type: ignore[attr-defined]
        kw = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12}
        a = solve_ivp(f, (0.0, 3.0), y0, events=past_midstance, **kw)  # type: ignore[call-overload]
        assert a.status == 1
        ym = a.y_events[0][0]
        assert ym[0] + ym[1] < 0.0  # swing foot still above the ground ahead
        b = solve_ivp(f, (a.t_events[0][0], 3.0), ym, events=strike, **kw)  # type: ignore[call-overload]
        assert b.status == 1
        y_end = b.y_events[0][0]
        x0 = self.com_x(y0)
        return self.impact(y_end), float(b.t_events[0][0]), self.com_x(y_end) - x0

    def com_x(self, y: Sequence[float]) -> float:
        r = self.positions(y[0], y[1])
        return sum(m * ri[0] for m, ri in zip(self.ms, r, strict=True)) / self.p.total_mass


def test_independent_implementation_passive_slope(passive_0525: Gait) -> None:
    # The fixed point found by the package is a fixed point of the independently built map
    # (tolerances 1e-12 in solve_ivp; the package's cycle has residual < 1e-9): |P(z) - z| < 1e-8,
    # and the same period and step length to 1e-8.
    ref = PointMassWalker(passive_0525.params)
    z = to_section(passive_0525.step.start)
    pz, period, advance = ref.step(z, lambda y: (0.0, 0.0))
    assert pz == pytest.approx(z, abs=1e-8)
    assert period == pytest.approx(passive_0525.step.period, abs=1e-8)
    assert advance == pytest.approx(passive_0525.step.step_length, abs=1e-8)


def test_independent_implementation_uvpdw(uvpdw: Gait, virtual_flat: Gait) -> None:
    # Same for UVPDW with R = 0.5, semicircular and virtual-flat feet, the law written here from
    # Eq. (23) with the point masses' X_g': u_H = M g tan(phi) X_g' / theta_H' (the virtual-flat
    # walker adds -M R g sin(theta1) at the ankle and strikes like the semicircular one).
    for g in (uvpdw, virtual_flat):
        p = g.params
        ref = PointMassWalker(p)
        k = p.total_mass * p.gravity * math.tan(g.phi)

        def law(y: Sequence[float], ref: PointMassWalker = ref, k: float = k) -> tuple[float, float]:
            return (0.0, k * ref.com_x_rate(y) / (y[2] - y[3]))

        z = to_section(g.step.start)
        pz, period, advance = ref.step(z, law)
        assert pz == pytest.approx(z, abs=1e-8)
        assert period == pytest.approx(g.step.period, abs=1e-8)
        assert advance == pytest.approx(g.step.step_length, abs=1e-8)
