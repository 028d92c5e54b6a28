"""The hybrid system as kernels: one walking step, N steps, and the simulator's fixed tick.

step(): from just after a heel strike to just after the next, under the law p[LAW], failing
exactly as walker_sim.hybrid documents (torque limit, fall, stance leg backwards, no heel strike
within max_step_time, no lift-off of the trailing foot). A step whose integration stalls (a law
switching between +limit and -limit at theta_H' = 0, Eq. 23's singularity: a sliding mode that no
adaptive step can follow) is run again with the law sampled every p[STALL_TICK] s and held in
between, as the simulator node's zero-order hold runs it, when p[STALL_TICK] > 0.
tick(): a fixed tick under the held torques p[U1], p[U2], heel strikes inside it located, reset
and continued.
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim.engine.dop853 import (
    EVENT,
    EVENT_ARMED,
    EVENT_MIDSTANCE,
    EVENT_STEP_DOWN,
    EVENT_STEP_UP,
    RES_ACCEPTED,
    RES_H,
    RES_KIND,
    RES_QUAD,
    RES_SATURATED,
    RES_SIZE,
    RES_T,
    RES_Y,
    STOPPED,
    integrate,
)
from walker_sim.engine.dynamics import com_position
from walker_sim.engine.impact import IMPACT_SIZE, heel_strike
from walker_sim.engine.laws import law_torque
from walker_sim.engine.layout import (
    FAIL_ON_NO_LIFT_OFF,
    GROUND_STEP,
    LAW,
    LAW_HELD,
    MAX_STEP_TIME,
    NO_HEEL_STRIKE,
    NO_LIFT_OFF,
    OK,
    PUSH_AT,
    PUSH_ON,
    PUSH_PX,
    PUSH_PZ,
    SINGULAR_IMPACT,
    STALL_TICK,
    STALLED,
    TOO_MANY_STEPS,
    TRAJECTORY_FULL,
    U1,
    U2,
    UNDERFLOW,
    Array,
    kernel,
)
from walker_sim.engine.pushes import push_velocity_change

H_FIRST = 0.0  # a fresh integration: its first trial step from Hairer's estimate (rk_step)

# step() out[]: the StepRecord's numbers; on a failure, its time and state
S_PERIOD = 0
S_END = 1  # theta(T-) (4), or the state where it failed
S_NEXT = 5  # theta(T+) (4)
S_ADVANCE = 9  # the stance frame's advance at the heel strike [m]
S_IMPULSE = 10  # (2)
S_LOSS = 12
S_LIFTS = 13
S_INPUT_ENERGY = 14
S_INPUT_WORK = 15
S_VIRTUAL_WORK = 16
S_SATURATED = 17
S_STEP_LENGTH = 18
S_TIME = 19  # absolute time of the heel strike or of the failure
S_PUSHED = 20  # 1 if the push acted
S_PUSH_TIME = 21
S_PUSH_BEFORE = 22  # (4)
S_PUSH_AFTER = 26  # (4)
S_SAMPLED = 30  # 1 if the step was run sampled after its integration stalled
STEP_SIZE = 31

# tick() out[]
T_Y = 0  # (4)
T_X_OFFSET = 4
T_STEPS = 5
T_H = 6
T_WORK = 7  # (3): int |p|, int p, int p_virtual over the tick
T_ERROR_T = 10  # where it failed (UNDERFLOW, TOO_MANY_STEPS / non-finite)
T_ERROR_Y = 11  # (4)
T_Z_OFFSET = 15
T_LEVEL_PASSED = 16  # a step down's first stage is behind
TICK_SIZE = 17
NON_FINITE = 100  # tick(): the state became non-finite
TOO_MANY_STRIKES = 101
NEED_HEIGHTS = 102  # tick(): more heel strikes than ground-step heights given


@kernel
def segment_event(h: float, level_passed: bool) -> tuple[int, bool]:
    """The heel-strike event for the ground step h ahead: (mode, final). A step down is found in two
    stages: the level strike point (not final), then the sole at -h (walker_sim.disturbances)."""
    if h == 0.0:
        return EVENT_ARMED, True
    if h > 0.0 and not level_passed:
        return EVENT_ARMED, False
    return (EVENT_STEP_DOWN if h > 0.0 else EVENT_STEP_UP), True


@kernel
def step(p: Array, start: Array, t_start: float, x_offset: float, traj: Array, out: Array) -> tuple[int, int]:
    """One step from the post-impact ``start``, with the push (p[PUSH_*]) and the ground step
    (p[GROUND_STEP]) of walker_sim.disturbances; fills out[] (STEP_SIZE), returns (code, points
    in traj)."""
    res = np.empty(RES_SIZE)
    h = p[GROUND_STEP]
    at = p[PUSH_AT]
    at_midstance = math.isnan(at)
    t_limit = t_start + p[MAX_STEP_TIME]
    dt = p[STALL_TICK]
    q = p  # what integrate() runs: p, or its copy with the sampled law's held torques
    sampled = False
    k_tick = 0
    t_tick = t_start
    while True:  # at most twice: continuous, then sampled if the continuous run stalled
        n_traj = 0
        if traj.shape[0] > 0:
            traj[0, 0] = t_start
            for i in range(4):
                traj[0, 1 + i] = start[i]
            n_traj = 1
        pending = p[PUSH_ON] != 0.0
        t = t_start
        y = start.copy()
        q0 = q1 = q2 = 0.0
        level_passed = False
        saturated = False
        h_guess = H_FIRST
        out[S_PUSHED] = 0.0
        out[S_SAMPLED] = 1.0 if sampled else 0.0
        res[RES_ACCEPTED] = 0.0
        restart = False
        while True:
            if pending and at_midstance:  # run to midstance, where the push acts
                mode, final = EVENT_MIDSTANCE, False
                t_stop = t_limit
            else:
                mode, final = segment_event(h, level_passed)
                t_stop = t_limit if not pending or at_midstance else min(t_limit, t_start + at)
            if sampled:
                if t >= t_tick:  # a sample instant: the law once, its torques held until the next
                    u1, u2, sat = law_torque(p, y[0], y[1], y[2], y[3])
                    q[U1] = u1
                    q[U2] = u2
                    saturated = saturated or sat
                    k_tick += 1
                    t_tick = t + dt  # as the simulator's tick: from its time to time + dt
                t_stop = min(t_stop, t_tick)
                res[RES_ACCEPTED] = 0.0  # a tick is a few integration steps, never a stall
            # literal flags: numba compiles integrate specialized on them for this, the hot caller
            # (basins, sweeps, simulate); the other callers share one non-literal copy (tick)
            status, n_traj = integrate(q, t, y, t_stop, h_guess, mode, True, True, traj, n_traj, res)
            if status == TRAJECTORY_FULL:
                return TRAJECTORY_FULL, 0
            out[S_TIME] = res[RES_T]
            for i in range(4):
                out[S_END + i] = res[RES_Y + i]
            if status in (UNDERFLOW, TOO_MANY_STEPS):
                return status, n_traj
            h_guess = res[RES_H]
            saturated = saturated or res[RES_SATURATED] != 0.0
            out[S_SATURATED] = 1.0 if saturated else 0.0
            q0 += res[RES_QUAD]
            q1 += res[RES_QUAD + 1]
            q2 += res[RES_QUAD + 2]
            if status == STOPPED:
                kind = int(res[RES_KIND])
                if kind == STALLED and dt > 0.0 and not sampled:
                    restart = True
                    break
                return kind, n_traj
            t = res[RES_T]
            for i in range(4):
                y[i] = res[RES_Y + i]
            is_event = status == EVENT
            # the push time reached (in a sampled run, t_stop may also be a sample instant)
            push_time = not is_event and t < t_limit and (not sampled or t >= t_start + at)
            if pending and (is_event if at_midstance else push_time):
                dd1, dd2 = push_velocity_change(p, y[0], y[1], p[PUSH_PX], p[PUSH_PZ])
                out[S_PUSHED] = 1.0
                out[S_PUSH_TIME] = t
                for i in range(4):
                    out[S_PUSH_BEFORE + i] = y[i]
                y[2] = y[2] + dd1
                y[3] = y[3] + dd2
                for i in range(4):
                    out[S_PUSH_AFTER + i] = y[i]
                pending = False
                if n_traj > 0:
                    if n_traj >= traj.shape[0]:
                        return TRAJECTORY_FULL, 0
                    traj[n_traj, 0] = t
                    for i in range(4):
                        traj[n_traj, 1 + i] = y[i]
                    n_traj += 1
                continue
            if not is_event:
                if sampled and t < t_limit:  # a sample instant; its time k dt, as the simulator's
                    if t >= t_tick:
                        t = t_start + k_tick * dt
                        t_tick = t
                    continue
                return NO_HEEL_STRIKE, n_traj
            if not final:
                level_passed = True
                continue
            break
        if not restart:
            break
        # The sliding mode: the same step again from its start, the law sampled and held.
        sampled = True
        q = p.copy()
        q[LAW] = LAW_HELD
        k_tick = 0
        t_tick = t_start
    imp = np.empty(IMPACT_SIZE)
    if not heel_strike(p, y[0], y[1], y[2], y[3], imp):
        return SINGULAR_IMPACT, n_traj
    if imp[8] == 0.0 and p[FAIL_ON_NO_LIFT_OFF] != 0.0:
        return NO_LIFT_OFF, n_traj
    x_g0 = com_position(p, start[0], start[1])[0] + x_offset
    x_g1 = com_position(p, y[0], y[1])[0] + x_offset
    out[S_PERIOD] = t - t_start
    for i in range(4):
        out[S_NEXT + i] = imp[i]
    out[S_ADVANCE] = imp[4]
    out[S_IMPULSE] = imp[5]
    out[S_IMPULSE + 1] = imp[6]
    out[S_LOSS] = imp[7]
    out[S_LIFTS] = imp[8]
    out[S_INPUT_ENERGY] = q0
    out[S_INPUT_WORK] = q1
    out[S_VIRTUAL_WORK] = q2
    out[S_STEP_LENGTH] = x_g1 - x_g0
    return OK, n_traj


@kernel
def walk(
    p: Array, start: Array, n_steps: int, pushes: Array, heights: Array, records: Array, failure: Array
) -> tuple[int, int]:
    """Up to n_steps steps from ``start`` at t = 0, x_offset = 0 (records: n_steps x STEP_SIZE).

    pushes[i] = (on, px, pz, at) acts during step i, heights[i] is the ground step at the heel
    strike ending step i (both arrays may be shorter: no disturbance beyond them). Returns
    (steps completed, the code of the step that failed or OK); that step's out[] is ``failure``."""
    no_traj = np.empty((0, 5))
    state = start.copy()
    t, x_offset = 0.0, 0.0
    for n in range(n_steps):
        if n < pushes.shape[0]:
            p[PUSH_ON], p[PUSH_PX], p[PUSH_PZ], p[PUSH_AT] = (
                pushes[n, 0],
                pushes[n, 1],
                pushes[n, 2],
                pushes[n, 3],
            )
        else:
            p[PUSH_ON] = 0.0
        p[GROUND_STEP] = heights[n] if n < heights.shape[0] else 0.0
        code, _ = step(p, state, t, x_offset, no_traj, failure)
        if code != OK:
            return n, code
        for c in range(STEP_SIZE):
            records[n, c] = failure[c]
        t += failure[S_PERIOD]
        x_offset += failure[S_ADVANCE]
        for i in range(4):
            state[i] = failure[S_NEXT + i]
    return n_steps, OK


