"""Pin the engine's figures as regression data: `python test/walker_sim/data/make_engine_regression.py`.

Run once with the pure-Python engine of 2026-12-15 (before the compiled engine replaced it); the
JSON it writes (engine_regression.json beside this file) is what test_engine_regression.py checks
every later engine against. For each case: the limit cycle (fixed point, period, step length,
speed, specific resistance, input work, impact loss, Floquet multipliers) and a 20-step run from
a perturbed start (heel-strike times and per-step metrics).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from walker_sim.hybrid import simulate
from walker_sim.laws import make_law
from walker_sim.limit_cycle import find_limit_cycle
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState

OUT = Path(__file__).resolve().parent / "engine_regression.json"
STEPS = 20
# The perturbation of the 20-step run's start from the fixed point: [theta1, theta2, dtheta1, dtheta2].
PERTURBATION = (0.004, -0.004, -0.02, 0.03)

# name -> (parameters, law name, phi, mu)
CASES: dict[str, tuple[dict[str, Any], str, float, float]] = {
    "passive_point_slope": ({"feet": "flat", "radius": 0.0, "slope": 0.0525}, "passive", 0.0, 2.5),
    "uvpdw_round_phi01": ({"feet": "semicircular", "radius": 0.5}, "uvpdw", 0.01, 2.5),
    "uvpdw_round_phi02": ({"feet": "semicircular", "radius": 0.5}, "uvpdw", 0.02, 2.5),
    "vpdw_flat": ({"feet": "flat", "radius": 0.0}, "vpdw", 0.01, 2.5),
    "ctr_flat_mu2_5": ({"feet": "flat", "radius": 0.0}, "ctr", 0.01, 2.5),
    "ctr_flat_mu8": ({"feet": "flat", "radius": 0.0}, "ctr", 0.01, 8.0),
    "uvpdw_virtual_flat": ({"feet": "virtual-flat", "radius": 0.5}, "uvpdw", 0.01, 2.5),
    "passive_round_slope": ({"feet": "semicircular", "radius": 0.3, "slope": 0.03}, "passive", 0.0, 2.5),
    "uvpdw_round_slope": ({"feet": "semicircular", "radius": 0.5, "slope": 0.005}, "uvpdw", 0.01, 2.5),
}


def _step(model: WalkerModel, rec: Any) -> dict[str, Any]:
    return {
        "t_start": rec.t_start,
        "period": rec.period,
        "t_heel_strike": rec.t_start + rec.period,
        "step_length": rec.step_length,
        "input_energy": rec.input_energy,
        "input_work": rec.input_work,
        "virtual_ankle_work": rec.virtual_ankle_work,
        "impact_loss": rec.impact_loss,
        "specific_resistance": rec.specific_resistance(model.M, model.g),
        "x_offset": rec.x_offset,
        "saturated": rec.saturated,
        "end": list(rec.end),
        "next_start": list(rec.next_start),
    }


def compute_case(params: dict[str, Any], law_name: str, phi: float, mu: float) -> dict[str, Any]:
    p = WalkerParameters(**{**params, "feet": Feet.parse(params["feet"])})
    model = WalkerModel(p)
    law = make_law(law_name, model, phi=phi, mu=mu)
    cycle = find_limit_cycle(model, law.torque_flagged)
    if not cycle.converged or cycle.fixed_point is None or cycle.step is None:
        raise SystemExit(f"no gait for {params} {law_name}: {cycle.reason}")
    fp = cycle.fixed_point
    start = WalkerState(*(v + d for v, d in zip(fp, PERTURBATION, strict=True)))
    records, failure = simulate(model, law.torque_flagged, start, STEPS)
    return {
        "params": params,
        "controller": law_name,
        "phi": phi,
        "mu": mu,
        "fixed_point": list(fp),
        "cycle": _step(model, cycle.step),
        "speed": cycle.step.speed,
        "multipliers": [[m.real, m.imag] for m in cycle.multipliers],
        "run_start": list(start),
        "run_failure": None if failure is None else [failure.kind.value, failure.time],
        "run": [_step(model, r) for r in records],
    }


def main() -> int:
    data = {
        "about": "figures of the pure-Python engine (2026-12-15), see make_engine_regression.py",
        "steps": STEPS,
        "perturbation": list(PERTURBATION),
        "cases": {name: compute_case(*case) for name, case in CASES.items()},
    }
    OUT.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {OUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
