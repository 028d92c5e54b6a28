"""The heel-strike reset map (walker_sim.impact) against the conservation laws it must obey.

Reference mechanics written out here from the geometry (not taken from the model): three point
masses; each foot is an arc of radius R centred l - R from the hip along its leg; the stance
foot rolls without slip (its arc centre is at (R theta1, R) in the stance frame). Velocities are
directional finite differences of the positions (5-point stencil, h = 1e-3: ~1e-12 relative).

At heel strike the swing foot's arc touches the ground at its lowest point P. A perfectly
inelastic impact with no slip and no bounce at P, with the old stance foot leaving the ground,
means that the only external impulse acts at P and the only impulse on the trailing leg acts at
the hip. Hence

* the whole robot's angular momentum about P is conserved;
* the trailing (old stance) leg's angular momentum about the hip is conserved;
* the new stance foot's material point at P is at rest afterwards;

which together fix the two post-impact velocities. Kinetic energy is lost, and less of it with a
larger foot radius. The legs then swap roles and the stance frame advances, with the CoM
continuous in the world frame.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import pytest

from walker_sim.hybrid import SIMULATOR_LIMITS, Failure, FailureKind, StepRecord, simulate_step
from walker_sim.impact import heel_strike_reset, impact_velocities
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

Pt = tuple[float, float]
H = 1e-3


def d1(f: Callable[[float], float], h: float = H) -> float:
    """5-point central derivative at 0 (error ~h^4 + 1e-16 / h)."""
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def positions(p: WalkerParameters, R: float, t1: float, t2: float) -> list[Pt]:
    """Stance mass, hip, swing mass in the stance frame; the stance arc (radius R) rolls."""
    cx, cz = R * t1, R
    hip = (cx + (p.l - R) * math.sin(t1), cz + (p.l - R) * math.cos(t1))
    stance = (cx + (p.a - R) * math.sin(t1), cz + (p.a - R) * math.cos(t1))
    swing = (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))
    return [stance, hip, swing]


def velocities(p: WalkerParameters, R: float, st: Sequence[float]) -> list[Pt]:
    t1, t2, w1, w2 = st
    return [
        (
            d1(lambda s, i=i: positions(p, R, t1 + s * w1, t2 + s * w2)[i][0]),
            d1(lambda s, i=i: positions(p, R, t1 + s * w1, t2 + s * w2)[i][1]),
        )
        for i in range(3)
    ]


def cross(r: Pt, v: Pt) -> float:
    """The scalar planar cross product r x v (x forward, z up); any fixed sign convention will do."""
    return r[0] * v[1] - r[1] * v[0]


def sub(a: Pt, b: Pt) -> Pt:
    return (a[0] - b[0], a[1] - b[1])


def masses(p: WalkerParameters) -> tuple[float, float, float]:
    return (p.mass_leg, p.mass_hip, p.mass_leg)


def kinetic(p: WalkerParameters, vel: Sequence[Pt]) -> float:
    return 0.5 * sum(m * (v[0] ** 2 + v[1] ** 2) for m, v in zip(masses(p), vel, strict=True))


def pre_impact(alpha: float, w1: float, w2: float) -> WalkerState:
    """A state on the guard theta1 + theta2 = 0 with the swing foot ahead (theta1 > 0)."""
    return WalkerState(alpha, -alpha, w1, w2)


STATES = [
    pre_impact(0.3, 1.1, 0.8),
    pre_impact(0.2, 0.9, 0.6),
    pre_impact(0.35, 1.2, 1.3),
    pre_impact(0.3, 1.0, -0.3),
    pre_impact(0.15, 0.7, 1.5),
]
PARAMS = [
    WalkerParameters(feet=Feet.FLAT, radius=0.0),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.1),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=0.05),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.9),
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.3, mass_hip=7.0, mass_leg=3.0, a=0.3, b=0.7),
]
IDS = [f"{p.feet.value}-R{p.radius}-a{p.a}" for p in PARAMS]


class Impact:
    """Pre/post positions and velocities of the point masses in the OLD stance frame (world up to
    the stance frame's x offset), labelled by body: [old stance leg, hip, old swing leg]."""

    def __init__(self, p: WalkerParameters, pre: WalkerState) -> None:
        model = WalkerModel(p)
        R = p.radius  # semicircular (and flat, R = 0) feet: the rolling radius is the foot radius
        self.p, self.R, self.pre = p, R, pre
        self.result = heel_strike_reset(model, pre)
        post = self.result.state
        self.post = post
        adv = self.result.x_offset_advance
        self.r_pre = positions(p, R, pre.theta1, pre.theta2)
        self.v_pre = velocities(p, R, pre)
        # post state in the new stance frame (origin advanced by adv); relabel new swing = old
        # stance leg, new stance = old swing leg
        new = positions(p, R, post.theta1, post.theta2)
        new_v = velocities(p, R, post)
        self.r_post = [(new[i][0] + adv, new[i][1]) for i in (2, 1, 0)]
        self.v_post = [new_v[i] for i in (2, 1, 0)]
        # P: lowest point of the (old) swing foot's arc at the strike
        hip = self.r_pre[1]
        centre = (hip[0] - (p.l - R) * math.sin(pre.theta2), hip[1] - (p.l - R) * math.cos(pre.theta2))
        self.contact = (centre[0], centre[1] - R)
        self.new_contact_from_post = (R * post.theta1 + adv, 0.0)

    def momentum_about(self, point: Pt, vel: Sequence[Pt], bodies: Sequence[int] = (0, 1, 2)) -> float:
        return sum(self.masses[i] * cross(sub(self.r_pre[i], point), vel[i]) for i in bodies)

    @property
    def masses(self) -> tuple[float, float, float]:
        return masses(self.p)


@pytest.fixture(scope="module", params=PARAMS, ids=IDS)
def impacts(request: pytest.FixtureRequest) -> list[Impact]:
    return [Impact(request.param, st) for st in STATES]


def test_configuration_continuous_and_legs_swap(impacts: list[Impact]) -> None:
    # The impact is instantaneous: every point mass keeps its world position (1e-13 m) once the
    # legs swap (new theta1 = old theta2) and the stance frame advances by x_offset_advance. The
    # strike happens on the ground: P is at height 0 and is the new frame's contact R theta1.
    for imp in impacts:
        assert imp.post.theta1 == imp.pre.theta2
        assert imp.post.theta2 == imp.pre.theta1
        for a, b in zip(imp.r_pre, imp.r_post, strict=True):
            assert b == pytest.approx(a, abs=1e-13)
        assert imp.contact[1] == pytest.approx(0.0, abs=1e-14)
        assert imp.new_contact_from_post == pytest.approx(imp.contact, abs=1e-14)
        assert imp.result.x_offset_advance > 0.0  # the walker moved forward


def test_com_continuous_in_world_frame(impacts: list[Impact]) -> None:
    # World CoM = x_offset + X_g: the model's own CoM before and after, with the advance, to 1e-13.
    for imp in impacts:
        model = WalkerModel(imp.p)
        x0, z0 = model.com_position(imp.pre.theta1, imp.pre.theta2)
        x1, z1 = model.com_position(imp.post.theta1, imp.post.theta2)
        x_off = 3.25  # any world offset of the old stance frame
        assert x1 + x_off + imp.result.x_offset_advance == pytest.approx(x0 + x_off, abs=1e-13)
        assert z1 == pytest.approx(z0, abs=1e-13)


def test_whole_robot_angular_momentum_about_contact_conserved(impacts: list[Impact]) -> None:
    # L_P = sum m_i (r_i - P) x v_i before and after (FD velocities ~1e-12): tolerance 1e-9
    # kg m^2/s on L ~ 1-20 kg m^2/s. A wrong contact point (the foot tip instead of the arc's
    # lowest point, or the hip's projection) changes L_P by O(R) and fails this.
    for imp in impacts:
        before = imp.momentum_about(imp.contact, imp.v_pre)
        after = imp.momentum_about(imp.contact, imp.v_post)
        assert abs(before) > 1.0
        assert after == pytest.approx(before, abs=1e-9)


def test_trailing_leg_angular_momentum_about_hip_conserved(impacts: list[Impact]) -> None:
    # The old stance leg (mass m; its foot is massless and leaves the ground) only receives the
    # hip's impulse: m (r - r_hip) x v is conserved (absolute velocity, hip fixed at the instant).
    # Tolerance 1e-9 kg m^2/s as above.
    for imp in impacts:
        hip = imp.r_pre[1]
        before = imp.momentum_about(hip, imp.v_pre, bodies=(0,))
        after = imp.momentum_about(hip, imp.v_post, bodies=(0,))
        assert after == pytest.approx(before, abs=1e-9)
        assert abs(after) > 1e-3  # not trivially zero


def test_floating_base_solution_is_consistent_with_post_state(impacts: list[Impact]) -> None:
    # impact_velocities returns q'^+ = [x_h', z_h', theta1', theta2'] of the free robot (pre-impact
    # labels). (a) the new stance foot's material contact point is at rest: v_hip + d/dt of
    # -(l - R)[sin, cos](theta2) + omega x (0, -R), omega = -theta2'; (b) the point-mass
    # velocities it implies equal those of the post-impact state rolling on its new foot (FD,
    # 1e-10 m/s); (c) the ground impulse equals the momentum change and pushes up.
    for imp in impacts:
        p, R = imp.p, imp.R
        qd, impulse = impact_velocities(WalkerModel(p), imp.pre)
        t1, t2 = imp.pre.theta1, imp.pre.theta2
        lR = p.l - R
        v_contact = (qd[0] - lR * qd[3] * math.cos(t2) - R * qd[3], qd[1] + lR * qd[3] * math.sin(t2))
        assert v_contact == pytest.approx((0.0, 0.0), abs=1e-12)
        v_hip = (qd[0], qd[1])
        v_stance = (v_hip[0] - p.b * qd[2] * math.cos(t1), v_hip[1] + p.b * qd[2] * math.sin(t1))
        v_swing = (v_hip[0] - p.b * qd[3] * math.cos(t2), v_hip[1] + p.b * qd[3] * math.sin(t2))
        for got, ref in zip((v_stance, v_hip, v_swing), imp.v_post, strict=True):
            assert got == pytest.approx(ref, abs=1e-10)
        dp = [
            sum(m * (b[k] - a[k]) for m, a, b in zip(imp.masses, imp.v_pre, imp.v_post, strict=True))
            for k in range(2)
        ]
        assert imp.result.impulse == pytest.approx(impulse, abs=1e-12)
        assert impulse == pytest.approx(dp, abs=1e-9)
        assert impulse[1] > 0.0  # the ground can only push
        # the old stance foot's lowest point moves up (or not at all): it leaves the ground
        vz_trailing = qd[1] + lR * qd[2] * math.sin(t1)
        assert imp.result.trailing_foot_lifts == (vz_trailing >= 0.0)


def test_post_impact_new_stance_foot_at_rest_in_post_state(impacts: list[Impact]) -> None:
    # Same check on the post state: the new stance leg's arc centre moves at R theta1'^+ along x
    # (rolling, 1e-10) i.e. the foot does not slip or bounce.
    for imp in impacts:
        p, R = imp.p, imp.R
        hip_v = imp.v_post[1]
        t, w = imp.post.theta1, imp.post.dtheta1
        centre_v = (hip_v[0] - (p.l - R) * w * math.cos(t), hip_v[1] + (p.l - R) * w * math.sin(t))
        contact_v = (centre_v[0] - R * w, centre_v[1])
        assert contact_v == pytest.approx((0.0, 0.0), abs=1e-10)


def test_kinetic_energy_lost(impacts: list[Impact]) -> None:
    # The loss is 1/2 sum m v^2 before minus after (point masses, FD: 1e-10 J), and positive: an
    # inelastic impact never creates energy.
    for imp in impacts:
        model = WalkerModel(imp.p)
        ke_pre, ke_post = kinetic(imp.p, imp.v_pre), kinetic(imp.p, imp.v_post)
        assert model.kinetic_energy(imp.pre) == pytest.approx(ke_pre, abs=1e-10)
        assert model.kinetic_energy(imp.post) == pytest.approx(ke_post, abs=1e-10)
        assert imp.result.energy_loss == pytest.approx(ke_pre - ke_post, abs=1e-10)
        assert imp.result.energy_loss > 1e-3


@pytest.mark.parametrize("pre", STATES, ids=[f"a{s.theta1}-w{s.dtheta1}-{s.dtheta2}" for s in STATES])
def test_less_energy_lost_with_larger_radius(pre: WalkerState) -> None:
    # Same pre-impact state, R from 0 (point feet) to 0.9 l: the loss, absolute and as a fraction
    # of the pre-impact kinetic energy, strictly decreases (Sec. V-B: "the semicircular feet
    # decrease the energy dissipation"). Differences between neighbours are >= 0.5 % of the loss.
    losses, fractions = [], []
    for R in (0.0, 0.1, 0.3, 0.5, 0.7, 0.9):
        model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R))
        loss = heel_strike_reset(model, pre).energy_loss
        losses.append(loss)
        fractions.append(loss / model.kinetic_energy(pre))
    for a, b in itertools.pairwise(losses):
        assert b < 0.995 * a, losses
    for a, b in itertools.pairwise(fractions):
        assert b < 0.995 * a, fractions


