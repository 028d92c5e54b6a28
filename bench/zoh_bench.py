"""Lockstep is exact for the sampled-data system; how far is that from the continuous gait?

The simulator holds each command over its tick (zero-order hold) and evaluates the law once per
tick, so the ticked walker is a sampled-data system whose gait differs from the continuous
limit cycle of :func:`walker_analysis.limit_cycle.find_limit_cycle` (the law evaluated
continuously). This runs :class:`walker_sim.hybrid.TickSimulator` (via
:func:`walker_analysis.sampled_run.simulate_samples`, the node's tick loop) with the UVPDW law
(Fig. 8: semicircular feet R = 0.5, phi = 0.01) at several rates and compares the mean speed of
steps 6..25 (after the start-up transient; the heel strike's phase in the tick makes single steps
jitter) with the continuous limit cycle's speed. The error is O(dt): halving dt halves it.

``python bench/zoh_bench.py [--rates 100,250,500,1000,2000]``; docs/topics.md quotes the table.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from walker_analysis.limit_cycle import find_limit_cycle  # noqa: E402
from walker_analysis.sampled_run import simulate_samples  # noqa: E402
from walker_control.laws import make_law  # noqa: E402
from walker_sim.model import WalkerModel  # noqa: E402
from walker_sim.parameters import WalkerParameters  # noqa: E402

SKIP, STEPS = 5, 25


def speed_errors(rates: list[float], phi: float = 0.01) -> list[tuple[float, float, float, float]]:
    """(rate, mean relative speed error, step-to-step spread, mean SR - tan phi) per rate."""
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=phi)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None and lc.step is not None
    v0 = lc.step.speed
    out = []
    for rate in rates:
        run = simulate_samples(
            model, law.torque_flagged, lc.fixed_point, (STEPS + 0.5) * lc.step.period, rate
        )
        steps = run.steps()[SKIP:STEPS]
        speeds = [s.speed / v0 - 1.0 for s in steps]
        sr = statistics.fmean(s.specific_resistance for s in steps) - math.tan(phi)
        out.append((rate, statistics.fmean(speeds), max(speeds) - min(speeds), sr))
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rates", default="100,250,500,1000,2000", help="comma-separated tick rates [Hz]")
    args = p.parse_args()
    rates = [float(r) for r in args.rates.split(",")]
    print("zero-order hold vs the continuous UVPDW limit cycle (Fig. 8, phi = 0.01), steps 6..25:")
    head = ("rate [Hz]", "dt [ms]", "speed error", "error/dt [1/s]", "spread", "SR - tan phi")
    print("  " + " ".join(f"{h:>14}" for h in head))
    for rate, err, spread, sr in speed_errors(rates):
        cells = (f"{rate:.0f}", f"{1e3 / rate:.2f}", f"{err * 100:+.4f} %", f"{err * rate:.3f}")
        print("  " + " ".join(f"{c:>14}" for c in (*cells, f"{spread * 100:.4f} %", f"{sr:+.2e}")))


if __name__ == "__main__":
    main()
