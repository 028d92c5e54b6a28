"""The continuous state of the stance phase and its validation."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from walker_sim.errors import StateError


class WalkerState(NamedTuple):
    """theta = [theta1, theta2] from the ground normal, positive forward (the paper's Fig. 1 and 7).

    theta1 is the stance leg, theta2 the swing leg; theta_H = theta1 - theta2 is the hip angle.
    """

    theta1: float
    theta2: float
    dtheta1: float
    dtheta2: float

    @property
    def theta_h(self) -> float:
        return self.theta1 - self.theta2

    @property
    def dtheta_h(self) -> float:
        return self.dtheta1 - self.dtheta2

    @classmethod
    def from_sequence(cls, values: Sequence[float], name: str = "state") -> WalkerState:
        """Validate [theta1, theta2, dtheta1, dtheta2]: exactly four finite numbers."""
        if len(values) != 4:
            raise StateError(
                f"{name} has {len(values)} values: expected 4 [theta1, theta2, dtheta1, dtheta2] (rad, rad/s)"
            )
        out = []
        for label, v in zip(cls._fields, values, strict=True):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise StateError(f"{name}.{label}={v!r}: expected a finite number")
            out.append(float(v))
        if abs(out[0]) >= math.pi / 2 or abs(out[1]) >= math.pi / 2:
            raise StateError(f"{name}: |theta1|, |theta2| must be below pi/2 rad (legs above the ground)")
        return cls(*out)
