"""Per-step metrics from sampled joint states (Eq. 24-27, the VPDW check), online == offline."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from walker_analysis import virtual_gravity as vg
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_analysis.samples import parse_heel_strike_step
from walker_analysis.steps import (
    STEP_FIELDS,
    JointSamples,
    StepTracker,
    analyze_steps,
    detect_strikes,
    find_strikes,
    parse_heel_strike,
    running_quantities,
)
from walker_control.laws import make_law
from walker_sim.hybrid import TickSimulator
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters


def _run(feet: Feet, controller: str, seconds: float, rate: float = 500.0, **gains: float) -> SampledRun:
    model = WalkerModel(WalkerParameters(feet=feet, radius=0.0 if feet is Feet.FLAT else 0.5))
    law = make_law(controller, model, **gains)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    return simulate_samples(model, law.torque_flagged, lc.fixed_point, seconds, rate)


@pytest.fixture(scope="module")
def uvpdw() -> SampledRun:
    return _run(Feet.SEMICIRCULAR, "uvpdw", 4.2, phi=0.01)


def test_uvpdw_specific_resistance_is_tan_phi_from_samples(uvpdw: SampledRun) -> None:
    """Eq. (27): UVPDW achieves the minimum specific resistance tan(phi), here from 500 Hz samples."""
    model = uvpdw.model
    for strikes in (uvpdw.strike_times, []):  # exact heel-strike events, or estimated from samples
        steps = analyze_steps(model, uvpdw.samples, strikes)
        assert len(steps) == 5  # the partial step 1 (from the limit cycle's 0+ state at t = 0) and 4 more
        for s in steps:
            assert s.specific_resistance == pytest.approx(math.tan(0.01), rel=3e-3)
            assert s.tan_phi_effective == pytest.approx(s.specific_resistance, rel=1e-9)  # u_H theta_H' > 0
            assert s.period == pytest.approx(0.8246, rel=2e-3)
            assert s.step_length == pytest.approx(0.5958, rel=2e-3)
            assert s.speed == pytest.approx(s.step_length / s.period)
            assert abs(s.virtual_ankle_work) < 0.01 * s.input_work  # Eq. (31): ~0 per step
            assert abs(s.vpdw_error(model, 0.01)) < 3e-3 * s.input_work  # dE = M g tan(phi) dX_g
            assert s.input_work == pytest.approx(s.energy_end - s.energy_start, rel=1e-6)  # Eq. (3)


def test_strike_times_from_samples_match_the_simulator(uvpdw: SampledRun) -> None:
    strikes = find_strikes(uvpdw.model, uvpdw.samples)
    assert len(strikes) == len(uvpdw.strike_times) == 5
    for s, exact in zip(strikes, uvpdw.strike_times, strict=True):
        assert not s.exact
        assert s.time == pytest.approx(exact, abs=1e-7)
        assert uvpdw.samples.t[s.index - 1] < exact <= uvpdw.samples.t[s.index]


def test_sampled_work_and_impact_loss_equal_the_simulators_exact_ones() -> None:
    """Against TickSimulator's own integrals (same ticks): input work per step and each impact's loss."""
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    law = make_law("ctr", model, phi=0.02, mu=2.5)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    sim = TickSimulator(model, lc.fixed_point)
    rows = []
    cmd = law.torque(*sim.state)
    applied = sim.applied_torque(cmd)
    rows.append((0.0, *sim.state[:1], sim.state.theta_h, sim.state.dtheta1, sim.state.dtheta_h, *applied))
    losses, work, works = [], 0.0, []
    for k in range(1, 1600):
        applied = sim.applied_torque(cmd)
        res = sim.advance(0.002, cmd)
        for _t, imp in res.heel_strikes:
            losses.append(imp.energy_loss)
        st = sim.state
        # split the tick's work at the strike is not available: compare whole steps between strikes
        work += res.input_work
        if res.heel_strikes:
            works.append(work)
            work = 0.0
        rows.append((k * 0.002, st.theta1, st.theta_h, st.dtheta1, st.dtheta_h, *applied))
        cmd = law.torque(*st)
    samples = JointSamples.from_rows(rows)
    steps = analyze_steps(model, samples)
    assert len(steps) >= 2 and steps[0].partial and steps[0].step == 1
    for i, s in enumerate(steps):  # step i + 1 ends with heel strike i + 1
        assert s.step == i + 1 and s.partial == (i == 0)
        assert s.impact_loss == pytest.approx(losses[i], rel=1e-6)
        # work between strikes, up to the partial ticks at both ends (~2 ms of ~0.75 s)
        assert s.input_work == pytest.approx(works[i], rel=1e-2)
        assert s.input_energy >= s.input_work


def test_tracker_online_equals_offline_bit_for_bit(uvpdw: SampledRun) -> None:
    model = uvpdw.model
    s = uvpdw.samples
    for strikes in ([], uvpdw.strike_times):
        # without events a strike waits strike_wait samples: these end fewer than 500 after the last
        tracker = StepTracker(model) if strikes else StepTracker(model, strike_wait=3)
        online = []
        pending = list(strikes)
        for row in zip(s.t, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, s.u1, s.u2, strict=True):
            online += tracker.add_sample(*(float(v) for v in row))
            while pending and pending[0] <= row[0]:  # the simulator's event follows the tick's state
                tracker.add_heel_strike(pending.pop(0))
        offline = analyze_steps(model, s, strikes)
        assert [x.record() for x in online] == [x.record() for x in offline]
        assert [x.step for x in online] == [1, 2, 3, 4, 5]
        assert [x.partial for x in online] == [True, False, False, False, False]
        assert all(x.exact_times == bool(strikes) for x in online)


@pytest.mark.parametrize("late", [0, 50, 400])
def test_a_heel_strike_event_arriving_late_still_times_the_step_exactly(uvpdw: SampledRun, late: int) -> None:
    """The event leaves the simulator on its own topic: under load it reached the analysis node
    more than 50 samples after the strike's joint state (steps.STRIKE_WAIT). Up to the default
    wait, the online record stays exact and equal to the offline analysis of the same run."""
    model = uvpdw.model
    s = uvpdw.samples
    tracker = StepTracker(model)
    online = []
    due: list[tuple[int, float]] = []  # (sample index the event arrives after, strike time)
    pending = list(uvpdw.strike_times)
    for k, row in enumerate(zip(s.t, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, s.u1, s.u2, strict=True)):
        online += tracker.add_sample(*(float(v) for v in row))
        while pending and pending[0] <= row[0]:
            due.append((k + late, pending.pop(0)))
        while due and due[0][0] <= k:
            tracker.add_heel_strike(due.pop(0)[1])
    offline = analyze_steps(model, s, uvpdw.strike_times)
    # a step whose event arrives after the last sample is still waiting for it
    arrived = sum(1 for t in uvpdw.strike_times if int(np.searchsorted(s.t, t)) + late < len(s.t))
    assert len(online) == arrived >= 3
    assert all(x.exact_times for x in online)
    assert [x.record() for x in online] == [x.record() for x in offline[: len(online)]]


def test_running_quantities_match_the_tracker(uvpdw: SampledRun) -> None:
    model = uvpdw.model
    s = uvpdw.samples
    run = running_quantities(model, s)
    tracker = StepTracker(model)
    for k, row in enumerate(zip(s.t, s.theta1, s.theta_h, s.dtheta1, s.dtheta_h, s.u1, s.u2, strict=True)):
        tracker.add_sample(*(float(v) for v in row))
        x_off, hip, restored, virtual = tracker.running(float(s.theta1[k]))
        assert (x_off, hip, restored, virtual) == (
            run.x_offset[k],
            run.hip_work[k],
            run.energy_restored[k],
            run.virtual_ankle_work[k],
        )
    # the reconstructed stance frame = the simulator's world CoM x
    x_world = run.x_offset + vg.com_position(model, s.theta1, s.theta2)[0]
    np.testing.assert_allclose(x_world, uvpdw.com_x, atol=1e-6)
    # Eq. (32): the restored energy equals E in UVPDW with semicircular feet (hip power only)
    np.testing.assert_allclose(run.energy_restored, run.energy, atol=2e-3)


def test_detect_strikes_and_event_parsing() -> None:
    t1 = np.array([0.1, 0.2, 0.3, -0.3, -0.2])
    th = np.array([0.1, 0.3, 0.6, -0.6, -0.3])
    assert detect_strikes(t1, th).tolist() == [3]
    assert detect_strikes(t1[:1], th[:1]).tolist() == []
    assert parse_heel_strike('{"time": 1.5, "step": 3}') == 1.5
    assert parse_heel_strike('{"stamp": {"sec": 2, "nanosec": 500000000}}') == 2.5
    assert parse_heel_strike('{"t": 0.25}') == 0.25
    assert parse_heel_strike("not json") is None
    assert parse_heel_strike('{"time": "x"}') is None


@pytest.mark.parametrize(
    ("payload", "step"),
    [
        ('{"time": 1.5, "step": 3}', 3),
        ('{"time": 1.5, "step": 9007199254740992}', 2**53),
        ('{"time": 1.5}', None),
        ('{"time": 1.5, "step": 0}', None),
        ('{"time": 1.5, "step": -2}', None),
        ('{"time": 1.5, "step": 3.0}', None),
        ('{"time": 1.5, "step": true}', None),
        ('{"time": 1.5, "step": "3"}', None),
        ('{"time": 1.5, "step": 9007199254740993}', None),
        ('{"time": 1.5, "step": 1' + "0" * 400 + "}", None),
        ("[3]", None),
        ("3", None),
        ("not json", None),
    ],
)
def test_the_simulators_step_number_is_taken_only_when_it_is_one(payload: str, step: int | None) -> None:
    # heel_strike payloads are untrusted (anyone may publish, a bag may hold anything)
    assert parse_heel_strike_step(payload) == step


def test_records_have_the_analyze_fields_and_json_nulls() -> None:
    run = _run(Feet.FLAT, "ctr", 1.7, phi=0.02, mu=8.0)
    steps = run.steps()
    assert [s.step for s in steps] == [1, 2] and steps[0].partial and not steps[1].partial
    rec = steps[1].record()
    assert set(STEP_FIELDS) <= set(rec)
    json.dumps(rec, allow_nan=False)
    assert rec["specific_resistance"] > math.tan(0.02)  # CTR spends negative power too (Eq. 27)
