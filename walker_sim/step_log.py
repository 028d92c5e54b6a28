"""Per-step bookkeeping of a ticked run: what the simulator's heel_strike events report.

Pure (no rclpy). The energies are accumulated per tick (zero-order hold); a tick that contains a
heel strike is split between the two steps in proportion to time. Period and step length are
those of the CoM between consecutive heel strikes (Eq. 26); the specific resistance is
int |p| dt / (M g step length) (Eq. 24, 25).
"""

from __future__ import annotations

from typing import Any

from walker_sim.hybrid import TickResult
from walker_sim.impact import impact_pre_state
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState


class StepLog:
    """Accumulates a run's energies and turns each heel strike into one event dict."""

    def __init__(self, model: WalkerModel) -> None:
        self.model = model
        self.e_abs = self.e_net = self.e_virt = 0.0
        self.last_strike_t = 0.0
        self.last_strike_x = 0.0
        self.first_step = True
        self.pushes: list[dict[str, Any]] = []  # pushes during the current step (push events)

    def mark_push(self, event: dict[str, Any]) -> None:
        """A push acted during the current step: its event goes into the step's heel_strike event."""
        self.pushes.append(event)

    def restart(self, t: float, x_offset: float, state: WalkerState) -> None:
        """A new episode (start or reset) begins at time ``t`` in ``state``."""
        self.e_abs = self.e_net = self.e_virt = 0.0
        self.last_strike_t = t
        self.last_strike_x = x_offset + self.model.com_position(state.theta1, state.theta2)[0]
        self.first_step = True
        self.pushes = []

    def _add(self, res: TickResult, frac: float) -> None:
        self.e_abs += frac * res.input_energy
        self.e_net += frac * res.input_work
        self.e_virt += frac * res.virtual_ankle_work

    def tick(
        self, res: TickResult, t0: float, dt: float, x_before: float, step_index: int, extra: dict[str, Any]
    ) -> list[dict[str, Any]]:
        """Account the tick [t0, t0 + dt]; one heel_strike event per impact inside it.

        ``step_index`` is the simulator's step count after the tick; ``extra`` is merged into
        every event (episode, tick, controller).
        """
        if not res.heel_strikes:
            self._add(res, 1.0)
            return []
        events = []
        model = self.model
        x_off = x_before
        t_prev = t0
        first_index = step_index - len(res.heel_strikes) + 1
        for i, (t_strike, impact) in enumerate(res.heel_strikes):
            self._add(res, (t_strike - t_prev) / dt)
            pre = impact_pre_state(model, impact)
            com_x = x_off + model.com_position(pre.theta1, pre.theta2)[0]
            period = t_strike - self.last_strike_t
            length = com_x - self.last_strike_x
            events.append(
                {
                    "event": "heel_strike",
                    **extra,
                    "step": first_index + i,
                    "time": t_strike,
                    "pre": list(pre),
                    "post": list(impact.state),
                    "x_offset": x_off + impact.x_offset_advance,
                    "com_x": com_x,
                    "impact_loss": impact.energy_loss,
                    "impulse": list(impact.impulse),
                    "period": period,
                    "step_length": length,
                    "speed": length / period if period > 0 else None,
                    "input_energy": self.e_abs,
                    "input_work": self.e_net,
                    "virtual_ankle_work": self.e_virt,
                    "specific_resistance": self.e_abs / (model.M * model.g * length) if length > 0 else None,
                    "first_step": self.first_step,
                    # disturbances: the ground step at this heel strike, the pushes during the step
                    "ground_step": res.ground_steps[i] if i < len(res.ground_steps) else 0.0,
                    "pushes": self.pushes,
                }
            )
            self.pushes = []
            x_off += impact.x_offset_advance
            self.last_strike_t, self.last_strike_x = t_strike, com_x
            self.first_step = False
            self.e_abs = self.e_net = self.e_virt = 0.0
            t_prev = t_strike
        self._add(res, (t0 + dt - t_prev) / dt)
        return events
