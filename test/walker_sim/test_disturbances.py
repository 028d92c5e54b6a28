"""Disturbances (walker_sim.disturbances and its hooks in walker_sim.hybrid): pushes at the hip,
ground steps, terrain.

The mechanics are checked against a reference computed here from the three point masses
(positions from the geometry, velocities by a 5-point finite difference, ~1e-12 relative), not by
the model: impulse balances of linear and angular momentum for the push, and for the impact on a
step the angular momenta about the new contact point (whole robot) and about the hip (trailing leg).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from walker_sim.disturbances import (
    DisturbanceError,
    Push,
    Terrain,
    apply_push,
    check_push,
    check_step_height,
    hip_jacobian,
    random_terrain,
    terrain_from_steps,
    world_com,
)
from walker_sim.hybrid import Failure, StepRecord, TickResult, TickSimulator, simulate, simulate_step
from walker_sim.impact import heel_strike_reset
from walker_sim.laws import make_law
from walker_sim.limit_cycle import find_limit_cycle, to_section
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

Pt = tuple[float, float]
Flagged = Callable[[float, float, float, float], tuple[float, float, bool]]

# Post-impact fixed points (find_limit_cycle) used as start states (as in test_hybrid).
UVPDW_R05 = WalkerState(-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
UVPDW_VF = WalkerState(-0.30213332790985364, 0.30213332790985364, 1.0785475586564681, 0.8097065591286412)
PASSIVE_0525 = WalkerState(-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)

CASES = [
    ("semicircular-uvpdw", WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5), "uvpdw", UVPDW_R05),
    ("virtual-flat-uvpdw", WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), "uvpdw", UVPDW_VF),
    (
        "flat-passive-slope",
        WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525),
        "passive",
        PASSIVE_0525,
    ),
]
IDS = [c[0] for c in CASES]


def _setup(case: tuple[str, WalkerParameters, str, WalkerState]) -> tuple[WalkerModel, Flagged, WalkerState]:
    _, params, law, start = case
    model = WalkerModel(params)
    return model, make_law(law, model, phi=0.01).torque_flagged, start


@pytest.fixture(params=CASES, ids=IDS)
def setup(request: pytest.FixtureRequest) -> tuple[WalkerModel, Flagged, WalkerState]:
    return _setup(request.param)


# --- reference mechanics -----------------------------------------------------------------------
def positions(model: WalkerModel, t1: float, t2: float, R: float | None = None) -> list[Pt]:
    """Stance-leg mass, hip, swing-leg mass in the stance frame (rolling radius R, default the
    dynamics')."""
    p = model.params
    R = model.R if R is None else R
    hip = (R * t1 + (p.l - R) * math.sin(t1), R + (p.l - R) * math.cos(t1))
    stance = (R * t1 + (p.a - R) * math.sin(t1), R + (p.a - R) * math.cos(t1))
    return [stance, hip, (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))]


def d1(f: Callable[[float], float], h: float = 1e-3) -> float:
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def velocities(model: WalkerModel, st: Sequence[float], R: float | None = None) -> list[Pt]:
    t1, t2, w1, w2 = st
    return [
        (
            d1(lambda s, i=i: positions(model, t1 + s * w1, t2 + s * w2, R)[i][0]),
            d1(lambda s, i=i: positions(model, t1 + s * w1, t2 + s * w2, R)[i][1]),
        )
        for i in range(3)
    ]


def masses(model: WalkerModel) -> tuple[float, float, float]:
    return (model.m, model.m_h, model.m)


def momentum(model: WalkerModel, st: Sequence[float]) -> Pt:
    vel = velocities(model, st)
    return (
        sum(m * v[0] for m, v in zip(masses(model), vel, strict=True)),
        sum(m * v[1] for m, v in zip(masses(model), vel, strict=True)),
    )


def cross(r: Pt, v: Pt) -> float:
    return r[0] * v[1] - r[1] * v[0]


def angular_momentum(
    model: WalkerModel,
    st: Sequence[float],
    about: Pt,
    bodies: Sequence[int] = (0, 1, 2),
    shift: Pt = (0.0, 0.0),
    R: float | None = None,
) -> float:
    """sum m_i (r_i + shift - about) x v_i over ``bodies`` (shift: the state's frame in the reference one)."""
    pos, vel, ms = positions(model, st[0], st[1], R), velocities(model, st, R), masses(model)
    return sum(
        ms[i] * cross((pos[i][0] + shift[0] - about[0], pos[i][1] + shift[1] - about[1]), vel[i])
        for i in bodies
    )


