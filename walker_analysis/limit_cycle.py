"""Period-1 limit cycles and their stability: :mod:`walker_sim.limit_cycle`, re-exported.

The fixed-point search lives in walker_sim, the bottom layer, because the simulator node starts on
the limit cycle of its ``initial_gait`` (walker_sim.nodes.simulator_params); the analysis tools
import it from here.
"""

from __future__ import annotations

from walker_sim.limit_cycle import (
    RESIDUAL_TOLERANCE,
    LimitCycle,
    PoincareMap,
    Section,
    TorqueFlagged,
    Vector,
    find_limit_cycle,
    initial_guesses,
    to_section,
    to_state,
)

__all__ = [
    "RESIDUAL_TOLERANCE",
    "LimitCycle",
    "PoincareMap",
    "Section",
    "TorqueFlagged",
    "Vector",
    "find_limit_cycle",
    "initial_guesses",
    "to_section",
    "to_state",
]
