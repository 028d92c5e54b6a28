"""`walker gait` and `walker simulate`: limit cycles and step-by-step walks from the command line."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from typing import TYPE_CHECKING, Any

from walker_analysis.disturbance_args import add_disturbance_arguments, pushes_from_args, terrain_from_args
from walker_analysis.model_args import (
    UsageError,
    add_model_arguments,
    check_gains,
    finite_float,
    model_and_law,
)
from walker_sim.errors import IntegrationError, StateError
from walker_sim.hybrid import StepRecord, simulate
from walker_sim.model import WalkerModel
from walker_sim.state import WalkerState

if TYPE_CHECKING:  # numpy (via limit_cycle) costs 0.1 s: `simulate --initial` does not need it
    from walker_analysis.limit_cycle import LimitCycle


def _num(x: float) -> float | None:
    """JSON has no NaN: unknown numbers are null."""
    return x if math.isfinite(x) else None


def gait_summary(model: WalkerModel, cycle: LimitCycle) -> dict[str, Any]:
    """The `walker gait --json` object (a contract other tools rely on)."""
    step = cycle.step
    fp = cycle.fixed_point if cycle.converged else None
    return {
        "converged": cycle.converged,
        "period": step.period if step and cycle.converged else None,
        "step_length": step.step_length if step and cycle.converged else None,
        "speed": step.speed if step and cycle.converged else None,
        "specific_resistance": _num(step.specific_resistance(model.M, model.g))
        if step and cycle.converged
        else None,
        "fixed_point": fp._asdict() if fp else None,
        "floquet_multipliers": [[m.real, m.imag] for m in cycle.multipliers],
        "stable": cycle.stable,
        "input_work": step.input_work if step and cycle.converged else None,
        "impact_loss": step.impact_loss if step and cycle.converged else None,
        "reason": cycle.reason,
    }


def step_row(model: WalkerModel, index: int, rec: StepRecord) -> dict[str, Any]:
    """The record of the step ``index`` (0-based) of a walk: numbered as everywhere
    (walker_analysis.steps): step k ends with heel strike k, step 1 begins at the start and is
    flagged partial (from a 0+ --initial state it is a whole step all the same)."""
    return {
        "step": index + 1,
        "partial": index == 0,
        "t_start": rec.t_start,
        "period": rec.period,
        "step_length": rec.step_length,
        "speed": rec.speed,
        "specific_resistance": _num(rec.specific_resistance(model.M, model.g)),
        "input_work": rec.input_work,
        "impact_loss": rec.impact_loss,
        "theta1": rec.start.theta1,
        "theta2": rec.start.theta2,
        "dtheta1": rec.start.dtheta1,
        "dtheta2": rec.start.dtheta2,
        "saturated": rec.saturated,
        "sampled": rec.sampled,  # run at 500 Hz zero-order hold: its integration stalled (hybrid)
        "z_offset": rec.z_offset,
        "ground_step": rec.ground_step,
        "push_time": rec.push.time if rec.push else None,
        "push_px": rec.push.impulse[0] if rec.push else None,
        "push_pz": rec.push.impulse[1] if rec.push else None,
        "push_energy": rec.push.energy_change if rec.push else None,
        "disturbance": disturbance_label(rec),
    }


def disturbance_label(rec: StepRecord) -> str:
    """Where a disturbance acted in this step: 'push', 'step' (at its heel strike), both, or ''."""
    parts = []
    if rec.push is not None:
        parts.append(f"push {rec.push.impulse[0]:+g},{rec.push.impulse[1]:+g} N s")
    if rec.ground_step != 0.0:
        parts.append(f"step {'down' if rec.ground_step > 0 else 'up'} {abs(rec.ground_step):g} m")
    return "; ".join(parts)


GAINS_EPILOG = (
    "A gain the controller does not read is refused (exit 2), as sweep refuses --param mu without "
    "ctr: --phi applies to vpdw, uvpdw and ctr, --mu to ctr only (not to passive)."
)


def add_gait_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("gait", help="find the period-1 limit cycle and its stability", epilog=GAINS_EPILOG)
    add_model_arguments(p)
    p.set_defaults(phi=None, mu=None)  # None = not given: check_gains refuses one the law ignores
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_gait)


def add_simulate_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("simulate", help="walk N steps and print one record per step", epilog=GAINS_EPILOG)
    p.add_argument("--steps", type=int, required=True, help="number of steps (1..100000)")
    p.add_argument(
        "--initial",
        type=finite_float,
        nargs=4,
        metavar=("TH1", "TH2", "DTH1", "DTH2"),
        help="state just after a heel strike [rad, rad, rad/s, rad/s] (default: the limit cycle)",
    )
    add_model_arguments(p)
    p.set_defaults(phi=None, mu=None)
    add_disturbance_arguments(p)
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="JSON Lines, one object per step")
    out.add_argument("--csv", action="store_true", help="CSV with a header row")
    p.set_defaults(func=run_simulate)


def run_gait(args: argparse.Namespace) -> int:
    from walker_analysis.limit_cycle import find_limit_cycle

    check_gains(args)
    model, law = model_and_law(args)
    cycle = find_limit_cycle(model, law.torque_flagged)
    summary = gait_summary(model, cycle)
    if args.json:
        print(json.dumps(summary))
    else:
        print(_gait_text(model, law.describe(), summary))
    return 0 if cycle.converged else 1


def _gait_text(model: WalkerModel, law: dict[str, Any], s: dict[str, Any]) -> str:
    p = model.params
    head = f"{p.feet.value} feet, R = {p.radius:g} m, slope = {p.slope:g} rad, " + ", ".join(
        f"{k} = {v}" for k, v in law.items() if k != "torque_limit"
    )
    if not s["converged"]:
        reason = str(s["reason"])
        # find_limit_cycle's reasons may already say "no gait: ..." (not twice)
        return f"{head}\nno gait: {reason.removeprefix('no gait: ')}"
    fp = s["fixed_point"]
    mults = ", ".join(f"{abs(complex(*m)):.4f}" for m in s["floquet_multipliers"])
    return "\n".join(
        [
            head,
            f"  period               {s['period']:.6f} s",
            f"  step length          {s['step_length']:.6f} m",
            f"  speed                {s['speed']:.6f} m/s",
            f"  specific resistance  {s['specific_resistance']:.6f}",
            f"  input work           {s['input_work']:.6f} J/step",
            f"  impact loss          {s['impact_loss']:.6f} J/step",
            f"  fixed point (0+)     theta1 {fp['theta1']:.6f}, theta2 {fp['theta2']:.6f} rad, "
            f"dtheta1 {fp['dtheta1']:.6f}, dtheta2 {fp['dtheta2']:.6f} rad/s",
            f"  |Floquet multipliers| {mults}  -> {'stable' if s['stable'] else 'UNSTABLE'}",
        ]
    )


def run_simulate(args: argparse.Namespace) -> int:
    if not 1 <= args.steps <= 100_000:
        raise UsageError(f"--steps={args.steps}: expected an integer in [1, 100000]")
    check_gains(args)
    model, law = model_and_law(args)
    pushes = pushes_from_args(args, args.steps)
    terrain = terrain_from_args(args, args.steps, model.l)
    if args.initial is not None:
        try:
            start = WalkerState.from_sequence(args.initial, "--initial")
        except StateError as exc:
            raise UsageError(str(exc)) from None
    else:
        from walker_analysis.limit_cycle import find_limit_cycle

        cycle = find_limit_cycle(model, law.torque_flagged)
        if not cycle.converged or cycle.fixed_point is None:
            print(
                f"walker simulate: no --initial and no limit cycle to start from: {cycle.reason}",
                file=sys.stderr,
            )
            return 1
        start = cycle.fixed_point
    from walker_sim.hybrid import SIMULATOR_LIMITS

    limits = SIMULATOR_LIMITS if args.falls == "simulator" else None
    try:
        records, failure = simulate(
            model, law.torque_flagged, start, args.steps, limits, pushes=pushes, terrain=terrain
        )
    except IntegrationError as exc:
        # the steps walked before the failure are still printed; cli prints the error line
        walked = [r for r in exc.completed if isinstance(r, StepRecord)]
        if walked:
            _print_steps(args, model, walked)
        raise
    _print_steps(args, model, records)
    if failure is not None:
        print(
            f"walker simulate: the walker failed in step {len(records) + 1} at t = {failure.time:.4f} s: "
            f"{failure.kind.value}: {failure.message}",
            file=sys.stderr,
        )
        return 1
    return 0


def _print_steps(args: argparse.Namespace, model: WalkerModel, records: list[StepRecord]) -> None:
    rows = [step_row(model, i, r) for i, r in enumerate(records)]
    if args.json:
        for row in rows:
            print(json.dumps(row))
    elif args.csv:
        writer = csv.DictWriter(sys.stdout, fieldnames=_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    else:
        heads = ("t_start", "period", "length", "speed", "spec.res", "impact")
        print(f"{'step':>5} " + " ".join(f"{h:>9}" for h in heads) + "  disturbance")
        for r in rows:
            sr = r["specific_resistance"]
            print(
                f"{r['step']:5d} {r['t_start']:9.4f} {r['period']:9.6f} {r['step_length']:9.6f} "
                f"{r['speed']:9.6f} {(sr if sr is not None else math.nan):9.6f} {r['impact_loss']:9.5f}"
                + (f"  {r['disturbance']}" if r["disturbance"] else "")
            )


_FIELDS = [
    "step",
    "partial",
    "t_start",
    "period",
    "step_length",
    "speed",
    "specific_resistance",
    "input_work",
    "impact_loss",
    "theta1",
    "theta2",
    "dtheta1",
    "dtheta2",
    "saturated",
    "sampled",
    "z_offset",
    "ground_step",
    "push_time",
    "push_px",
    "push_pz",
    "push_energy",
    "disturbance",
]