def kinetic(model: WalkerModel, st: Sequence[float]) -> float:
    vel = velocities(model, st)
    return sum(0.5 * m * (v[0] ** 2 + v[1] ** 2) for m, v in zip(masses(model), vel, strict=True))


def _records_equal(a: list[StepRecord], b: list[StepRecord]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        for name in ("t_start", "period", "start", "end", "next_start", "x_offset", "step_length"):
            assert getattr(ra, name) == getattr(rb, name), name
        for name in ("input_energy", "input_work", "virtual_ankle_work", "impact_loss", "z_offset"):
            assert math.copysign(1.0, getattr(ra, name)) == math.copysign(1.0, getattr(rb, name)), name
            assert getattr(ra, name) == getattr(rb, name), name


# --- zero disturbances change nothing ----------------------------------------------------------
def test_zero_push_and_zero_steps_change_nothing_bit_for_bit(
    setup: tuple[WalkerModel, Flagged, WalkerState],
) -> None:
    model, law, start = setup
    plain, f0 = simulate(model, law, start, 4)
    zero_pushes = {0: Push(0.0), 1: Push(0.0, 0.0), 2: Push(-0.0, 0.0, at=0.1)}
    disturbed, f1 = simulate(model, law, start, 4, pushes=zero_pushes, terrain=Terrain((0.0, -0.0, 0.0)))
    assert f0 is None and f1 is None
    _records_equal(plain, disturbed)
    assert all(r.push is None and r.ground_step == 0.0 for r in disturbed)
    # and the push function itself: a zero push returns the very state
    res = apply_push(model, start, 0.0, 0.0)
    assert res.after is start and res.energy_change == 0.0


# --- push: impulse balances --------------------------------------------------------------------
STATES = [
    WalkerState(-0.2, 0.2, 1.1, 0.8),
    WalkerState(0.0, 0.05, 0.9, -1.2),
    WalkerState(0.15, -0.1, 0.7, -1.5),
]
IMPULSES = [(3.0, 0.0), (-2.0, 0.0), (1.5, -2.5), (0.0, 4.0)]


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("impulse", IMPULSES)
def test_push_satisfies_momentum_balance(
    setup: tuple[WalkerModel, Flagged, WalkerState], state: WalkerState, impulse: Pt
) -> None:
    model, _, _ = setup
    px, pz = impulse
    res = apply_push(model, state, px, pz, time=1.25)
    after = res.after
    assert (after.theta1, after.theta2) == (state.theta1, state.theta2)  # positions do not jump
    # generalised momentum: M (theta'+ - theta'-) = J_H^T P (to 1e-12 of its size)
    (m11, m12), (_, m22) = model.mass_matrix(state.theta1, state.theta2)
    dd = (after.dtheta1 - state.dtheta1, after.dtheta2 - state.dtheta2)
    (j11, j12), (j21, j22) = hip_jacobian(model, state.theta1)
    gen = (j11 * px + j21 * pz, j12 * px + j22 * pz)
    assert m11 * dd[0] + m12 * dd[1] == pytest.approx(gen[0], abs=1e-12 * math.hypot(px, pz))
    assert m12 * dd[0] + m22 * dd[1] == pytest.approx(gen[1], abs=1e-12 * math.hypot(px, pz))
    # J_H is the hip's velocity Jacobian (reference kinematics)
    v_hip = velocities(model, (state.theta1, state.theta2, 1.0, 0.0))[1]
    assert (j11, j21) == pytest.approx(v_hip, abs=1e-10)
    # independent of the model: the swing leg's angular momentum about the hip is unchanged (no
    # impulse acts on it but at the hip), and the whole robot's about the stance contact point
    # changes by (r_H - r_C) x P (the ground's impulse acts at C)
    hip = positions(model, state.theta1, state.theta2)[1]
    contact = (model.contact_x(state.theta1), 0.0)
    assert angular_momentum(model, after, hip, (2,)) == pytest.approx(
        angular_momentum(model, state, hip, (2,)), abs=1e-9
    )
    arm = (hip[0] - contact[0], hip[1] - contact[1])
    assert angular_momentum(model, after, contact) - angular_momentum(model, state, contact) == pytest.approx(
        cross(arm, (px, pz)), abs=1e-9
    )
    # linear momentum: P plus the reported contact impulse
    p0, p1 = momentum(model, state), momentum(model, after)
    assert p1[0] - p0[0] == pytest.approx(px + res.contact_impulse[0], abs=1e-9)
    assert p1[1] - p0[1] == pytest.approx(pz + res.contact_impulse[1], abs=1e-9)
    # the energy it adds or removes
    assert res.energy_change == pytest.approx(kinetic(model, after) - kinetic(model, state), abs=1e-9)
    assert res.time == 1.25 and res.impulse == (px, pz)


def test_push_acts_at_midstance_or_at_its_time(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    model, law, start = setup
    trajectory: list[tuple[float, WalkerState]] = []
    rec = simulate_step(model, law, start, push=Push(1.0), trajectory=trajectory)
    assert isinstance(rec, StepRecord) and rec.push is not None
    assert rec.push.before.theta1 == pytest.approx(0.0, abs=1e-12)  # theta1 crossing 0
    assert rec.push.energy_change > 0.0  # a forward push at midstance speeds the walker up
    # the jump is in the trajectory: two points at the push time
    at = [st for t, st in trajectory if t == rec.push.time]
    assert rec.push.before in at and rec.push.after in at
    timed = simulate_step(model, law, start, push=Push(-0.5, 0.2, at=0.1))
    assert isinstance(timed, StepRecord) and timed.push is not None
    assert timed.push.time == pytest.approx(0.1, abs=1e-15)
    # the energy balance across the push: E(T-) - E(0+) = input work (real and virtual) + push's
    for r in (rec, timed):
        assert r.push is not None
        gain = model.mechanical_energy(r.end) - model.mechanical_energy(r.start)
        assert gain == pytest.approx(r.input_work + r.virtual_ankle_work + r.push.energy_change, abs=1e-8)
    # a push timed after the heel strike does not act
    late = simulate_step(model, law, start, push=Push(1.0, at=10.0))
    assert isinstance(late, StepRecord) and late.push is None


def test_backward_push_slows_and_a_large_one_fails(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    model, law, start = setup
    small = simulate_step(model, law, start, push=Push(-0.3))
    plain = simulate_step(model, law, start)
    assert isinstance(small, StepRecord) and isinstance(plain, StepRecord)
    assert small.push is not None and small.push.energy_change < 0.0
    assert small.period > plain.period
    big = simulate_step(model, law, start, push=Push(-200.0))
    assert isinstance(big, Failure)


def test_small_push_decays_at_the_floquet_rate() -> None:
    # UVPDW R = 0.5, phi = 0.01: one dominant real multiplier 0.77, two below 0.03 (see
    # test_limit_cycle). After a push of 1e-4 N s at midstance the deviation of the post-impact
    # state from the fixed point aligns with the dominant mode within a few steps, and then each
    # heel strike scales it by max |multiplier| (nonlinear terms O(1e-8) of it).
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    cycle = find_limit_cycle(model, law, guess=to_section(UVPDW_R05))
    assert cycle.converged and cycle.fixed_point is not None
    z = np.array(to_section(cycle.fixed_point))
    recs, failure = simulate(model, law, cycle.fixed_point, 10, pushes={0: Push(1e-4)})
    assert failure is None
    norms = [float(np.linalg.norm(np.array(to_section(r.next_start)) - z)) for r in recs]
    assert norms[0] > 1e-6  # the push moved the walker off the cycle
    for k in range(5, 10):
        assert norms[k] / norms[k - 1] == pytest.approx(cycle.max_multiplier, abs=1e-3)
    # the same push, backwards: the same rate
    back, failure = simulate(model, law, cycle.fixed_point, 8, pushes={0: Push(-1e-4)})
    assert failure is None
    nb = [float(np.linalg.norm(np.array(to_section(r.next_start)) - z)) for r in back]
    assert nb[7] / nb[6] == pytest.approx(cycle.max_multiplier, abs=1e-3)


# --- ground steps ------------------------------------------------------------------------------
@pytest.mark.parametrize("h", [0.01, -0.005, 0.002])
def test_step_impact_is_the_asymmetric_one(setup: tuple[WalkerModel, Flagged, WalkerState], h: float) -> None:
    model, law, start = setup
    rec = simulate_step(model, law, start, ground_step=h, x_offset=0.3, z_offset=0.1)
    assert isinstance(rec, StepRecord), rec
    assert rec.ground_step == h and rec.z_offset == 0.1
    pre, post = rec.end, rec.next_start
    lR = model.l - model.R
    # the guard: the swing sole touches the ground at -h, the legs are not symmetric
    assert lR * (math.cos(pre.theta1) - math.cos(pre.theta2)) == pytest.approx(-h, abs=1e-10)
    assert abs(pre.theta1 + pre.theta2) > 1e-4
    assert (post.theta1, post.theta2) == (pre.theta2, pre.theta1)
    # the impact's own geometry (virtual-flat: the round feet of radius R, Sec. V-B), in the old
    # stance frame; the new frame is placed so that the hip (one material point) coincides
    r = model.params.impact_radius
    hip = positions(model, pre.theta1, pre.theta2, r)[1]
    hip_new = positions(model, post.theta1, post.theta2, r)[1]
    shift = (hip[0] - hip_new[0], hip[1] - hip_new[1])
    contact = (
        hip[0] - (model.l - r) * math.sin(pre.theta2),
        hip[1] - (model.l - r) * math.cos(pre.theta2) - r,
    )
    l_pre = angular_momentum(model, pre, contact, R=r)
    l_post = angular_momentum(model, post, contact, shift=shift, R=r)
    assert l_post == pytest.approx(l_pre, abs=1e-9)
    # the trailing leg (old stance leg, new swing leg: body 2 after the swap) about the hip
    assert angular_momentum(model, post, hip, (2,), shift=shift, R=r) == pytest.approx(
        angular_momentum(model, pre, hip, (0,), R=r), abs=1e-9
    )
    if r == model.R:  # the new contact point is on the lower ground, where the new frame starts
        assert contact[1] == pytest.approx(-h, abs=1e-10)
        assert shift == pytest.approx((rec.impact.x_offset_advance, -h), abs=1e-12)
    # energy is lost, the CoM is continuous in the world frame (x_offset, z_offset bookkeeping)
    assert rec.impact_loss > 0.0
    before = world_com(model, pre, rec.x_offset, rec.z_offset)
    after = world_com(model, post, rec.x_offset + rec.impact.x_offset_advance, rec.z_offset - h)
    assert after == pytest.approx(before, abs=1e-12)
    # the impact map is heel_strike_reset, applied to the asymmetric configuration
    assert heel_strike_reset(model, pre).state == post


def test_step_down_lands_later_step_up_earlier(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    model, law, start = setup
    level, down, up = (simulate_step(model, law, start, ground_step=h) for h in (0.0, 0.005, -0.005))
    assert isinstance(level, StepRecord) and isinstance(down, StepRecord) and isinstance(up, StepRecord)
    assert up.period < level.period < down.period
    assert up.step_length < level.step_length < down.step_length


def test_tiny_steps_approach_the_level_step(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    # the two guards (two-stage step down, step up) are continuous at h = 0: O(h) changes
    model, law, start = setup
    level = simulate_step(model, law, start)
    assert isinstance(level, StepRecord)
    for h in (1e-8, -1e-8):
        rec = simulate_step(model, law, start, ground_step=h)
        assert isinstance(rec, StepRecord)
        assert rec.period == pytest.approx(level.period, abs=1e-6)
        assert to_section(rec.next_start) == pytest.approx(to_section(level.next_start), abs=1e-6)


def test_step_up_too_high_hits_the_riser(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    model, law, start = setup
    out = simulate_step(model, law, start, ground_step=-0.3)
    assert isinstance(out, Failure)
    assert "riser" in out.message


def test_world_height_follows_the_terrain(setup: tuple[WalkerModel, Flagged, WalkerState]) -> None:
    model, law, start = setup
    terrain = terrain_from_steps([0.002, -0.001, 0.003], model.l)
    recs, failure = simulate(model, law, start, 4, terrain=terrain)
    assert failure is None
    assert [r.z_offset for r in recs] == pytest.approx([0.0, -0.002, -0.001, -0.004], abs=1e-15)
    assert [r.ground_step for r in recs] == [0.002, -0.001, 0.003, 0.0]
    for a, b in itertools.pairwise(recs):
        za = world_com(model, a.end, a.x_offset, a.z_offset)
        zb = world_com(model, b.start, b.x_offset, b.z_offset)
        assert zb == pytest.approx(za, abs=1e-12)


# --- terrain -----------------------------------------------------------------------------------
def test_random_terrain_is_reproducible() -> None:
    a = random_terrain(0.01, 7, 50, 1.0)
    b = random_terrain(0.01, 7, 50, 1.0)
    c = random_terrain(0.01, 8, 50, 1.0)
    assert a == b and a.steps != c.steps
    assert len(a.steps) == 50 and a.height(50) == 0.0 and a.height(-1) == 0.0
    # its spread is sigma (50 samples: within 40 %) and its mean about 0
    s = np.array(a.steps)
    assert 0.006 < float(np.std(s)) < 0.014 and abs(float(np.mean(s))) < 0.005
    assert a.describe() == {"kind": "random", "sigma": 0.01, "seed": 7, "steps": 50}
    assert random_terrain(0.0, 1, 3, 1.0).steps == (0.0, 0.0, 0.0)
    assert Terrain().describe() == {"kind": "level"}


def test_walk_on_random_terrain_is_reproducible() -> None:
    model, law, start = _setup(CASES[0])
    t = random_terrain(0.002, 3, 6, model.l)
    r1, f1 = simulate(model, law, start, 6, terrain=t)
    r2, f2 = simulate(model, law, start, 6, terrain=random_terrain(0.002, 3, 6, model.l))
    assert (f1 is None) == (f2 is None)
    _records_equal(r1, r2)
    assert [r.ground_step for r in r1] == list(t.steps[: len(r1)])


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: check_push(math.nan, 0.0), "finite"),
        (lambda: check_push(0.0, math.inf), "finite"),
        (lambda: check_push(2000.0, 0.0), "exceeds the limit 1000"),
        (lambda: Push(1.0, at=-1.0), "at=-1.0"),
        (lambda: Push(1.0, at=math.nan), "finite"),
        (lambda: check_step_height(math.nan, 1.0), "finite"),
        (lambda: check_step_height(0.5, 1.0), r"\|h\| < 0.5 m"),
        (lambda: terrain_from_steps([0.0, -0.7], 1.0), "-0.7"),
        (lambda: random_terrain(-0.1, 1, 3, 1.0), r"\[0, 0.166667\)"),
        (lambda: random_terrain(math.nan, 1, 3, 1.0), "sigma=nan"),
    ],
)
def test_bad_disturbances_are_rejected(call: Callable[[], object], match: str) -> None:
    with pytest.raises(DisturbanceError, match=match):
        call()


# --- the ticked simulator (the simulator node's core) -------------------------------------------
def _ticked(
    model: WalkerModel, start: WalkerState, ticks: int, dt: float, sim: TickSimulator
) -> list[TickResult]:
    return [sim.advance(dt, (0.0, 0.0)) for _ in range(ticks)]


def test_ticked_walk_on_terrain_matches_simulate() -> None:
    # passive gait: the held zero torque is the law itself, so the ticked run is the same ODE
    model, law, start = _setup(CASES[2])
    terrain = terrain_from_steps([0.003, -0.002, 0.0, 0.001], model.l)
    recs, failure = simulate(model, law, start, 4, terrain=terrain)
    assert failure is None
    sim = TickSimulator(model, start)
    sim.terrain = terrain
    results = _ticked(model, start, int(sum(r.period for r in recs) / 0.002) + 5, 0.002, sim)
    strikes = [s for r in results for s in r.heel_strikes]
    heights = [h for r in results for h in r.ground_steps]
    assert len(strikes) == 4 and heights == list(terrain.steps)
    for rec, (t, impact) in zip(recs, strikes, strict=True):
        assert t == pytest.approx(rec.t_start + rec.period, abs=1e-9)
        assert impact.state == pytest.approx(rec.next_start, abs=1e-8)
    assert sim.z_offset == pytest.approx(-0.002, abs=1e-15)
    assert sim.x_offset == pytest.approx(sum(r.impact.x_offset_advance for r in recs), abs=1e-8)


def test_ticked_push_and_ground_step_override() -> None:
    model, law, start = _setup(CASES[2])
    dt = 0.002
    sim = TickSimulator(model, start)
    for _ in range(50):
        sim.advance(dt, (0.0, 0.0))
    t_push = sim.time
    res = sim.apply_push(1.5, 0.0)
    assert res.time == t_push and sim.state == res.after and res.energy_change > 0.0
    sim.ground_steps[0] = 0.004  # the ground_step topic: the next heel strike only
    while sim.steps == 0:
        out = sim.advance(dt, (0.0, 0.0))
    assert out.ground_steps == [0.004] and sim.z_offset == -0.004 and sim.ground_steps == {}
    ref = simulate_step(model, law, start, push=Push(1.5, 0.0, at=t_push), ground_step=0.004)
    assert isinstance(ref, StepRecord)
    assert out.heel_strikes[0][0] == pytest.approx(ref.period, abs=1e-9)
    assert out.heel_strikes[0][1].state == pytest.approx(ref.next_start, abs=1e-8)
    sim.reset(start)
    assert (sim.z_offset, sim.steps, sim.tripped) == (0.0, 0, None)


def test_ticked_step_up_too_high_trips() -> None:
    model, _, start = _setup(CASES[2])
    sim = TickSimulator(model, start)
    sim.ground_steps[0] = -0.3
    for _ in range(1000):
        sim.advance(0.002, (0.0, 0.0))
        if sim.tripped:
            break
    assert sim.tripped is not None and "riser" in sim.tripped and sim.steps == 0
