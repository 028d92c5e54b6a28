"""The hybrid system as kernels: one walking step, N steps, and the simulator's fixed tick.

step(): from just after a heel strike to just after the next, under the law p[LAW], failing
exactly as walker_sim.hybrid documents (torque limit, fall, stance leg backwards, no heel strike
within max_step_time, no lift-off of the trailing foot). tick(): a fixed tick under the held
torques p[U1], p[U2], heel strikes inside it located, reset and continued.
"""

from __future__ import annotations

import math

import numpy as np

from walker_sim.engine.dop853 import (
    EVENT,
    EVENT_ARMED,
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
from walker_sim.engine.layout import (
    MAX_STEP_TIME,
    NO_HEEL_STRIKE,
    NO_LIFT_OFF,
    OK,
    SINGULAR_IMPACT,
    TRAJECTORY_FULL,
    UNDERFLOW,
    Array,
    kernel,
)

H_FIRST = 1e-3  # the first trial step of a fresh integration [s]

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
STEP_SIZE = 20

# tick() out[]
T_Y = 0  # (4)
T_X_OFFSET = 4
T_STEPS = 5
T_H = 6
T_WORK = 7  # (3): int |p|, int p, int p_virtual over the tick
T_ERROR_T = 10  # where it failed (UNDERFLOW / non-finite)
T_ERROR_Y = 11  # (4)
TICK_SIZE = 15
NON_FINITE = 100  # tick(): the state became non-finite
TOO_MANY_STRIKES = 101


@kernel
def step(p: Array, start: Array, t_start: float, x_offset: float, traj: Array, out: Array) -> tuple[int, int]:
    """One step from the post-impact ``start``; fills out[] (STEP_SIZE), returns (code, points in traj)."""
    res = np.empty(RES_SIZE)
    if traj.shape[0] > 0:
        traj[0, 0] = t_start
        for i in range(4):
            traj[0, 1 + i] = start[i]
    status, n_traj = integrate(
        p, t_start, start, t_start + p[MAX_STEP_TIME], H_FIRST, EVENT_ARMED, True, True, traj, res
    )
    if status == TRAJECTORY_FULL:
        return TRAJECTORY_FULL, 0
    out[S_TIME] = res[RES_T]
    for i in range(4):
        out[S_END + i] = res[RES_Y + i]
    out[S_SATURATED] = res[RES_SATURATED]
    if status == UNDERFLOW:
        return UNDERFLOW, n_traj
    if status == STOPPED:
        return int(res[RES_KIND]), n_traj
    if status != EVENT:
        return NO_HEEL_STRIKE, n_traj
    e0, e1, e2, e3 = res[RES_Y], res[RES_Y + 1], res[RES_Y + 2], res[RES_Y + 3]
    imp = np.empty(IMPACT_SIZE)
    if not heel_strike(p, e0, e1, e2, e3, imp):
        return SINGULAR_IMPACT, n_traj
    if imp[8] == 0.0:
        return NO_LIFT_OFF, n_traj
    x_g0 = com_position(p, start[0], start[1])[0] + x_offset
    x_g1 = com_position(p, e0, e1)[0] + x_offset
    out[S_PERIOD] = res[RES_T] - t_start
    for i in range(4):
        out[S_NEXT + i] = imp[i]
    out[S_ADVANCE] = imp[4]
    out[S_IMPULSE] = imp[5]
    out[S_IMPULSE + 1] = imp[6]
    out[S_LOSS] = imp[7]
    out[S_LIFTS] = imp[8]
    out[S_INPUT_ENERGY] = res[RES_QUAD]
    out[S_INPUT_WORK] = res[RES_QUAD + 1]
    out[S_VIRTUAL_WORK] = res[RES_QUAD + 2]
    out[S_STEP_LENGTH] = x_g1 - x_g0
    return OK, n_traj


@kernel
def walk(p: Array, start: Array, n_steps: int, records: Array, failure: Array) -> tuple[int, int]:
    """Up to n_steps steps from ``start`` at t = 0, x_offset = 0 (records: n_steps x STEP_SIZE).

    Returns (steps completed, the code of the step that failed or OK); that step's out[] is in
    ``failure``."""
    no_traj = np.empty((0, 5))
    state = start.copy()
    t, x_offset = 0.0, 0.0
    for n in range(n_steps):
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
    steps: int,
    h_guess: float,
    strikes: Array,
    out: Array,
) -> tuple[int, int]:
    """Advance by dt under the held torques; locate, reset and continue at heel strikes.

    strikes[] rows: time, then the impact (IMPACT_SIZE). Returns (code, strikes); out[] (TICK_SIZE)
    holds the new state, x_offset, steps, the next trial step and the tick's work; on an error
    (UNDERFLOW, NON_FINITE, SINGULAR_IMPACT, TOO_MANY_STRIKES) the caller keeps its state."""
    res = np.empty(RES_SIZE)
    imp = np.empty(IMPACT_SIZE)
    no_traj = np.empty((0, 5))
    t, t_end = time, time + dt
    y = state.copy()
    n_strikes = 0
    w0 = w1 = w2 = 0.0
    out[T_H] = h_guess
    while True:
        status, _ = integrate(p, t, y, t_end, out[T_H], EVENT_ARMED, True, False, no_traj, res)
        if status == UNDERFLOW:
            out[T_ERROR_T] = res[RES_T]
            for i in range(4):
                out[T_ERROR_Y + i] = res[RES_Y + i]
            return UNDERFLOW, n_strikes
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
        if not heel_strike(p, res[RES_Y], res[RES_Y + 1], res[RES_Y + 2], res[RES_Y + 3], imp):
            return SINGULAR_IMPACT, n_strikes
        if n_strikes >= strikes.shape[0]:
            return TOO_MANY_STRIKES, n_strikes
        strikes[n_strikes, 0] = res[RES_T]
        for c in range(IMPACT_SIZE):
            strikes[n_strikes, 1 + c] = imp[c]
        n_strikes += 1
        x_offset += imp[4]
        steps += 1
        t = res[RES_T]
        for i in range(4):
            y[i] = imp[i]
        if t_end - t <= 1e-12:
            break
    for i in range(4):
        out[T_Y + i] = y[i]
    out[T_X_OFFSET] = x_offset
    out[T_STEPS] = steps
    out[T_WORK] = w0
    out[T_WORK + 1] = w1
    out[T_WORK + 2] = w2
    return OK, n_strikes
