"""Build the engine's JIT cache: ``python -m walker_sim.engine.warm`` (run by ``make venv``, after
the ahead-of-time module of walker_sim.engine.aot; the JIT is the fallback when that module is
missing or stale, and runs the parallel batch kernel).

numba compiles each kernel on its first call and caches the machine code in
walker_sim/engine/__pycache__ (``cache=True``); later processes load it in milliseconds. This
module calls every entry point once with the argument types the wrappers use, so no user
command pays the compile: about 20 s after the ahead-of-time build, which compiled and cached the
kernels its exports call with the same (C-contiguous) types, 2-2.5 min of CPU without it (see the
README).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from walker_sim.engine.layout import Array

CACHE_DIR = Path(__file__).resolve().parent / "__pycache__"
# The entry points the Python API calls (their callees are compiled into them).
ENTRY_POINTS = (
    "walking.step",
    "walking.walk",
    "walking.tick",
    "batch.walk_batch",
    "batch.walk_batch_parallel",
    "dop853.integrate",
    "impact.heel_strike",
    "pushes.push_velocity_change",
    "laws.law_torque",
    "dynamics.stance_rhs",
    "vector.accelerations_v",
    "vector.kinetic_energy_v",
    "vector.com_position_v",
    "vector.com_jacobian_v",
)


def is_cached() -> bool:
    """The ahead-of-time module is current (walker_sim.engine.aot), or every entry point has a
    JIT cache index (a stale one is recompiled by numba on its own)."""
    from walker_sim import engine

    if engine.AOT is not None:
        return True
    return all(any(CACHE_DIR.glob(f"{name}-*.nbi")) for name in ENTRY_POINTS)


def note_if_cold(stream: TextIO | None = None) -> None:
    """One line on stderr when this run will compile the engine."""
    if not is_cached():
        print(
            "walker: compiling the simulation engine on first use (1-2 min of CPU, once; "
            "`make venv` does it ahead)",
            file=stream or sys.stderr,
        )


def prime() -> None:
    """Load the kernels a node calls per message before it starts serving (from the cache: about
    0.4 s of CPU once per process, numba's own start-up), so its first answer is not late."""
    import numpy as np

    from walker_sim.engine.laws import law_torque
    from walker_sim.hybrid import TickSimulator
    from walker_sim.model import WalkerModel
    from walker_sim.parameters import WalkerParameters
    from walker_sim.state import WalkerState

    model = WalkerModel(WalkerParameters())
    law_torque(model.engine_array, -0.3, 0.3, 1.1, 0.8)
    TickSimulator(model, WalkerState(-0.3, 0.3, 1.1, 0.8)).advance(1e-3, (0.0, 0.0))
    _vector_kernels(model.engine_array, np.array([0.1]))  # the analysis node's per-sample kernels


def _vector_kernels(p: Array, a: Array) -> None:
    """Call the element-wise kernels (walker_analysis.virtual_gravity wraps them) on samples a."""
    import numpy as np

    from walker_sim.engine import vector

    outs = [np.empty_like(a) for _ in range(4)]
    vector.accelerations_v(p, -a, 2 * a, a, a, 0 * a, a, outs[0], outs[1])
    vector.kinetic_energy_v(p, -a, a, a, a, outs[0])
    vector.com_position_v(p, -a, a, outs[0], outs[1])
    vector.com_jacobian_v(p, -a, a, *outs)


def warm() -> float:
    """Call every entry point once; the seconds it took."""
    t0 = time.monotonic()
    import numpy as np

    from walker_sim.batch import simulate_batch
    from walker_sim.disturbances import Push, apply_push
    from walker_sim.hybrid import TickSimulator, engine_params, simulate, simulate_step
    from walker_sim.impact import heel_strike_reset
    from walker_sim.integrator import integrate
    from walker_sim.laws import make_law
    from walker_sim.limit_cycle import find_limit_cycle
    from walker_sim.model import WalkerModel
    from walker_sim.parameters import WalkerParameters
    from walker_sim.state import WalkerState

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    cycle = find_limit_cycle(model, law.torque_flagged, guess=(-0.3, 1.12, 0.84))
    start = cycle.fixed_point or WalkerState(-0.3, 0.3, 1.12, 0.84)
    simulate(model, law.torque_flagged, start, 2)
    simulate_step(model, law.torque_flagged, start, trajectory=[], push=Push(1.0))
    sim = TickSimulator(model, start)
    sim.advance(0.002, (0.0, 0.1))
    p = engine_params(model, law.torque_flagged)
    for parallel in (False, True):
        simulate_batch(p, [tuple(start)], 1, (start.theta1, start.dtheta1, start.dtheta2), 1e-3, parallel)
    integrate(p, 0.0, (start.theta1, start.theta2, start.dtheta1, start.dtheta2), 0.01)
    heel_strike_reset(model, WalkerState(0.3, -0.3, 1.1, 0.8))
    apply_push(model, start, 1.0, 0.0)
    law.torque_flagged(*start)
    model.make_rhs(lambda *_: (0.0, 0.0))(*start)
    _vector_kernels(model.engine_array, np.array([start.theta1]))
    return time.monotonic() - t0


def main() -> int:
    from walker_sim.engine.layout import switch_to_jit

    switch_to_jit()  # the JIT's cache, also in a process that has the AOT module
    seconds = warm()
    print(f"walker_sim.engine: kernels compiled and cached in {seconds:.1f} s ({CACHE_DIR})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
