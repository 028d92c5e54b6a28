"""Generalized virtual gravity (Eq. 4-7, 13, 16-20, 28-32) against hand computations and simulations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from walker_analysis import virtual_gravity as vg
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.offline import simulate_samples
from walker_control.laws import make_law
from walker_sim.hybrid import StepRecord, simulate_step
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

FLAT = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
ROUND = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))


def test_hand_checked_flat_configuration() -> None:
    """theta1 = 0.2, theta2 = -0.3 rad, u1 = 1.5 N m, u2 = -0.7 N m, Table I (flat feet)."""
    t1, t2, u1, u2 = 0.2, -0.3, 1.5, -0.7
    m_h, m, a, b = 10.0, 5.0, 0.5, 0.5
    l, M = a + b, m_h + 2 * m
    # Eq. (6)
    delta = -m * b * (m_h * l + m * a + m * l) * math.sin(t1 - t2) / M**2
    # r_g for flat feet (Eq. 33 with R = 0)
    xg = ((m_h * l + m * a + m * l) * math.sin(t1) - m * b * math.sin(t2)) / M
    zg = ((m_h * l + m * a + m * l) * math.cos(t1) - m * b * math.cos(t2)) / M
    # Eq. (5)
    f1 = (m * b * u1 / (M * delta) * math.sin(t2), m * b * u1 / (M * delta) * math.cos(t2))
    f2 = (-u2 / delta * xg, -u2 / delta * zg)
    r = vg.evaluate(FLAT, t1, t1 - t2, 0.9, 0.3, u1, u2)
    assert float(r.delta_g) == pytest.approx(delta, rel=1e-12)
    assert not bool(r.singular)
    assert (float(r.com_x), float(r.com_z)) == pytest.approx((xg, zg), rel=1e-12)
    assert (float(r.f_1_x), float(r.f_1_z)) == pytest.approx(f1, rel=1e-12)
    assert (float(r.f_2_x), float(r.f_2_z)) == pytest.approx(f2, rel=1e-12)
    assert (float(r.f_g_x), float(r.f_g_z)) == pytest.approx((f1[0] + f2[0], f1[1] + f2[1]), rel=1e-12)
    # Eq. (7)
    assert float(r.f1_f2_ratio) == pytest.approx(
        m * b * abs(u1) / (M * math.hypot(xg, zg) * abs(u2)), rel=1e-12
    )
    assert float(r.f1_f2_ratio) == pytest.approx(math.hypot(*f1) / math.hypot(*f2), rel=1e-12)


def test_f_g_is_the_inverse_transformation_of_eq4() -> None:
    """J_g^T f_g = S u with J_g from finite differences of r_g (independent of the code's J_g)."""
    t1, t2, u1, u2 = -0.15, 0.25, 0.8, 1.1
    for model in (FLAT, ROUND):
        r = vg.evaluate(model, t1, t1 - t2, 1.0, 0.5, u1, u2)
        h = 1e-6
        cols = []
        for d in ((h, 0.0), (0.0, h)):
            xp, zp = model.com_position(t1 + d[0], t2 + d[1])
            xm, zm = model.com_position(t1 - d[0], t2 - d[1])
            cols.append(((xp - xm) / (2 * h), (zp - zm) / (2 * h)))
        f = (float(r.f_g_x), float(r.f_g_z))
        ua = u1 if model.feet is Feet.FLAT else 0.0
        q = (ua + u2, -u2)  # S u, Eq. (1)
        for i in range(2):
            assert cols[i][0] * f[0] + cols[i][1] * f[1] == pytest.approx(q[i], rel=1e-7, abs=1e-9)


def test_semicircular_f_g_is_eq28_from_the_contact_point() -> None:
    t1, t2, u_h = 0.12, -0.2, 0.9
    R, M = 0.5, 20.0
    r = vg.evaluate(ROUND, t1, t1 - t2, 1.0, 0.2, 123.0, u_h)  # the ankle torque is ignored: no actuator
    x, z = ROUND.com_position(t1, t2)
    d = ROUND.delta_g(t1, t2)
    expect = (u_h / d * (R * t1 - x), u_h / d * (0.0 - z))
    assert (float(r.f_g_x), float(r.f_g_z)) == pytest.approx(expect, rel=1e-12)
    assert float(r.f_1_x) == 0.0
    assert float(r.zmp_x) == pytest.approx(R * t1)
    assert float(r.rolling_torque) == pytest.approx(-M * R * 9.81 * math.sin(t1))
    sx, sz = vg.semicircular_f_g(ROUND, t1, t2, u_h)
    assert (float(sx), float(sz)) == pytest.approx(expect, rel=1e-12)


def test_singular_samples_are_flagged_nan_not_huge() -> None:
    t = np.array([0.1, 0.1, 0.1])
    th = np.array([0.3, 0.01, 0.0])  # theta_H = theta1 - theta2
    r = vg.evaluate(FLAT, t, th, np.ones(3), np.ones(3), np.ones(3), np.ones(3))
    assert r.singular.tolist() == [False, True, True]
    assert np.isfinite(r.f_g_x[0]) and np.isnan(r.f_g_x[1:]).all() and np.isnan(r.pf_g_perp_norm[1:]).all()
    assert np.isfinite(r.pf_g).all() and np.isfinite(r.f1_f2_ratio).all()  # Eq. (7), (18) stay finite
    # the threshold: |sin(theta_H)| < SINGULAR_RATIO for flat feet
    edge = math.asin(vg.SINGULAR_RATIO)
    r2 = vg.evaluate(FLAT, 0.0, np.array([edge * 0.99, edge * 1.01]), 1.0, 1.0, 1.0, 1.0)
    assert r2.singular.tolist() == [True, False]


def test_projections_eq18_and_eq20_perpendicular() -> None:
    rng = np.random.default_rng(1)
    n = 200
    t1 = rng.uniform(-0.3, 0.3, n)
    th = rng.uniform(0.1, 0.6, n) * rng.choice([-1, 1], n)
    d1, dh, u1, u2 = (rng.uniform(0.3, 1.5, n), rng.uniform(-1, 1, n), rng.normal(size=n), rng.normal(size=n))
    r = vg.evaluate(FLAT, t1, th, d1, dh, u1, u2)
    speed = np.hypot(r.com_vx, r.com_vz)
    np.testing.assert_allclose(r.pf_1, d1 * u1 / speed, rtol=1e-12)
    np.testing.assert_allclose(r.pf_2, dh * u2 / speed, rtol=1e-12)
    np.testing.assert_allclose(r.pf_g, r.pf_1 + r.pf_2, rtol=1e-10, atol=1e-12)  # Eq. (16)
    ok = ~r.singular
    # Eq. (20): pf_g-perp is perpendicular to r_g' (does no work) ...
    dot = r.pf_g_perp_x * r.com_vx + r.pf_g_perp_z * r.com_vz
    np.testing.assert_allclose(dot[ok], 0.0, atol=1e-9 * np.nanmax(np.abs(r.f_g_x)))
    # ... and f_g = pf_g r_g'/|r_g'| + pf_g-perp (Pythagoras)
    fg2 = r.f_g_x**2 + r.f_g_z**2
    np.testing.assert_allclose((r.pf_g**2 + r.pf_g_perp_norm**2)[ok], fg2[ok], rtol=1e-9)


def _ctr_cycle(mu: float) -> tuple[WalkerModel, object, StepRecord]:
    law = make_law("ctr", FLAT, phi=0.02, mu=mu)
    lc = find_limit_cycle(FLAT, law.torque_flagged)
    assert lc.converged and lc.step is not None and lc.fixed_point is not None
    return FLAT, law, lc.step


def test_eq13_on_simulated_samples() -> None:
    """r_g'^T f_g = dE/dt, with dE/dt from differences of E along a sampled CTR walk."""
    model, law, step = _ctr_cycle(2.5)
    run = simulate_samples(model, law.torque_flagged, step.start, 0.5, rate=1000.0)  # type: ignore[attr-defined]
    s = run.samples
    r = s.evaluate(model)
    energy = vg.mechanical_energy(model, s.theta1, s.theta2, s.dtheta1, s.dtheta2)
    # Sample k holds the torque of the tick (t_{k-1}, t_k]: the energy change over that tick
    # divided by dt is r_g'^T f_g at the tick's midpoint, the mean of both ends to O(dt^2).
    de_dt = np.diff(energy) / np.diff(s.t)
    r_mid = vg.evaluate(
        model, s.theta1[:-1], s.theta_h[:-1], s.dtheta1[:-1], s.dtheta_h[:-1], s.u1[1:], s.u2[1:]
    )
    work_rate = 0.5 * (
        (r_mid.com_vx * r_mid.f_g_x + r_mid.com_vz * r_mid.f_g_z)
        + (r.com_vx[1:] * r.f_g_x[1:] + r.com_vz[1:] * r.f_g_z[1:])
    )
    ok = ~(r.singular[1:] | r_mid.singular)
    assert ok.sum() > 400
    np.testing.assert_allclose(work_rate[ok], de_dt[ok], atol=2e-3 * np.max(np.abs(de_dt)))
    assert np.nanmax(np.abs(r.eq13_residual)) < 1e-9


def _exact_law_samples(mu: float) -> vg.VirtualGravity:
    """Samples of one step with the torque of the continuous law at each sample (no hold)."""
    model, law, step = _ctr_cycle(mu)
    traj: list = []
    simulate_step(model, law.torque_flagged, step.start, trajectory=traj)  # type: ignore[attr-defined]
    st = np.array([tuple(s) for _, s in traj])
    u = np.array([law.torque(*s) for _, s in traj])  # type: ignore[attr-defined]
    return vg.evaluate(model, st[:, 0], st[:, 0] - st[:, 1], st[:, 2], st[:, 2] - st[:, 3], u[:, 0], u[:, 1])


def test_eq19_pf_g_bounded_by_mg_tan_phi_and_close_when_zg_rate_small() -> None:
    bound = vg.uniform_virtual_gravity(FLAT, 0.02)
    for mu in (2.5, 8.0):
        r = _exact_law_samples(mu)
        assert np.all(r.pf_g <= bound * (1 + 1e-12))
        small = np.abs(r.com_vz) < 0.1 * np.abs(r.com_vx)
        assert small.sum() >= 3
        assert np.all(r.pf_g[small] >= bound * 0.99)
        np.testing.assert_allclose(r.pf_g, bound * r.com_vx / np.hypot(r.com_vx, r.com_vz), rtol=1e-9)


def test_fig5_perpendicular_part_larger_for_small_mu() -> None:
    """The paper's Fig. 5: |pf_g-perp| is larger over a step for mu = 2.5 than for mu = 8."""
    small, large = _exact_law_samples(2.5), _exact_law_samples(8.0)
    assert np.nanmean(small.pf_g_perp_norm) > 2.0 * np.nanmean(large.pf_g_perp_norm)
    assert np.nanmedian(small.pf_g_perp_norm) > 2.0 * np.nanmedian(large.pf_g_perp_norm)


def test_flat_feet_zmp_from_ankle_torque_and_normal_force() -> None:
    """x_zmp = -u1 / N with N = M (Z_g'' + g): check N against a finite difference of Z_g'."""
    model, law, step = _ctr_cycle(8.0)
    run = simulate_samples(model, law.torque_flagged, step.start, 0.3, rate=2000.0)  # type: ignore[attr-defined]
    s = run.samples
    r = s.evaluate(model)
    # Z_g'' from differences of Z_g' over the tick whose torque sample k+1 holds
    zdd = np.diff(r.com_vz) / np.diff(s.t)
    n_fd = model.M * (zdd + model.g)
    n_mid = 0.5 * (r.normal_force[:-1] + r.normal_force[1:])
    np.testing.assert_allclose(n_mid[5:-5], n_fd[5:-5], rtol=2e-3)
    assert np.all(r.zmp_x < 0.0)  # u1 = mu u2 > 0 pushes the leg forward: the ZMP sits behind the ankle
    # The ZMP from the whole robot's momentum instead (no foot model, no u1): with the three point
    # masses (flat feet: stance mass a, hip l, swing mass b below the hip), ground force
    # F = sum m_i (r_i'' - g) and zero moment about (x_zmp, 0): x_zmp F_z = sum m_i (x_i (z_i'' + g_n)
    # - z_i (x_i'' - g_t)), gravity (g_t, -g_n) in the stance frame. Accelerations by central
    # differences at 2 kHz; the held torque steps between ticks, hence 1e-3.
    p = model.params
    g_n, g_t = p.gravity * math.cos(p.slope), p.gravity * math.sin(p.slope)
    th1, th2 = s.theta1, s.theta1 - s.theta_h
    bodies = [
        (p.mass_leg, p.a * np.sin(th1), p.a * np.cos(th1)),
        (p.mass_hip, p.l * np.sin(th1), p.l * np.cos(th1)),
        (p.mass_leg, p.l * np.sin(th1) - p.b * np.sin(th2), p.l * np.cos(th1) - p.b * np.cos(th2)),
    ]
    h = s.t[1] - s.t[0]
    moment = np.zeros(len(s.t) - 2)
    f_z = np.zeros(len(s.t) - 2)
    for m, x, z in bodies:
        xdd, zdd_i = (np.diff(v, 2) / h**2 for v in (x, z))
        moment += m * (x[1:-1] * (zdd_i + g_n) - z[1:-1] * (xdd - g_t))
        f_z += m * (zdd_i + g_n)
    zmp_momentum = moment / f_z
    np.testing.assert_allclose(r.zmp_x[1:-1][5:-5], zmp_momentum[5:-5], rtol=1e-3, atol=1e-4)


def test_virtual_ankle_work_eq31_and_energy_restoration_eq32() -> None:
    t1 = np.linspace(-0.3, 0.3, 101)
    w = vg.rolling_ankle_work(ROUND, t1, t1[0])
    # int theta1' (-M R g sin theta1) dt = M R g (cos theta1 - cos theta1(0+)) -> 0 at theta1 = -theta1(0+)
    trapz = np.concatenate(
        [
            [0.0],
            np.cumsum(
                0.5 * (ROUND.params.radius * -20.0 * 9.81 * (np.sin(t1[1:]) + np.sin(t1[:-1]))) * np.diff(t1)
            ),
        ]
    )
    np.testing.assert_allclose(w, trapz, atol=1e-4)
    assert abs(w[-1]) < 1e-12
    np.testing.assert_allclose(vg.energy_restoration(5.0, np.array([0.0, 1.5])), [5.0, 6.5])
