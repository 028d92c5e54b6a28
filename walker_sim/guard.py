"""The heel-strike guard.

Heel strike is theta1 + theta2 = 0 with the swing foot ahead (theta1 > 0), for feet of any
radius: the swing foot's lowest point is (l - R)(cos theta1 - cos theta2) above the ground, which
vanishes at theta1 = +-theta2. theta1 = theta2 is the legs passing each other at midstance, where a
rigid compass gait's swing foot scuffs through the ground; as in Goswami's and Drake's compass
gait we ignore that scuffing (a real walker folds its knee or retracts the foot), which is why the
guard is armed only once the swing foot is ahead, and triggers only on the upward crossing.
"""

from __future__ import annotations

from walker_sim.integrator import Deriv, State4


def heel_strike_guard(y: State4) -> float:
    """theta1 + theta2: negative while the swing foot is above the ground ahead, zero at impact."""
    return y[0] + y[1]


def heel_strike_guard_rate(y: State4, dy: Deriv) -> float:
    """d/dt (theta1 + theta2), for Newton's method in the event location."""
    return dy[0] + dy[1]


def heel_strike_armed(y: State4) -> bool:
    """The swing foot is ahead of the stance foot (2 (l - R) sin theta1 > 0 at the guard)."""
    return y[0] > 0.0
