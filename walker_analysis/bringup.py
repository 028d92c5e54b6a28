"""``walker bringup``: the whole ROS 2 stack, like a launch file would.

Starts, in namespace ``/walker`` (``--namespace``): ``analysis``, ``recorder`` (with ``--record
DIR``) and last the ``simulator`` with the controller(s), which waits until every one of them (and
this process's own ``walker_bringup`` node) is connected before its first tick. The simulator and
the controllers are separate nodes in one process in lockstep mode (executable ``container``,
docs/topics.md: messages between them stay in the process, 2-3x the lockstep rate); with ``--mode
realtime``, or ``--no-compose``, each node is its own process (composed, a realtime run had 6x the
late ticks: the pacer and the controller share one interpreter). Then it prints one
progress line per step, swaps controllers at ``--swap-at`` (a second controller of the same law,
named ``<law>_controller_b``, runs with ``--swap-phi``/``--swap-mu`` from the start and is selected
on ``select_controller``; ``--foxglove`` adds ``foxglove_bridge`` on ``--foxglove-port``), and
stops everything with SIGINT when the simulator reports that
``--duration`` seconds of SIM time are done, when the walker falls, or on Ctrl-C (the recorder
is stopped last, so the bag is finalized with everything in it). Finally it prints the per-step
table (period, step length, speed, specific resistance), from the simulator's heel_strike events.

ROS_AUTOMATIC_DISCOVERY_RANGE is set to LOCALHOST unless the user set it. Exit codes: 0 done,
1 a node died or did not start, 2 invalid arguments, 3 the walker fell.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from walker_analysis.bringup_plan import BRINGUP_NODE, NodeSpec, Plan, UsageError, make_plan, node_argv
from walker_analysis.bringup_run import EXIT_DIED, EXIT_FELL, EXIT_OK, EXIT_USAGE, RunState, run_plan
from walker_analysis.bringup_tables import (
    analysis_rows,
    format_table,
    mark_disturbed,
    step_rows,
    steps_not_delivered,
)
from walker_analysis.model_args import finite_float

__all__ = [
    "BRINGUP_NODE",
    "EXIT_DIED",
    "EXIT_FELL",
    "EXIT_OK",
    "EXIT_USAGE",
    "NodeSpec",
    "Plan",
    "RunState",
    "UsageError",
    "build_parser",
    "check_demo",
    "demo",
    "demo_argv",
    "main",
    "make_plan",
    "node_argv",
    "run",
    "run_plan",
]

LAWS = ("passive", "vpdw", "ctr", "uvpdw")
FEET = ("flat", "semicircular", "virtual_flat")


def configure_parser(p: argparse.ArgumentParser) -> None:
    # Flags left out are not passed on: the nodes' defaults (or the --params-file values) apply.
    g = p.add_argument_group("model")
    g.add_argument("--feet", choices=FEET, default=None, help="foot model (default semicircular)")
    g.add_argument(
        "--radius", type=finite_float, default=None, help="foot radius R [m] (default 0.5; 0 for flat)"
    )
    g.add_argument(
        "--slope", type=finite_float, default=None, help="ground slope [rad], positive downhill (default 0)"
    )
    g = p.add_argument_group("control")
    g.add_argument("--controller", choices=LAWS, default="uvpdw", help="control law (default %(default)s)")
    g.add_argument("--phi", type=finite_float, default=None, help="virtual slope phi [rad] (default 0.01)")
    g.add_argument("--mu", type=finite_float, default=None, help="CTR torque ratio mu (default 2.5)")
    g.add_argument(
        "--swap-at", type=finite_float, default=None, metavar="SECONDS", help="sim time of the swap"
    )
    g.add_argument("--swap-phi", type=finite_float, default=None, help="phi of the controller swapped in")
    g.add_argument("--swap-mu", type=finite_float, default=None, help="mu of the controller swapped in")
    g = p.add_argument_group("run")
    g.add_argument("--mode", choices=("lockstep", "realtime"), default=None, help="(default lockstep)")
    g.add_argument("--rate", type=finite_float, default=None, help="tick rate [Hz] (default 500)")
    g.add_argument(
        "--duration",
        type=finite_float,
        default=20.0,
        help="seconds of SIM time; 0 = until Ctrl-C (default %(default)s)",
    )
    g.add_argument("--record", default=None, metavar="DIR", help="record a bag into DIR (recorder node)")
    g.add_argument(
        "--params-file",
        default=None,
        metavar="YAML",
        help="ROS params file given to every node (e.g. config/walker.yaml); explicit flags win over it",
    )
    g.add_argument("--namespace", default="/walker", help="namespace of the stack (default %(default)s)")
    g.add_argument("--no-analysis", action="store_true", help="do not start the analysis node")
    g.add_argument(
        "--compose",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="run the simulator and the controllers as separate nodes in one process (executable "
        "container: their messages stay in the process; the default in lockstep mode); --no-compose: "
        "one process per node (the default with --mode realtime)",
    )
    g.add_argument(
        "--foxglove",
        action="store_true",
        help="also start foxglove_bridge: the stack live in Foxglove at ws://127.0.0.1:8765",
    )
    g.add_argument(
        "--foxglove-port", type=int, default=None, metavar="P", help="foxglove_bridge's port (default 8765)"
    )
    g.add_argument(
        "--startup-timeout", type=finite_float, default=60.0, help="wall seconds to wait for the nodes"
    )
    g.add_argument("--verbose", action="store_true", help="show the nodes' INFO logs")
    g.add_argument("--quiet", action="store_true", help="no per-step progress lines")
    g = p.add_argument_group("disturbances (issue 11)")
    g.add_argument(
        "--push-at",
        type=finite_float,
        default=None,
        metavar="SIM_SECONDS",
        help="sim time of a push at the hip",
    )
    g.add_argument(
        "--push-impulse", type=finite_float, default=None, metavar="NS", help="its x component [N s]"
    )
    g.add_argument(
        "--push-normal",
        type=finite_float,
        default=0.0,
        metavar="NS",
        help="its z component [N s] (default 0)",
    )
    g.add_argument(
        "--terrain-sigma", type=finite_float, default=None, metavar="M", help="random ground steps [m]"
    )
    g.add_argument("--terrain-seed", type=int, default=None, metavar="N", help="seed of the random terrain")
    g.add_argument(
        "--step-down",
        action="append",
        default=[],
        metavar="STEP:H",
        help="the ground beyond heel strike STEP (from 1, as the step table) is H lower [m] (repeatable)",
    )
    p.set_defaults(func=run)


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "bringup",
        help="start the whole stack (sim, controllers, analysis, bag)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    configure_parser(parser)
    return parser


def run(args: argparse.Namespace) -> int:
    try:
        plan = make_plan(args)
    except UsageError as exc:
        print(f"walker bringup: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    rc, state = run_plan(plan, args)
    rows = analysis_rows(state.analysis_steps, state.strikes)
    source = "the analysis node's analysis/steps (walker_analysis.steps)"
    lost = steps_not_delivered(rows, state.strikes)
    if lost:
        shown = ", ".join(lost[:10]) + (f" and {len(lost) - 10} more" if len(lost) > 10 else "")
        print(f"bringup: {len(lost)} step record(s) on analysis/steps never arrived (step@t_end: {shown})")
    if not rows:
        rows = step_rows(state.strikes)
        source = "the simulator's heel_strike events"
    recoveries = mark_disturbed(rows, state.strikes)
    if rows:
        print(f"\nper-step table (from {source}; SR = specific resistance, Eq. 24;")
        print(" step k ends with heel strike k; * = the partial step 1, from the start or a reset):")
        print(format_table(rows))
        for line in recoveries:
            print(line)
    else:
        print("bringup: no heel strike")
    if args.record is not None:
        print(f"bag: {args.record}")
    return rc


def demo_argv(duration: float = 20.0, record: str | None = None) -> list[str]:
    """The bringup flags of `make demo`: UVPDW phi 0.01 -> 0.02 halfway, recorded."""
    if record is None:
        record = str(Path("bags") / time.strftime("demo-%Y%m%d-%H%M%S"))
    return [
        "--duration",
        repr(float(duration)),
        "--swap-at",
        repr(float(duration) / 2.0),
        "--swap-phi",
        "0.02",
        "--record",
        record,
    ]


def check_demo(duration: float = 20.0, record: str | None = None) -> None:
    """Check the demo's bringup flags as bringup would (UsageError), before anything runs."""
    make_plan(build_parser().parse_args(demo_argv(duration, record)))


def demo(duration: float = 20.0, record: str | None = None) -> int:
    """What `make demo` runs: UVPDW phi 0.01 -> 0.02 halfway, recorded."""
    return main(demo_argv(duration, record))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="walker bringup", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    configure_parser(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