@kernel
def tick(
    p: Array,
    state: Array,
    time: float,
    dt: float,
    x_offset: float,
    z_offset: float,
    steps: int,
    level_passed: bool,
    h_guess: float,
    heights: Array,
    strikes: Array,
    out: Array,
) -> tuple[int, int]:
    """Advance by dt under the held torques; locate, reset and continue at heel strikes.

    heights[i] is the ground step at the i-th heel strike of this tick. strikes[] rows: time, then
    the impact (IMPACT_SIZE). Returns (code, strikes); out[] (TICK_SIZE) holds the new state,
    offsets, steps, the next trial step and the tick's work; on an error (UNDERFLOW,
    TOO_MANY_STEPS, NON_FINITE, SINGULAR_IMPACT, TOO_MANY_STRIKES, NEED_HEIGHTS) the caller keeps
    its state."""
    res = np.empty(RES_SIZE)
    imp = np.empty(IMPACT_SIZE)
    no_traj = np.empty((0, 5))
    t, t_end = time, time + dt
    y = state.copy()
    n_strikes = 0
    w0 = w1 = w2 = 0.0
    out[T_H] = h_guess
    while True:
        if n_strikes >= heights.shape[0]:
            return NEED_HEIGHTS, n_strikes
        h = heights[n_strikes]
        p[GROUND_STEP] = h
        mode, final = segment_event(h, level_passed)
        # bool(), int(): non-literal, so this call shares the copy of integrate that the Python API
        # compiles (walker_sim.integrator) instead of compiling a third (about 35 s)
        use_rate, watching, n0 = bool(True), bool(False), int(0)  # noqa: UP018, RUF046
        status, _ = integrate(p, t, y, t_end, out[T_H], mode, use_rate, watching, no_traj, n0, res)
        if status in (UNDERFLOW, TOO_MANY_STEPS):
            out[T_ERROR_T] = res[RES_T]
            for i in range(4):
                out[T_ERROR_Y + i] = res[RES_Y + i]
            return status, n_strikes
        out[T_H] = res[RES_H]
        w0 += res[RES_QUAD]
        w1 += res[RES_QUAD + 1]
        w2 += res[RES_QUAD + 2]
        for i in range(4):
            if not math.isfinite(res[RES_Y + i]):
                out[T_ERROR_T] = res[RES_T]
                return NON_FINITE, n_strikes
        if status != EVENT:
            for i in range(4):
                y[i] = res[RES_Y + i]
            break
        if not final:  # a step down: past the level strike point, now down to -h
            level_passed = True
            t = res[RES_T]
            for i in range(4):
                y[i] = res[RES_Y + i]
            if t_end - t <= 1e-12:
                break
            continue
        if not heel_strike(p, res[RES_Y], res[RES_Y + 1], res[RES_Y + 2], res[RES_Y + 3], imp):
            return SINGULAR_IMPACT, n_strikes
        if n_strikes >= strikes.shape[0]:
            return TOO_MANY_STRIKES, n_strikes
        strikes[n_strikes, 0] = res[RES_T]
        for c in range(IMPACT_SIZE):
            strikes[n_strikes, 1 + c] = imp[c]
        n_strikes += 1
        x_offset += imp[4]
        z_offset -= h
        steps += 1
        level_passed = False
        t = res[RES_T]
        for i in range(4):
            y[i] = imp[i]
        if t_end - t <= 1e-12:
            break
    for i in range(4):
        out[T_Y + i] = y[i]
    out[T_X_OFFSET] = x_offset
    out[T_Z_OFFSET] = z_offset
    out[T_STEPS] = steps
    out[T_LEVEL_PASSED] = 1.0 if level_passed else 0.0
    out[T_WORK] = w0
    out[T_WORK + 1] = w1
    out[T_WORK + 2] = w2
    return OK, n_strikes