def test_r0_semicircular_impact_equals_flat() -> None:
    # Goswami's compass gait is the R = 0 case of both foot models: identical maps (rounding).
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    semi = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0))
    for pre in STATES:
        a, b = heel_strike_reset(flat, pre), heel_strike_reset(semi, pre)
        assert tuple(a.state) == pytest.approx(tuple(b.state), abs=1e-14)
        assert a.x_offset_advance == pytest.approx(b.x_offset_advance, abs=1e-15)
        assert a.energy_loss == pytest.approx(b.energy_loss, abs=1e-13)


@pytest.mark.parametrize("R", [0.3, 0.5])
def test_virtual_flat_uses_semicircular_impact(R: float) -> None:
    # Sec. V-B: the virtual-flat model keeps the semicircular feet's collision model. Same
    # post-impact velocities as semicircular feet of radius R (rounding, 1e-13), different from
    # point feet; its own geometry (point contact) sets the advance, and its CoM is continuous.
    vf = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=R))
    semi = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=R))
    point = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    for pre in STATES:
        a, b, c = heel_strike_reset(vf, pre), heel_strike_reset(semi, pre), heel_strike_reset(point, pre)
        assert tuple(a.state) == pytest.approx(tuple(b.state), abs=1e-13)
        assert abs(a.state.dtheta1 - c.state.dtheta1) > 1e-3
        l = vf.l
        assert a.x_offset_advance == pytest.approx(
            l * (math.sin(pre.theta1) - math.sin(pre.theta2)), abs=1e-14
        )
        x0, z0 = vf.com_position(pre.theta1, pre.theta2)
        x1, z1 = vf.com_position(a.state.theta1, a.state.theta2)
        assert (x1 + a.x_offset_advance, z1) == pytest.approx((x0, z0), abs=1e-13)
        assert a.energy_loss == pytest.approx(vf.kinetic_energy(pre) - vf.kinetic_energy(a.state), abs=1e-13)
        assert a.energy_loss > 0.0


