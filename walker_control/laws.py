"""The paper's torque laws (Eq. 8, 12, 23): :mod:`walker_sim.laws`, re-exported for the control layer.

The laws live in walker_sim, the bottom layer, because the simulator starts on a law's limit cycle
(walker_sim.limit_cycle); the controller nodes and the analysis tools import them from here.
"""

from __future__ import annotations

from walker_sim.laws import (
    DEFAULT_TORQUE_LIMIT,
    LAWS,
    ControlLaw,
    CTRLaw,
    PassiveLaw,
    UniformVirtualGravityLaw,
    UVPDWLaw,
    check_gain,
    feet_support,
    make_law,
)

__all__ = [
    "DEFAULT_TORQUE_LIMIT",
    "LAWS",
    "CTRLaw",
    "ControlLaw",
    "PassiveLaw",
    "UVPDWLaw",
    "UniformVirtualGravityLaw",
    "check_gain",
    "feet_support",
    "make_law",
]
