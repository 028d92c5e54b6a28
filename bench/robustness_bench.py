"""Robustness benchmark (issue 11): `walker robustness` and `walker basin`, whole processes.

* `walker robustness` for the default gait (UVPDW, semicircular feet R = 0.5 m, phi = 0.01):
  median of 3 runs, without --out (the indicators), and one run with --out (plus the two PNGs,
  whose push-vs-phase curve is 20 more bisections).
* `walker basin` over dtheta1 x dtheta2 around the default gait's fixed point (0.6..1.8 x
  0.0..1.6 rad/s, 40 steps, tol 1e-3, 2 workers). A 100 x 100 basin takes minutes with the
  pure-Python engine, so by default a 25 x 25 grid of the same region is measured and the
  100 x 100 time EXTRAPOLATED (x 16 cells, same mix of outcomes); `--full` runs the 100 x 100.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
WALKER = [sys.executable, "-m", "walker_analysis.cli"]


def timed(args: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    res = subprocess.run([*WALKER, *args], capture_output=True, text=True, check=True, env=ENV)
    return time.perf_counter() - t0, res.stdout


def main() -> None:
    full = "--full" in sys.argv[1:]
    walls = []
    for _ in range(3):
        wall, out = timed(["robustness", "--json"])
        walls.append(wall)
    r = json.loads(out)
    print(
        f"walker robustness (default gait, --after 20): whole process median {statistics.median(walls):.2f} s"
        " "
        f"(min {min(walls):.2f}, max {max(walls):.2f}); max push forward {r['max_push_forward']:.4f} N s, "
        f"backward {r['max_push_backward']:.4f} N s, step down {r['max_step_down']:.4f} m, "
        f"up {r['max_step_up']:.4f} m, GSN {r['gait_sensitivity_norm']:.3f} /m, "
        f"recovery {r['recovery_steps']}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        wall, _ = timed(["robustness", "--json", "--out", tmp])
        print(f"walker robustness --out (with recovery.png and push_phase.png): {wall:.2f} s")
        n = 100 if full else 25
        wall, out = timed(
            ["basin", "--x", f"dtheta1:0.6:1.8:{n}", "--y", f"dtheta2:0.0:1.6:{n}", "--workers", "2",
             "--json", "--no-progress", "--out", tmp]
        )  # fmt: skip
        s = json.loads(out)
        rate = s["heel_strikes"] / s["wall_time"]
        print(
            f"walker basin {n} x {n} (2 workers): whole process {wall:.1f} s, cells {s['wall_time']:.1f} s; "
            f"{s['converged']} converged, {s['fell']} fell, {s['undecided']} undecided; "
            f"{s['heel_strikes']} heel strikes, {rate:.0f} per s"
        )
        if not full:
            print(
                f"walker basin 100 x 100: EXTRAPOLATED from {n} x {n} (x {10_000 // (n * n)} cells): "
                f"about {wall + (s['wall_time']) * (10_000 / (n * n) - 1):.0f} s"
            )


if __name__ == "__main__":
    main()
