"""Sampled runs without ROS: the simulator node's tick loop, sampled as it publishes.

:func:`simulate_samples` runs :class:`walker_sim.hybrid.TickSimulator` (zero-order hold, the law
evaluated once per tick) with the sampling conventions of :mod:`walker_analysis.steps`, for the
figures, the tests and the benchmarks; :class:`SampledRun` is also what a bag loads into
(:func:`walker_analysis.run_bag.load_bag`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from walker_analysis.samples import JointSamples
from walker_analysis.steps import StepMetrics, analyze_steps
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState

Array = NDArray[np.float64]
TorqueFlagged = Any  # Callable[[float, float, float, float], tuple[float, float, bool]]


@dataclass
class SampledRun:
    """Joint-state samples of one run plus what the simulator reports beside them."""

    params: WalkerParameters
    samples: JointSamples
    strike_times: list[float] = field(default_factory=list)
    com_t: Array = field(default_factory=lambda: np.zeros(0))  # com_pose stamps [s]
    com_x: Array = field(default_factory=lambda: np.zeros(0))  # world CoM x [m]
    com_z: Array = field(default_factory=lambda: np.zeros(0))  # CoM height [m]
    label: str = ""
    controller: dict[str, Any] = field(default_factory=dict)
    reset_times: list[float] = field(default_factory=list)  # the simulator's reset events [s]
    # (heel-strike time [s], label) of the disturbed steps, from their heel_strike events (issue 11)
    disturbances: list[tuple[float, str]] = field(default_factory=list)
    # heel-strike time [s] -> the simulator's number of it (its heel_strike event's "step")
    strike_steps: dict[float, int] = field(default_factory=dict)
    # the runs recorded after this one, of a simulator restarted without a reset (time from 0 again)
    later_runs: list[SampledRun] = field(default_factory=list)
    log_start_ns: int | None = None  # in a bag: the log time of the run's first joint state

    @property
    def model(self) -> WalkerModel:
        return WalkerModel(self.params)

    def runs(self) -> list[SampledRun]:
        """This run and the later ones."""
        return [self, *self.later_runs]

    def own_steps(self) -> list[StepMetrics]:
        """The steps of this run alone."""
        return analyze_steps(self.model, self.samples, self.strike_times, self.reset_times, self.strike_steps)

    def steps(self) -> list[StepMetrics]:
        """The steps of this run, then of each later run (numbered afresh), as the analysis node
        gives them live (StepTracker starts afresh where the time goes back)."""
        return [s for run in self.runs() for s in run.own_steps()]


def simulate_samples(
    model: WalkerModel,
    torque_flagged: TorqueFlagged,
    start: WalkerState,
    duration: float,
    rate: float = 500.0,
    label: str = "",
) -> SampledRun:
    """Sample a run the way the simulator node does: one tick per 1/rate s, the law's command held.

    Sample k carries the state at t_k and the torques applied over (t_{k-1}, t_k] (sample 0: the
    torques about to be applied; the simulator publishes zero there), as the simulator publishes
    them (docs/topics.md, joint_states): on virtual-flat feet u1 is the virtual ankle torque at
    the sample's own state (Eq. 30).
    Heel-strike times are the exact ones located in the ticks.
    """
    from walker_sim.hybrid import TickSimulator

    if not (rate > 0.0 and duration >= 0.0):
        raise ValueError("rate must be > 0 and duration >= 0")
    dt = 1.0 / rate
    n_ticks = round(duration * rate)
    sim = TickSimulator(model, start)
    out = np.zeros((n_ticks + 1, 7))
    com = np.zeros((n_ticks + 1, 2))
    strikes: list[float] = []

    def record(k: int, state: WalkerState, u: tuple[float, float], t: float, x_offset: float) -> None:
        out[k] = (t, state.theta1, state.theta_h, state.dtheta1, state.dtheta_h, u[0], u[1])
        x, z = model.com_position(state.theta1, state.theta2)
        com[k] = (x + x_offset, z)

    cmd = torque_flagged(*sim.state)[:2]
    record(0, sim.state, sim.applied_torque(cmd), 0.0, 0.0)
    for k in range(1, n_ticks + 1):
        res = sim.advance(dt, cmd)
        strikes.extend(t for t, _ in res.heel_strikes)
        t_k = k * dt  # the simulator's stamps: tick count / rate, no accumulated rounding
        sim.time = t_k
        # the held command as applied (u1 = 0 without an ankle), the virtual ankle's at this state
        record(k, sim.state, sim.applied_torque(cmd), t_k, sim.x_offset)
        cmd = torque_flagged(*sim.state)[:2]
    samples = JointSamples(*(np.ascontiguousarray(out[:, i]) for i in range(7)))
    return SampledRun(
        model.params, samples, strikes, out[:, 0].copy(), com[:, 0].copy(), com[:, 1].copy(), label
    )
