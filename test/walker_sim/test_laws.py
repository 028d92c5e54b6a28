"""The torque laws (walker_sim.laws; walker_control.laws re-exports them) against the paper's
defining equations.

X_g' and the Jacobians J_Xi are computed here by finite differences of the point masses'
positions (geometry written out from Fig. 1 / Fig. 7; 5-point stencil, ~1e-12 relative), not by
the model, so a law built on a wrong CoM velocity fails.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

import pytest

from walker_sim.errors import ControlError
from walker_sim.laws import LAWS, CTRLaw, UVPDWLaw, feet_support, make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

FLAT = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
SEMI = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
VFLAT = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5))


def positions(p: WalkerParameters, t1: float, t2: float) -> list[tuple[float, float]]:
    R = p.radius if p.feet is Feet.SEMICIRCULAR else 0.0  # virtual-flat: flat-feet kinematics
    hip = (R * t1 + (p.l - R) * math.sin(t1), R + (p.l - R) * math.cos(t1))
    stance = (R * t1 + (p.a - R) * math.sin(t1), R + (p.a - R) * math.cos(t1))
    return [stance, hip, (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))]


def d1(f: Callable[[float], float], h: float = 1e-3) -> float:
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def com_x(p: WalkerParameters, t1: float, t2: float) -> float:
    ms = (p.mass_leg, p.mass_hip, p.mass_leg)
    return sum(m * r[0] for m, r in zip(ms, positions(p, t1, t2), strict=True)) / p.total_mass


def dx_g(p: WalkerParameters, st: WalkerState) -> float:
    """X_g' along theta' (Eq. 34, here by finite differences)."""
    return d1(lambda s: com_x(p, st.theta1 + s * st.dtheta1, st.theta2 + s * st.dtheta2))


def mass_weighted_jx(p: WalkerParameters, t1: float, t2: float) -> tuple[float, float]:
    """sum_i m_i J_Xi^T (Eq. 8) = M dX_g/dtheta."""
    M = p.total_mass
    return (M * d1(lambda s: com_x(p, t1 + s, t2)), M * d1(lambda s: com_x(p, t1, t2 + s)))


def states(n: int, seed: int) -> list[WalkerState]:
    """Walking-like states: theta1' > 0, theta_H' of either sign, away from the singularities."""
    rng = random.Random(seed)
    return [
        WalkerState(
            rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), rng.uniform(0.5, 1.5), rng.uniform(-1.0, 2.0)
        )
        for _ in range(n)
    ]


# --- construction ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ctr", "vpdw"])
@pytest.mark.parametrize("model", [SEMI, VFLAT], ids=["semicircular", "virtual-flat"])
def test_ankle_laws_refused_without_ankle(name: str, model: WalkerModel) -> None:
    # The semicircular and virtual-flat models are driven at the hip only: the error names the
    # controller, the feet and what to use instead.
    with pytest.raises(ControlError) as info:
        make_law(name, model)
    msg = str(info.value)
    assert name in msg
    assert model.feet.value in msg
    assert "uvpdw" in msg


def test_feet_support() -> None:
    assert feet_support(Feet.FLAT) == ["passive", "vpdw", "ctr", "uvpdw"]
    assert feet_support(Feet.SEMICIRCULAR) == ["passive", "uvpdw"]
    assert feet_support(Feet.VIRTUAL_FLAT) == ["passive", "uvpdw"]
    assert set(LAWS) == {"passive", "vpdw", "ctr", "uvpdw"}
    for feet in Feet:
        model = {Feet.FLAT: FLAT, Feet.SEMICIRCULAR: SEMI, Feet.VIRTUAL_FLAT: VFLAT}[feet]
        for name in feet_support(feet):
            assert make_law(name, model).name == name


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"name": "pid"}, "controller"),
        ({"name": "uvpdw", "phi": 0.5}, "phi"),
        ({"name": "uvpdw", "phi": math.nan}, "phi"),
        ({"name": "ctr", "mu": -1.0}, "mu"),
        ({"name": "ctr", "mu": math.inf}, "mu"),
        ({"name": "ctr", "torque_limit": 0.0}, "torque_limit"),
        ({"name": "passive", "torque_limit": math.nan}, "torque_limit"),
    ],
)
def test_bad_gains_rejected(kw: dict[str, object], word: str) -> None:
    name = kw.pop("name")
    with pytest.raises(ControlError, match=word):
        make_law(name, FLAT, **kw)  # type: ignore[arg-type]


def test_passive_is_zero() -> None:
    law = make_law("passive", FLAT)
    for st in states(5, 1):
        assert law.torque_flagged(*st) == (0.0, 0.0, False)


# --- Eq. (8), (11), (12), (22)-(23) -----------------------------------------------------------------
@pytest.mark.parametrize("phi", [0.01, 0.02, -0.03])
def test_vpdw_is_uniform_virtual_gravity(phi: float) -> None:
    # Eq. (8): S u = g tan(phi) sum_i m_i J_Xi^T, and hence Eq. (11): theta'^T S u =
    # M g tan(phi) X_g'. J_Xi and X_g' by FD (1e-12): tolerance 1e-9 N m / 1e-9 W.
    p = FLAT.params
    law = make_law("vpdw", FLAT, phi=phi)
    k = p.gravity * math.tan(phi)
    for st in states(10, 2):
        u1, u2, sat = law.torque_flagged(*st)
        assert not sat
        j1, j2 = mass_weighted_jx(p, st.theta1, st.theta2)
        assert (u1 + u2, -u2) == pytest.approx((k * j1, k * j2), abs=1e-9)  # S u
        power = st.dtheta1 * u1 + st.dtheta_h * u2
        assert power == pytest.approx(p.total_mass * k * dx_g(p, st), abs=1e-9)


@pytest.mark.parametrize("mu", [0.0, 2.5, 8.0])
def test_ctr_satisfies_eq11_with_constant_ratio(mu: float) -> None:
    # Eq. (12): u1 = mu u2 and theta'^T S u = M g tan(phi) X_g' (Eq. 11); tolerance 1e-9 W.
    p = FLAT.params
    phi = 0.02
    law = make_law("ctr", FLAT, phi=phi, mu=mu, torque_limit=1e6)  # the formula, unclipped
    assert isinstance(law, CTRLaw) and law.mu == mu and law.phi == phi
    for st in states(10, 3):
        if abs((mu + 1) * st.dtheta1 - st.dtheta2) < 0.05:
            continue  # near the singularity: tested below
        u1, u2, sat = law.torque_flagged(*st)
        assert not sat
        assert u1 == pytest.approx(mu * u2, rel=1e-15, abs=0.0)
        power = st.dtheta1 * u1 + st.dtheta_h * u2
        assert power == pytest.approx(p.total_mass * p.gravity * math.tan(phi) * dx_g(p, st), abs=1e-9)


def test_ctr_mu0_is_hip_only_vpdw() -> None:
    # mu = 0 leaves the hip alone: Eq. (12) becomes Eq. (23) on flat feet (rounding).
    ctr, uv = make_law("ctr", FLAT, phi=0.02, mu=0.0), make_law("uvpdw", FLAT, phi=0.02)
    for st in states(10, 4):
        assert ctr.torque_flagged(*st) == pytest.approx(uv.torque_flagged(*st), abs=1e-13)


@pytest.mark.parametrize("model", [SEMI, VFLAT, FLAT], ids=["semicircular", "virtual-flat", "flat"])
def test_uvpdw_satisfies_eq22(model: WalkerModel) -> None:
    # Eq. (22)-(23): hip torque only, theta_H' u_H = M g tan(phi) X_g', with X_g' of the model's
    # own kinematics (rolling R theta1 for semicircular feet; Eq. 34). Tolerance 1e-9 W.
    p = model.params
    phi = 0.01
    law = make_law("uvpdw", model, phi=phi, torque_limit=1e6)  # the formula, unclipped
    assert isinstance(law, UVPDWLaw)
    for st in states(10, 5):
        if abs(st.dtheta_h) < 0.05:
            continue
        u1, u2, sat = law.torque_flagged(*st)
        assert not sat
        assert u1 == 0.0
        assert st.dtheta_h * u2 == pytest.approx(
            p.total_mass * p.gravity * math.tan(phi) * dx_g(p, st), abs=1e-9
        )
        assert law.torque(*st) == (u1, u2)


# --- singular points ---------------------------------------------------------------------------------
LIMIT = 20.0


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


@pytest.mark.parametrize("model", [SEMI, FLAT], ids=["semicircular", "flat"])
def test_uvpdw_singularity_clipped_and_flagged(model: WalkerModel) -> None:
    # theta_H' = 0 (exactly, and 1e-16 .. 1e-6 either side) with X_g' != 0: a finite torque of
    # exactly the limit, with the sign of X_g'/theta_H' (+ for theta_H' = 0), and the flag.
    law = make_law("uvpdw", model, phi=0.01, torque_limit=LIMIT)
    t1, t2, w1 = 0.1, -0.05, 1.0
    assert dx_g(model.params, WalkerState(t1, t2, w1, w1)) > 0.0
    for eps in (0.0, 2e-16, 1e-12, 1e-6, -2e-16, -1e-12, -1e-6):
        w2 = w1 - eps
        den = w1 - w2  # theta_H' as the law computes it (eps up to rounding)
        u1, u2, sat = law.torque_flagged(t1, t2, w1, w2)
        assert _finite(u1, u2)
        assert sat
        assert u1 == 0.0
        assert u2 == math.copysign(LIMIT, 1.0 if den >= 0 else -1.0)
    # further away the torque is the formula itself (below the limit), unflagged
    u1, u2, sat = law.torque_flagged(t1, t2, w1, w1 - 0.5)
    assert not sat and 0.0 < u2 < LIMIT


def test_ctr_singularity_clipped_and_flagged() -> None:
    # (mu + 1) theta1' - theta2' = 0: finite torques, both |u1|, |u2| <= limit, u1 = mu u2 kept,
    # flagged; the sign follows num/den on either side.
    mu = 2.5
    law = make_law("ctr", FLAT, phi=0.02, mu=mu, torque_limit=LIMIT)
    t1, t2, w1 = 0.1, -0.05, 0.5
    for eps in (0.0, 1e-15, 1e-10, -1e-15, -1e-10):
        w2 = (mu + 1) * w1 - eps
        den = (mu + 1) * w1 - w2  # as the law computes it (eps up to rounding)
        st = WalkerState(t1, t2, w1, w2)
        num = dx_g(FLAT.params, st)
        u1, u2, sat = law.torque_flagged(*st)
        assert _finite(u1, u2)
        assert sat
        assert max(abs(u1), abs(u2)) == pytest.approx(LIMIT, rel=1e-15)
        assert u1 == pytest.approx(mu * u2, rel=1e-15)
        assert math.copysign(1.0, u2) == math.copysign(1.0, num) * (1.0 if den >= 0 else -1.0)


def test_vpdw_clipped_at_torque_limit() -> None:
    # A steep virtual slope asks for more than the limit: clipped and flagged, never exceeded.
    law = make_law("vpdw", FLAT, phi=0.4, torque_limit=LIMIT)
    u1, u2, sat = law.torque_flagged(0.0, 0.0, 1.0, 0.5)
    assert sat and abs(u1) == LIMIT and abs(u2) <= LIMIT


@pytest.mark.parametrize("name", ["uvpdw", "ctr"])
def test_zero_over_zero_at_rest_is_zero(name: str) -> None:
    # At rest (all velocities 0) both numerator (X_g') and denominator vanish: no torque, no flag.
    law = make_law(name, FLAT, phi=0.02)
    for t1, t2 in ((0.0, 0.0), (0.2, -0.2), (-0.3, 0.1)):
        assert law.torque_flagged(t1, t2, 0.0, 0.0) == (0.0, 0.0, False)
    # X_g' = 0 with a nonzero denominator (theta = 0, K0 theta1' = m b theta2'): zero torque too
    k0 = FLAT.K0
    u1, u2, sat = law.torque_flagged(0.0, 0.0, FLAT.mb / k0, 1.0)
    assert (u1, u2) == pytest.approx((0.0, 0.0), abs=1e-12) and not sat


@pytest.mark.parametrize("name", ["uvpdw", "ctr"])
def test_never_non_finite_near_singularities(name: str) -> None:
    # A dense random scan of states with the denominator within 1e-14..1e-2 of zero (and exactly 0):
    # every torque is finite and within the limit; flagged exactly when the limit is reached.
    law = make_law(name, FLAT, phi=0.02, mu=2.5, torque_limit=LIMIT)
    rng = random.Random(9)
    for _ in range(400):
        t1, t2, w1 = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-2, 2)
        eps = rng.choice([0.0, 1.0]) * rng.uniform(-1, 1) * 10 ** rng.uniform(-14, -2)
        w2 = (w1 if name == "uvpdw" else 3.5 * w1) - eps
        u1, u2, sat = law.torque_flagged(t1, t2, w1, w2)
        assert _finite(u1, u2)
        assert abs(u1) <= LIMIT and abs(u2) <= LIMIT
        if not sat:
            assert max(abs(u1), abs(u2)) < LIMIT
