"""Robustness benchmark (issue 11): `walker robustness` and `walker basin`, whole processes.

* `walker robustness` for the default gait (UVPDW, semicircular feet R = 0.5 m, phi = 0.01):
  median of 3 runs, without --out (the indicators), and one run with --out (plus the two PNGs,
  whose push-vs-phase curve is 20 more bisections).
* `walker basin` 100 x 100 over dtheta1 x dtheta2 around the default gait's fixed point
  (0.6..1.8 x 0.0..1.6 rad/s, 40 steps, tol 1e-3, 2 workers). (With the pure-Python engine this
  took minutes and a 25 x 25 grid was extrapolated, matplotlib's import included x16; the compiled
  engine walks the whole map in seconds, so it is measured.)
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
WALKER = [sys.executable, "-m", "walker_analysis.cli"]


CPU: list[float] = []  # CPU seconds (user + sys) of each timed child, the figure to read on a loaded machine


def timed(args: list[str]) -> tuple[float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([*WALKER, *args], capture_output=True, text=True, check=True, env=ENV)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return wall, res.stdout


def main() -> None:
    walls = []
    for _ in range(3):
        wall, out = timed(["robustness", "--json"])
        walls.append(wall)
    r = json.loads(out)
    print(
        f"walker robustness (default gait, --after 20): whole process median {statistics.median(walls):.2f} s"
        " "
        f"(min {min(walls):.2f}, max {max(walls):.2f}; CPU median {statistics.median(CPU):.2f} s); "
        f"max push forward {r['max_push_forward']:.4f} N s, "
        f"backward {r['max_push_backward']:.4f} N s, step down {r['max_step_down']:.4f} m, "
        f"up {r['max_step_up']:.4f} m, GSN {r['gait_sensitivity_norm']:.3f} /m, "
        f"recovery {r['recovery_steps']}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        wall, _ = timed(["robustness", "--json", "--out", tmp])
        print(
            f"walker robustness --out (with recovery.png and push_phase.png): {wall:.2f} s "
            f"(CPU {CPU[-1]:.2f} s)"
        )
        n = 100
        wall, out = timed(
            ["basin", "--x", f"dtheta1:0.6:1.8:{n}", "--y", f"dtheta2:0.0:1.6:{n}", "--workers", "2",
             "--json", "--no-progress", "--out", tmp]
        )  # fmt: skip
        s = json.loads(out)
        rate = s["heel_strikes"] / s["wall_time"]
        print(
            f"walker basin {n} x {n} (2 workers): whole process {wall:.1f} s (CPU {CPU[-1]:.1f} s), "
            f"limit cycle and cells {s['wall_time']:.1f} s; "
            f"{s['converged']} converged, {s['fell']} fell, {s['undecided']} undecided; "
            f"{s['heel_strikes']} heel strikes, {rate:.0f} per s"
        )


if __name__ == "__main__":
    main()
