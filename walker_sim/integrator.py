"""Adaptive DOP853 integration of the stance phase with exact event location: the Python face
of the compiled integrator (walker_sim.engine.dop853, which documents the method).

DOP853 because the stance dynamics are smooth: an 8th-order method takes a few dozen steps per
walking step at tolerances of 1e-11. The input powers ride along as quadrature channels; |p|
(Eq. 25) is split at the powers' zeros. The heel-strike guard is located by re-taking one step
of length tau and solving guard(step(tau)) = 0 by safeguarded Newton (better than 1e-9 s).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from walker_sim.engine import dop853 as _k
from walker_sim.engine.layout import ATOL, MAX_STEP, RTOL, TOO_MANY_STEPS, TRAJECTORY_FULL, UNDERFLOW
from walker_sim.integration_errors import integration_error

State4 = tuple[float, float, float, float]
# (theta', theta'', p_ankle, p_hip, p_virtual): the state derivative plus three signed powers.
Deriv = tuple[float, float, float, float, float, float, float]
# IntegrationResult.quad: (int |p_ankle| + |p_hip| (Eq. 25), int p_ankle + p_hip (Eq. 3), int p_virtual).
Quad = tuple[float, float, float]

EVENTS = {"armed": _k.EVENT_ARMED, "unarmed": _k.EVENT_UNARMED, None: _k.EVENT_NONE}


@dataclass(frozen=True)
class Tolerances:
    """Mixed absolute/relative local error tolerance per step."""

    rtol: float = 1e-11
    atol: float = 1e-11
    max_step: float = 0.05

    def apply(self, p: NDArray[np.float64]) -> None:
        """Write these tolerances into an engine parameter array."""
        p[RTOL] = self.rtol
        p[ATOL] = self.atol
        p[MAX_STEP] = self.max_step


@dataclass
class IntegrationResult:
    """Where an integration stopped: at t_end, or at an event (then ``event`` is True)."""

    t: float
    y: State4
    event: bool
    steps: int  # accepted steps
    quad: Quad  # the three power channels integrated from t0 to t
    h_next: float = 1e-3  # the trial step the next integration should start with
    rejected: int = 0  # trial steps the error control rejected
    trajectory: list[tuple[float, State4]] = field(default_factory=list)


def integrate(
    p: NDArray[np.float64],
    t0: float,
    y: State4,
    t_end: float,
    event: str | None = "armed",
    use_rate: bool = True,
    h_guess: float = 0.0,
    trajectory: bool = False,
) -> IntegrationResult:
    """Integrate the stance dynamics of the engine array ``p`` (its law and tolerances) from
    (t0, y) to t_end, stopping exactly at the first upward crossing of theta1 + theta2 = 0
    (``event``: "armed" once theta1 > 0, "unarmed", or None). With ``trajectory`` the accepted
    points (from the start) are returned too. ``h_guess`` is the first trial step; 0 (the default)
    lets the integrator choose it (Hairer's initial-step estimate). Raises IntegrationError (a
    FloatingPointError) on step-size underflow, or after more steps (accepted and rejected) than
    walker_sim.integration_errors.attempt_cap(p)."""
    if event not in EVENTS:
        raise ValueError(f"event={event!r}: expected one of 'armed', 'unarmed', None")
    y0 = np.array([float(v) for v in y])
    res = np.empty(_k.RES_SIZE)
    cap = 256 if trajectory else 0
    while True:
        traj = np.empty((cap, 5))
        if trajectory:
            traj[0] = (float(t0), *y0)
        status, n = _k.integrate(
            p,
            float(t0),
            y0,
            float(t_end),
            float(h_guess),
            EVENTS[event],
            use_rate,
            False,
            traj,
            1 if trajectory else 0,
            res,
        )
        if status != TRAJECTORY_FULL:
            break
        cap *= 4
    r = res.tolist()
    if status in (UNDERFLOW, TOO_MANY_STEPS):
        raise integration_error(status, p, r[0], r[1:5])
    rows = traj[:n].tolist()
    return IntegrationResult(
        t=r[_k.RES_T],
        y=(r[1], r[2], r[3], r[4]),
        event=status == _k.EVENT,
        steps=int(r[_k.RES_STEPS]),
        quad=(r[5], r[6], r[7]),
        h_next=r[_k.RES_H],
        rejected=int(r[_k.RES_REJECTED]),
        trajectory=[(row[0], (row[1], row[2], row[3], row[4])) for row in rows],
    )
