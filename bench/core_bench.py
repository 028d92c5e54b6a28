"""Core physics benchmark (issue 2): cost of one simulated step of the passive compass gait.

Passive gait on a 0.0525 rad slope (Drake's CompassGait default), heel-strike times located to
better than 1e-9 s (DOP853 at rtol = atol = 1e-11, Newton on the guard). Reports
* the whole-process wall time of `walker simulate --steps 300` (median of 7 runs), the figure to
  compare with Drake's C++ CompassGait simulator (~0.7 s for 300 steps at RK3, accuracy 1e-6);
* the in-process cost per heel strike (median of 7 runs of 300 steps);
* the heel-strike time error against a run at rtol = atol = 1e-13.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

from walker_control.laws import make_law
from walker_sim.hybrid import simulate
from walker_sim.integrator import Tolerances
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

FIXED_POINT = (-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525))
    law = make_law("passive", model)
    start = WalkerState(*FIXED_POINT)
    per_step = []
    for _ in range(7):
        t0 = time.perf_counter()
        recs, fail = simulate(model, law.torque_flagged, start, 300)
        per_step.append((time.perf_counter() - t0) / len(recs))
        assert fail is None
    ref, _ = simulate(model, law.torque_flagged, start, 300, tolerances=Tolerances(rtol=1e-13, atol=1e-13))
    t_err = max(abs((a.t_start + a.period) - (b.t_start + b.period)) for a, b in zip(recs, ref, strict=True))

    cmd = [sys.executable, "-m", "walker_analysis.cli", "simulate", "--steps", "300", "--feet", "flat"]
    cmd += ["--controller", "passive", "--slope", "0.0525", "--initial", *map(str, FIXED_POINT), "--json"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    walls = []
    for _ in range(7):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, check=True, env=env)
        walls.append(time.perf_counter() - t0)
    print(
        f"passive gait, slope 0.0525 rad, 300 steps: whole process median {statistics.median(walls):.3f} s "
        f"(min {min(walls):.3f}, max {max(walls):.3f}); Drake CompassGait C++ ~0.7 s"
    )
    print(f"in-process: median {1e3 * statistics.median(per_step):.3f} ms per heel strike")
    print(f"heel-strike time error vs rtol=atol=1e-13 over 300 steps: max {t_err:.2e} s (target < 1e-9 s)")


if __name__ == "__main__":
    main()