def trailing_foot_vz(p: WalkerParameters, R: float, post: WalkerState) -> float:
    """Vertical velocity of the lowest point of the trailing foot's arc just after the impact: the
    new swing leg (angle theta2^+) in the new stance frame; the arc is rigid, so its lowest material
    point moves vertically as the arc's centre does."""

    def centre_z(s: float) -> float:
        t1, t2 = post.theta1 + s * post.dtheta1, post.theta2 + s * post.dtheta2
        hip_z = positions(p, R, t1, t2)[1][1]
        return hip_z - (p.l - R) * math.cos(t2)

    return d1(centre_z)


@pytest.mark.parametrize("feet,R", [(Feet.FLAT, 0.0), (Feet.SEMICIRCULAR, 0.3)])
def test_trailing_foot_lifts_exactly_when_its_foot_moves_up(feet: Feet, R: float) -> None:
    # The flag (no double support: simulate fails with NO_LIFT_OFF where it is False) must follow the
    # sign of the trailing foot's vertical velocity after the impact, both ways: the grid holds
    # impacts that lift it and impacts that would pull it into the ground (a slow stance leg, a
    # fast swing leg). An impact that used the swing leg's rate for it disagreed on 313 of 2,250.
    p = WalkerParameters(feet=feet, radius=R)
    model = WalkerModel(p)
    seen = {True: 0, False: 0}
    for alpha, w1, w2 in itertools.product((0.1, 0.2, 0.3), (0.1, 0.2, 0.5, 1.0), (-0.5, 0.5, 1.5, 3.0)):
        res = heel_strike_reset(model, pre_impact(alpha, w1, w2))
        vz = trailing_foot_vz(p, R, res.state)
        if abs(vz) < 1e-8:
            continue
        assert res.trailing_foot_lifts == (vz > 0.0), (alpha, w1, w2, vz)
        seen[res.trailing_foot_lifts] += 1
    assert seen[True] > 0 and seen[False] > 0, seen


