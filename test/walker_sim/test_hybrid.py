"""The hybrid system (walker_sim.hybrid): energy balance under torque, step bookkeeping, failures,
and the fixed-tick TickSimulator.

Energies are computed here from the point masses (positions from the geometry, velocities by a
5-point finite difference, ~1e-12 relative), not by the model. The input work is checked two
ways: against StepRecord.input_work (integrated by DOP853 alongside the state) and against a
trapezoid of the power theta'^T S u sampled on a fine grid, computed from the law's torques.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence

import numpy as np
import pytest

from walker_sim.engine import walking
from walker_sim.engine.layout import LAW_HELD, TOO_MANY_STEPS, U2, set_law
from walker_sim.errors import IntegrationError
from walker_sim.hybrid import (
    DEFAULT_TOLERANCES,
    Failure,
    FailureKind,
    SimulationLimits,
    StepRecord,
    TickSimulator,
    engine_params,
    simulate,
    simulate_step,
)
from walker_sim.impact import ImpactResult
from walker_sim.integrator import State4, integrate
from walker_sim.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

Flagged = Callable[[float, float, float, float], tuple[float, float, bool]]

# Post-impact fixed points of the gaits (from find_limit_cycle), used as walking start states.
UVPDW_R05 = WalkerState(-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
UVPDW_VF = WalkerState(-0.30213332790985364, 0.30213332790985364, 1.0785475586564681, 0.8097065591286412)
PASSIVE_0525 = WalkerState(-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
CTR_25 = WalkerState(-0.18823329487796162, 0.18823329487796162, 0.8427421337115918, 0.5441369711175106)
VPDW_02 = WalkerState(-0.19577828012747694, 0.19577828012747694, 0.8918427236052359, 0.6000697957286208)


# --- reference mechanics ----------------------------------------------------------------------
def rolling_radius(p: WalkerParameters) -> float:
    return p.radius if p.feet is Feet.SEMICIRCULAR else 0.0


def positions(p: WalkerParameters, t1: float, t2: float) -> list[tuple[float, float]]:
    R = rolling_radius(p)
    hip = (R * t1 + (p.l - R) * math.sin(t1), R + (p.l - R) * math.cos(t1))
    stance = (R * t1 + (p.a - R) * math.sin(t1), R + (p.a - R) * math.cos(t1))
    return [stance, hip, (hip[0] - p.b * math.sin(t2), hip[1] - p.b * math.cos(t2))]


def d1(f: Callable[[float], float], h: float = 1e-3) -> float:
    return (f(-2 * h) - 8 * f(-h) + 8 * f(h) - f(2 * h)) / (12 * h)


def energy(p: WalkerParameters, st: Sequence[float], x_offset: float = 0.0) -> float:
    """Kinetic + potential energy of the three point masses (Eq. 2) on slope p.slope."""
    t1, t2, w1, w2 = st
    ms = (p.mass_leg, p.mass_hip, p.mass_leg)
    gn, gt = p.gravity * math.cos(p.slope), p.gravity * math.sin(p.slope)
    e = 0.0
    for i, (m, (x, z)) in enumerate(zip(ms, positions(p, t1, t2), strict=True)):
        vx = d1(lambda s, i=i: positions(p, t1 + s * w1, t2 + s * w2)[i][0])
        vz = d1(lambda s, i=i: positions(p, t1 + s * w1, t2 + s * w2)[i][1])
        e += 0.5 * m * (vx * vx + vz * vz) + m * (gn * z - gt * (x + x_offset))
    return e


def com_x(p: WalkerParameters, st: Sequence[float]) -> float:
    ms = (p.mass_leg, p.mass_hip, p.mass_leg)
    return sum(m * r[0] for m, r in zip(ms, positions(p, st[0], st[1]), strict=True)) / p.total_mass


def powers(p: WalkerParameters, law: Flagged, st: Sequence[float]) -> tuple[float, float, float]:
    """(real input power, its per-joint absolute value, virtual ankle power) at a state.

    theta'^T S u = theta1' u1 + theta_H' u2 (Eq. 3): the ankle torque is the law's for flat feet,
    none for semicircular feet, the virtual -M R g_n sin(theta1) for virtual-flat feet.
    """
    t1, t2, w1, w2 = st
    u1, u2, _ = law(t1, t2, w1, w2)
    hip = (w1 - w2) * u2
    if p.feet is Feet.FLAT:
        return (w1 * u1 + hip, abs(w1 * u1) + abs(hip), 0.0)
    virtual = 0.0
    if p.feet is Feet.VIRTUAL_FLAT:
        virtual = w1 * (-p.total_mass * p.radius * p.gravity * math.cos(p.slope) * math.sin(t1))
    return (hip, abs(hip), virtual)


def sample(model: WalkerModel, law: Flagged, start: WalkerState, period: float, n: int) -> list[State4]:
    """The state at n + 1 equally spaced times over [0, period] (integration restarted per sample)."""
    p = engine_params(model, law)
    y: State4 = tuple(start)  # type: ignore[assignment]
    out = [y]
    h = 1e-3
    for k in range(n):
        res = integrate(p, period * k / n, y, period * (k + 1) / n, event=None, h_guess=h)
        y, h = res.y, res.h_next
        out.append(y)
    return out


def _step(model: WalkerModel, law: Flagged, start: WalkerState, **kw: object) -> StepRecord:
    out = simulate_step(model, law, start, **kw)  # type: ignore[arg-type]
    assert isinstance(out, StepRecord), out
    return out


# --- Eq. (3): dE/dt = theta'^T S u -------------------------------------------------------------
ENERGY_CASES = [
    ("vpdw", WalkerParameters(feet=Feet.FLAT, radius=0.0), 0.02, 2.5, VPDW_02),
    ("ctr", WalkerParameters(feet=Feet.FLAT, radius=0.0), 0.02, 2.5, CTR_25),
    ("ctr", WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.01), 0.02, 8.0, CTR_25),
    ("uvpdw", WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5), 0.01, 2.5, UVPDW_R05),
    ("uvpdw", WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=-0.005), 0.02, 2.5, UVPDW_R05),
    ("uvpdw", WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), 0.01, 2.5, UVPDW_VF),
    # off the cycle, so that the virtual ankle's net work is not ~0 (Eq. 31 needs the cycle)
    (
        "uvpdw",
        WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5),
        0.01,
        2.5,
        WalkerState(-0.25, 0.25, 1.0, 0.8),
    ),
]


def trapezoids(h: float, values: Sequence[float]) -> tuple[list[float], list[float]]:
    """Running trapezoid of equally spaced samples with step h, and with step 2h (even indices;
    odd entries repeat the previous even one)."""
    fine, coarse = [0.0], [0.0]
    for k in range(1, len(values)):
        fine.append(fine[-1] + 0.5 * h * (values[k - 1] + values[k]))
        coarse.append(coarse[-1] + h * (values[k - 2] + values[k]) if k % 2 == 0 else coarse[-1])
    return fine, coarse


@pytest.mark.parametrize(
    ("name", "params", "phi", "mu", "start"),
    ENERGY_CASES,
    ids=[f"{c[0]}-{c[1].feet.value}-slope{c[1].slope}-mu{c[3]}" for c in ENERGY_CASES],
)
def test_energy_change_equals_input_work(
    name: str, params: WalkerParameters, phi: float, mu: float, start: WalkerState
) -> None:
    # E(t) - E(0+) (point masses) equals the work of theta'^T S u (Eq. 3), plus the virtual
    # ankle's work for virtual-flat feet:
    # * at the heel strike, StepRecord.input_work + virtual_ankle_work (DOP853's own quadrature):
    #   to 1e-9 J (measured ~5e-12; the state is good to 1e-11);
    # * at every 100th of 1200 samples, a trapezoid of the power computed here from the law's
    #   torques, h = T/1200 ~ 7e-4 s: its O(h^2) error is <= h^2/12 T max|p''| ~ 1e-5 J, tolerance
    #   3e-5 J; the Richardson-corrected trapezoid (T_h + (T_h - T_2h)/3, O(h^4)) to 1e-8 J.
    model = WalkerModel(params)
    law = make_law(name, model, phi=phi, mu=mu).torque_flagged
    rec = _step(model, law, start)
    assert not rec.saturated
    e0, e1 = energy(params, rec.start), energy(params, rec.end)
    assert abs(e1 - e0) > 0.05  # the torque does real work (or the virtual ankle, below)
    assert rec.input_work + rec.virtual_ankle_work == pytest.approx(e1 - e0, abs=1e-9)
    if params.feet is Feet.VIRTUAL_FLAT:
        # int theta1' (-M R g_n sin theta1) dt = M R g_n (cos theta1(T) - cos theta1(0)) exactly
        mrg = params.total_mass * params.radius * params.gravity * math.cos(params.slope)
        closed = mrg * (math.cos(rec.end.theta1) - math.cos(rec.start.theta1))
        assert rec.virtual_ankle_work == pytest.approx(closed, abs=1e-10)
    else:
        assert rec.virtual_ankle_work == 0.0

    n = 1200
    states = sample(model, law, start, rec.period, n)
    assert states[-1] == pytest.approx(tuple(rec.end), abs=1e-8)
    pw = [powers(params, law, y) for y in states]
    fine, coarse = trapezoids(rec.period / n, [p[0] + p[2] for p in pw])
    for k in range(100, n + 1, 100):
        de = energy(params, states[k]) - e0
        assert fine[k] == pytest.approx(de, abs=3e-5), k
        assert fine[k] + (fine[k] - coarse[k]) / 3 == pytest.approx(de, abs=1e-8), k
    work, work_2h = trapezoids(rec.period / n, [p[0] for p in pw])
    assert work[-1] + (work[-1] - work_2h[-1]) / 3 == pytest.approx(rec.input_work, abs=1e-8)


def _abs_power_integral(model: WalkerModel, law: Flagged, rec: StepRecord, n: int) -> float:
    states = sample(model, law, rec.start, rec.period, n)
    fine, _ = trapezoids(rec.period / n, [powers(model.params, law, y)[1] for y in states])
    return fine[-1]


def test_input_energy_without_sign_change() -> None:
    # UVPDW: theta_H' u_H >= 0 all along (Sec. IV-B), so int |p| = int p: input_energy equals
    # input_work (rounding) and a fine trapezoid of |p| (n = 2400: error ~1e-7 J).
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    rec = _step(model, law, UVPDW_R05)
    assert rec.input_energy == pytest.approx(rec.input_work, rel=1e-12)
    assert rec.input_energy == pytest.approx(_abs_power_integral(model, law, rec, 2400), abs=1e-6)


@pytest.mark.parametrize(("name", "start"), [("vpdw", VPDW_02), ("ctr", CTR_25)])
def test_input_energy_with_sign_change(name: str, start: WalkerState) -> None:
    # VPDW and CTR on flat feet: the hip power changes sign once per step, so |p| has a kink;
    # the integrator splits the step at the zero (integrator.abs_power_integral).
    # Eq. (25)'s int |p| per joint against a fine trapezoid (n = 4800, h ~ 1.5e-4 s: the kink
    # costs ~h^2 |dp/dt| ~ 1e-7 J; n = 4800 and 19200 agree to 4e-8 J): tolerance 1e-6 J, the
    # accuracy a specific resistance to 1e-6 relative needs.
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    law = make_law(name, model, phi=0.02, mu=2.5).torque_flagged
    rec = _step(model, law, start)
    assert rec.input_energy > abs(rec.input_work) + 5e-4  # some power is negative (vpdw: 8e-4 J)
    assert rec.input_energy == pytest.approx(_abs_power_integral(model, law, rec, 4800), abs=1e-6)


def test_mechanical_energy_of_model_tracks_world_offset() -> None:
    # On a slope the potential depends on the world x of the stance frame: the model's E with the
    # x_offset equals the point masses' (1e-10 J), so E is continuous across the frame's advance.
    p = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=0.04)
    model = WalkerModel(p)
    for x_off in (0.0, 0.6, 12.0):
        assert model.mechanical_energy(UVPDW_R05, x_off) == pytest.approx(
            energy(p, UVPDW_R05, x_off), abs=1e-10
        )


# --- step bookkeeping ------------------------------------------------------------------------------
def test_step_record_metrics() -> None:
    # step_length = CoM advance over the step (point masses, 1e-12 m), speed = step/T (Eq. 26),
    # specific resistance = int|p| / (M g dX_g) (Eq. 24-25), impact loss = KE lost at the strike,
    # next_start = the reset of end; t_start and x_offset passed through.
    p = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    model = WalkerModel(p)
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    rec = _step(model, law, UVPDW_R05, t_start=2.0, x_offset=1.5)
    assert rec.t_start == 2.0 and rec.x_offset == 1.5
    assert rec.step_length == pytest.approx(com_x(p, rec.end) - com_x(p, rec.start), abs=1e-12)
    assert rec.speed == pytest.approx(rec.step_length / rec.period, rel=1e-15)
    assert rec.specific_resistance(p.total_mass, p.gravity) == pytest.approx(
        rec.input_energy / (p.total_mass * p.gravity * rec.step_length), rel=1e-15
    )
    assert rec.impact_loss == pytest.approx(
        model.kinetic_energy(rec.end) - model.kinetic_energy(rec.next_start), abs=1e-12
    )
    assert rec.impact_loss == rec.impact.energy_loss
    assert rec.next_start == rec.impact.state
    assert rec.start == UVPDW_R05


def test_simulate_chains_steps_in_the_world_frame() -> None:
    # simulate(): each step starts where the last one's reset left it, at the accumulated time and
    # stance-frame offset; the world CoM is continuous from step to step (1e-12 m) and advances by
    # the step lengths.
    p = WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525)
    model = WalkerModel(p)
    law = make_law("passive", model).torque_flagged
    start = WalkerState(-0.25, 0.25, 1.0, 0.3)  # off the cycle: steps differ
    recs, fail = simulate(model, law, start, 5)
    assert fail is None and len(recs) == 5
    assert recs[0].t_start == 0.0 and recs[0].x_offset == 0.0
    for a, b in itertools.pairwise(recs):
        assert b.start == a.next_start
        assert b.t_start == pytest.approx(a.t_start + a.period, abs=1e-15)
        assert b.x_offset == pytest.approx(a.x_offset + a.impact.x_offset_advance, abs=1e-15)
        assert com_x(p, b.start) + b.x_offset == pytest.approx(com_x(p, a.end) + a.x_offset, abs=1e-12)
    total = sum(r.step_length for r in recs)
    assert com_x(p, recs[-1].end) + recs[-1].x_offset - com_x(p, start) == pytest.approx(total, abs=1e-12)
    # energy balance on a slope: the potential drop M g_t dX_g feeds the impact losses
    e_first = energy(p, recs[0].start, 0.0)
    e_last = energy(p, recs[-1].next_start, recs[-1].x_offset + recs[-1].impact.x_offset_advance)
    assert e_last - e_first == pytest.approx(-sum(r.impact_loss for r in recs), abs=1e-9)


def test_semicircular_r0_equals_flat_with_zero_ankle_torque() -> None:
    # Eq. (21) with R = 0 is Eq. (1) with u1 = 0: with zero ankle torque the semicircular model
    # of radius 0 walks exactly like flat feet: same integration points, states, periods, works
    # and resets to 1e-12 over 4 steps. (That the semicircular model drops a commanded u1 is
    # checked on the right-hand side in test_model.)
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    semi = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0, slope=0.0525))
    no_ankle = make_law("passive", flat).torque_flagged
    with_ankle = make_law("passive", semi).torque_flagged
    sf, ss = PASSIVE_0525, PASSIVE_0525
    xf = xs = 0.0
    for _ in range(4):
        tf: list[tuple[float, WalkerState]] = []
        ts: list[tuple[float, WalkerState]] = []
        rf = _step(flat, no_ankle, sf, x_offset=xf, trajectory=tf)
        rs = _step(semi, with_ankle, ss, x_offset=xs, trajectory=ts)
        assert len(tf) == len(ts) > 10
        for (ta, a), (tb, b) in zip(tf, ts, strict=True):
            assert tb == pytest.approx(ta, abs=1e-12)
            assert tuple(b) == pytest.approx(tuple(a), abs=1e-12)
        for field in ("period", "step_length", "input_work", "input_energy", "impact_loss"):
            assert getattr(rs, field) == pytest.approx(getattr(rf, field), abs=1e-12), field
        assert tuple(rs.next_start) == pytest.approx(tuple(rf.next_start), abs=1e-12)
        sf, ss = rf.next_start, rs.next_start
        xf += rf.impact.x_offset_advance
        xs += rs.impact.x_offset_advance
    assert xs == pytest.approx(xf, abs=1e-12)


# --- failures ---------------------------------------------------------------------------------
def test_failures_are_detected_and_named() -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    passive = make_law("passive", model).torque_flagged
    # too slow to pass midstance: theta1' reaches 0
    traj: list[tuple[float, WalkerState]] = []
    out = simulate_step(model, passive, WalkerState(-0.3, 0.3, 0.3, 0.0), trajectory=traj)
    assert isinstance(out, Failure) and out.kind is FailureKind.BACKWARD
    # it stops at the first accepted point with theta1' <= 0: the one before still moved forward
    assert out.state.dtheta1 <= 0.0
    assert len(traj) >= 2 and traj[-1][1] == out.state and traj[-2][1].dtheta1 > 0.0
    assert "backwards" in out.message
    # hip below fall_height * l (point feet: with R = 0.5 the hip never gets below R = 0.5 l)
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    out = simulate_step(flat, passive, WalkerState(-1.1, 1.1, 0.5, 0.0))
    assert isinstance(out, Failure) and out.kind is FailureKind.FALL
    assert flat.hip_position(out.state.theta1)[1] < 0.5 * flat.l
    # no heel strike within max_step_time
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    out = simulate_step(model, law, UVPDW_R05, limits=SimulationLimits(max_step_time=0.3))
    assert isinstance(out, Failure) and out.kind is FailureKind.NO_HEEL_STRIKE
    assert out.time == pytest.approx(0.3, abs=1e-12)

    # a law at its torque limit: a failure by default, a flagged step when allowed. UVPDW's hip
    # torque on this cycle peaks at ~0.3 N m (u_H grows as theta_H' falls after midstance):
    # with a 0.1 N m limit it saturates in the second half of the step.
    saturated = make_law("uvpdw", model, phi=0.01, torque_limit=0.1).torque_flagged
    out = simulate_step(model, saturated, UVPDW_R05)
    assert isinstance(out, Failure) and out.kind is FailureKind.SINGULARITY
    assert saturated(*out.state)[2]
    rec = simulate_step(model, saturated, UVPDW_R05, limits=SimulationLimits(fail_on_saturation=False))
    assert isinstance(rec, StepRecord) and rec.saturated
    recs, fail = simulate(model, saturated, UVPDW_R05, 3)
    assert recs == [] and fail is not None and fail.kind is FailureKind.SINGULARITY


# --- TickSimulator --------------------------------------------------------------------------------
def _tick_until_strike(
    sim: TickSimulator, dt: float, command: Callable[[WalkerState], tuple[float, float]]
) -> tuple[float, ImpactResult]:
    for _ in range(100000):
        res = sim.advance(dt, command(sim.state))
        if res.heel_strikes:
            return res.heel_strikes[0]
    raise AssertionError("no heel strike")


@pytest.mark.parametrize(
    ("params", "start"),
    [
        (WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525), PASSIVE_0525),
        (WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5), UVPDW_VF),
    ],
    ids=["passive-slope", "virtual-flat-passive"],
)
def test_tick_simulator_passive_matches_continuous_step(params: WalkerParameters, start: WalkerState) -> None:
    # With zero command there is no zero-order-hold error (the virtual ankle torque is part of
    # the dynamics, evaluated continuously, not held): the heel strike located inside a 1 ms tick
    # is the continuous one to 1e-9 s, the reset state to 1e-8, the world offset to 1e-9 m.
    model = WalkerModel(params)
    rec = _step(model, make_law("passive", model).torque_flagged, start)
    sim = TickSimulator(model, start)
    t_strike, imp = _tick_until_strike(sim, 1e-3, lambda s: (0.0, 0.0))
    assert t_strike == pytest.approx(rec.period, abs=1e-9)
    assert tuple(imp.state) == pytest.approx(tuple(rec.next_start), abs=1e-8)
    assert sim.steps == 1
    assert sim.x_offset == pytest.approx(rec.impact.x_offset_advance, abs=1e-9)
    assert sim.time == pytest.approx(math.ceil(rec.period / 1e-3) * 1e-3, abs=1e-9)


def test_tick_simulator_several_strikes_in_one_tick() -> None:
    # One 3 s tick of passive slope walking holds 4 heel strikes, each located exactly (1e-9 s
    # against simulate()), and the state/offset/step count follow.
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    recs, fail = simulate(model, make_law("passive", model).torque_flagged, PASSIVE_0525, 5)
    assert fail is None
    sim = TickSimulator(model, PASSIVE_0525)
    res = sim.advance(3.0, (0.0, 0.0))
    times = [t for t, _ in res.heel_strikes]
    expected = [r.t_start + r.period for r in recs if r.t_start + r.period < 3.0]
    assert len(times) == len(expected) == 4
    assert times == pytest.approx(expected, abs=1e-9)
    assert sim.steps == 4 and sim.time == 3.0
    assert sim.x_offset == pytest.approx(sum(r.impact.x_offset_advance for r in recs[:4]), abs=1e-9)
    assert res.input_work == 0.0
    sim.reset(PASSIVE_0525)
    assert (sim.time, sim.x_offset, sim.steps, sim.state) == (0.0, 0.0, 0, PASSIVE_0525)


def test_tick_work_across_a_heel_strike() -> None:
    # A 50 ms tick with a constant hip torque that contains a heel strike: the tick's input work
    # is the work before plus after the strike, i.e. E(end) - E(start) + the impact loss (level
    # ground, E from the point masses with the world offsets: 1e-9 J).
    p = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    model = WalkerModel(p)
    rec = _step(model, make_law("passive", model).torque_flagged, UVPDW_R05)
    sim = TickSimulator(model, UVPDW_R05)
    sim.advance(rec.period - 0.02, (0.0, 0.0))
    e_start = energy(p, sim.state, sim.x_offset)
    res = sim.advance(0.05, (0.0, 2.0))
    assert len(res.heel_strikes) == 1
    loss = res.heel_strikes[0][1].energy_loss
    e_end = energy(p, sim.state, sim.x_offset)
    assert res.input_work == pytest.approx(e_end - e_start + loss, abs=1e-9)
    assert abs(res.input_work) > 1e-3


def test_tick_simulator_with_law_per_tick_tracks_continuous_feedback() -> None:
    # UVPDW evaluated once per tick and held (the ROS controller loop) vs the continuous law. The
    # hold lags the torque by dt/2 on average, so the error is first order in dt: measured
    # 2.2e-4 s in the heel-strike time and 1.8e-4 in the reset state at dt = 1 ms. Tolerances:
    # 1e-3 s / 1e-3 at 1 ms, and halving dt must halve the error (ratio 1.6..2.4).
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01)
    rec = _step(model, law.torque_flagged, UVPDW_R05)
    errs = []
    for dt in (1e-3, 5e-4):
        sim = TickSimulator(model, UVPDW_R05)
        t_strike, imp = _tick_until_strike(sim, dt, lambda s: law.torque(*s))
        err_t = abs(t_strike - rec.period)
        err_s = max(abs(a - b) for a, b in zip(imp.state, rec.next_start, strict=True))
        assert err_t < 1e-3 and err_s < 1e-3
        errs.append(err_t)
    assert 1.6 < errs[0] / errs[1] < 2.4, errs


def test_tick_result_work_equals_energy_change() -> None:
    # Per tick, the integrated input power equals the energy change (Eq. 3) to 1e-9 J: a constant
    # hip torque held over 50 ticks of 2 ms on semicircular feet (no strike in that window).
    p = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    model = WalkerModel(p)
    sim = TickSimulator(model, UVPDW_R05)
    e_prev = energy(p, sim.state)
    total = 0.0
    for k in range(50):
        res = sim.advance(2e-3, (7.0, 1.5 + 0.01 * k))  # u1 = 7 is dropped: no ankle
        assert not res.heel_strikes
        e_now = energy(p, sim.state)
        assert res.input_work == pytest.approx(e_now - e_prev, abs=1e-9)
        assert res.input_energy == pytest.approx(abs(res.input_work), abs=1e-12)
        total += res.input_work
        e_prev = e_now
    assert total > 0.1


@pytest.mark.parametrize("command", [(math.nan, 0.0), (0.0, math.nan), (0.0, math.inf), (0.0, 1e300)])
def test_tick_simulator_keeps_state_on_floating_point_error(command: tuple[float, float]) -> None:
    # A non-finite (or absurd) command raises FloatingPointError and leaves state, time, offset and
    # step count exactly as they were; the simulator then keeps working.
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    sim = TickSimulator(model, PASSIVE_0525)
    sim.advance(0.01, (0.0, 0.0))
    before = (sim.state, sim.time, sim.x_offset, sim.steps)
    with pytest.raises(FloatingPointError):
        sim.advance(0.001, command)
    assert (sim.state, sim.time, sim.x_offset, sim.steps) == before
    sim.advance(0.001, (0.0, 0.0))
    assert sim.time == pytest.approx(before[1] + 0.001, abs=1e-15)


def test_tick_simulator_keeps_state_when_a_tick_exceeds_the_step_cap() -> None:
    # A 1 g leg 1 cm below the hip under a held 1e6 N m: tiny steps that never underflow. The tick
    # stops at the engine's cap of attempted steps (TOO_MANY_STEPS) and raises; as after an
    # underflow, state, time, offset and step count stay as they were, and the simulator goes on.
    model = WalkerModel(WalkerParameters(mass_leg=1e-3, b=0.01))
    sim = TickSimulator(model, WalkerState(-0.14, 0.14, 1.0, 1.0))
    sim.advance(0.002, (0.0, 0.0))
    before = (sim.state, sim.time, sim.x_offset, sim.steps)
    with pytest.raises(
        IntegrationError, match=r"^more than 100000 integration steps in one integration at t = 0\.002"
    ):
        sim.advance(0.002, (0.0, 1e6))
    assert (sim.state, sim.time, sim.x_offset, sim.steps) == before
    # the code of the tick kernel itself (its caller's state untouched by design)
    p = model.engine_array.copy()
    set_law(p, LAW_HELD)
    DEFAULT_TOLERANCES.apply(p)
    p[U2] = 1e6
    out = np.empty(walking.TICK_SIZE)
    heights, strikes = np.zeros(64), np.empty((64, 12))
    code, n = walking.tick(
        p, np.array(sim.state), sim.time, 0.002, 0.0, 0.0, 0, False, 0.0, heights, strikes, out
    )
    assert (code, n) == (TOO_MANY_STEPS, 0)
    assert sim.time < out[walking.T_ERROR_T] < sim.time + 0.002
    sim.advance(0.002, (0.0, 0.0))
    assert sim.time == pytest.approx(before[1] + 0.002, abs=1e-15)


def test_round_feet_fall_is_detected_by_the_stance_angle() -> None:
    # With R = 0.5 l the hip is never below 0.5 l (it stays >= R), so a walker rolling over its
    # foot must be caught by the stance-leg angle limit (SimulationLimits.max_leg_angle, 1.2 rad).
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    passive = make_law("passive", model).torque_flagged
    out = simulate_step(model, passive, WalkerState(-0.2, 0.2, 4.0, 0.0))
    assert isinstance(out, Failure) and out.kind is FailureKind.FALL
    assert "stance leg" in out.message
    assert abs(out.state.theta1) > 1.2 and model.hip_position(out.state.theta1)[1] >= 0.5
