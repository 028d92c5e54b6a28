"""``walker analyze BAG [--json|--csv]``: the per-step table of a recorded bag.

Reads the recorded raw ``joint_states`` (and the simulator's ``heel_strike`` and reset events and
its latched ``model_description``) through :func:`walker_analysis.run_bag.load_bag` and prints the
steps of :func:`walker_analysis.steps.analyze_steps` -- the records the analysis node publishes
live on ``analysis/steps``, numbered the same way (step k ends with heel strike k; step 1, from
the start or a reset, is shown and flagged ``partial``).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from collections.abc import Sequence
from typing import Any

from walker_analysis.disturbed import annotate
from walker_analysis.model_args import UsageError, add_model_arguments, finite_float, params_from_args
from walker_analysis.run_bag import load_bag, several_runs
from walker_analysis.steps import STEP_FIELDS, StepMetrics
from walker_control.errors import ControlError
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def write_table(steps: Sequence[StepMetrics], out: Any) -> None:
    """Right-aligned columns as wide as their header or widest value (not a fixed 19 each)."""
    cells = [[_fmt(s.record()[c]) for c in STEP_FIELDS] for s in steps]
    widths = [max([len(c), *(len(row[i]) for row in cells)]) for i, c in enumerate(STEP_FIELDS)]
    for row in [list(STEP_FIELDS), *cells]:
        out.write("  ".join(f"{v:>{w}}" for v, w in zip(row, widths, strict=True)) + "\n")


def write_csv(steps: Sequence[StepMetrics], out: Any, records: list[dict[str, Any]] | None = None) -> None:
    rows = records if records is not None else [s.record() for s in steps]
    names = list(STEP_FIELDS) + [k for k in (rows[0] if rows else {}) if k not in STEP_FIELDS]
    if records is not None:  # disturbance columns
        names += [k for k in ("disturbance", "recovered_after") if k not in names]
    w = csv.DictWriter(out, fieldnames=names, lineterminator="\n", restval="")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("analyze", help="per-step table of a recorded bag")
    _configure(p)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="a bag directory or a bare .mcap file")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help='print {"steps": [...]}')
    fmt.add_argument("--csv", action="store_true", help="print CSV")
    p.add_argument("--namespace", default=None, help="the simulator's namespace when the bag has several")
    p.add_argument(
        "--phi", type=finite_float, default=None, help="virtual slope phi [rad] for the VPDW check"
    )
    add_model_arguments_optional(p)
    p.set_defaults(func=run)


def add_model_arguments_optional(p: argparse.ArgumentParser) -> None:
    """Model flags, used only when the bag has no model_description."""
    sub = argparse.ArgumentParser(add_help=False)
    add_model_arguments(sub)
    g = p.add_argument_group("model (only if the bag has no model_description)")
    for action in sub._actions:
        if action.dest in ("feet", "radius", "slope", "mass_hip", "mass_leg", "a", "b", "gravity"):
            if action.dest == "feet":
                action.default = None  # no --feet: no fallback model (never a silent default)
            g._add_action(action)


def _check_flags(args: argparse.Namespace) -> WalkerParameters | None:
    """The model of the flags (None without --feet); UsageError for an out-of-range value.

    Given flags are checked even without --feet (they are then used only as a fallback), the same
    way `walker gait`/`simulate` check them, and --phi as their controllers do."""
    if not str(args.bag).strip():
        raise UsageError("empty bag path: give a bag directory or a .mcap file (e.g. bags/run1)")
    checked = argparse.Namespace(**vars(args))
    if checked.feet is None:
        checked.feet = Feet.SEMICIRCULAR.value
    params = params_from_args(checked)
    phi = getattr(args, "phi", None)
    if phi is not None:
        try:
            make_law("uvpdw", WalkerModel(params), phi=phi)
        except ControlError as exc:
            raise UsageError(f"--phi={phi!r} is invalid: {str(exc).split(': ', 1)[-1]}") from None
    return params if args.feet is not None else None


def run(args: argparse.Namespace) -> int:
    from walker_analysis.bag.errors import BagError, BagPathError

    params = _check_flags(args)
    try:
        run_ = load_bag(args.bag, args.namespace, params, with_com=False)  # steps need joint states only
    except BagPathError as exc:  # empty path, a FIFO or device: bad usage
        raise UsageError(str(exc)) from None
    except BagError as exc:
        print(f"walker analyze: {exc}", file=sys.stderr)
        return 1
    steps: list[StepMetrics] = []
    recs: list[dict[str, Any]] = []
    for part in run_.runs():  # more than one: a simulator restarted without a reset (load_bag)
        own = part.own_steps()
        marks = part.disturbances  # read with the rest of the bag, in the same pass
        steps += own
        recs += annotate([s.record() for s in own], marks) if marks else [s.record() for s in own]
    if (several := several_runs(args.bag, run_)) is not None:
        print(
            f"walker analyze: {several}; their steps follow each other, each run's numbered from its start",
            file=sys.stderr,
        )
    phi = getattr(args, "phi", None)
    if args.json:
        if phi is not None:
            model = run_.model
            for r, s in zip(recs, steps, strict=True):
                r["vpdw_error"] = s.vpdw_error(model, phi)
        json.dump({"steps": recs}, sys.stdout)
        sys.stdout.write("\n")
    elif args.csv:
        write_csv(steps, sys.stdout, recs if marks else None)
    else:
        write_table(steps, sys.stdout)
        if not steps:
            print(f"(no heel strike among {len(run_.samples)} joint-state samples)")
        for r in recs:  # numbered as the table (walker_analysis.steps), not by list position
            if r.get("disturbance"):
                after = _fmt(r.get("recovered_after"))
                print(f"step {r['step']}: {r['disturbance']}; recovered_after {after} steps")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("analyze", argv)


if __name__ == "__main__":
    sys.exit(main())