def test_a_strike_that_does_not_lift_the_trailing_foot_fails_the_step() -> None:
    # Starts just before the guard (theta1 + theta2 = -1e-3, armed): the strike comes within a
    # millisecond. A slow stance leg and a fast swing leg pull the trailing foot into the ground.
    p = WalkerParameters(feet=Feet.FLAT, radius=0.0)
    model = WalkerModel(p)
    passive = make_law("passive", model).torque_flagged
    out = simulate_step(model, passive, WalkerState(0.1, -0.101, 0.2, 1.5))
    assert isinstance(out, Failure) and out.kind is FailureKind.NO_LIFT_OFF, out
    assert out.state.theta1 + out.state.theta2 == pytest.approx(0.0, abs=1e-12)
    assert trailing_foot_vz(p, 0.0, heel_strike_reset(model, out.state).state) < 0.0
    assert "trailing foot" in out.message
    # the simulator's limits let it through, and say so in the record
    rec = simulate_step(model, passive, WalkerState(0.1, -0.101, 0.2, 1.5), limits=SIMULATOR_LIMITS)
    assert isinstance(rec, StepRecord) and not rec.impact.trailing_foot_lifts
    # a brisk stance leg lifts it: the same start otherwise
    rec = simulate_step(model, passive, WalkerState(0.1, -0.101, 1.1, 0.8))
    assert isinstance(rec, StepRecord) and rec.impact.trailing_foot_lifts
    assert trailing_foot_vz(p, 0.0, rec.next_start) > 0.0
