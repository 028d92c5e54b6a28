"""The `walker` command: one entry point for the offline tools and the ROS 2 stack.

Subcommands are loaded lazily, so `walker simulate` does not pay for importing rclpy or
matplotlib. Exit codes: 0 success, 1 the job failed (no gait, a node died, a bad bag, an
integration the parameters made too stiff), 2 bad arguments (one line naming the flag and what
is valid; never a traceback), 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import TextIO

from walker_analysis.distributed import DistributedError
from walker_analysis.model_args import UsageError
from walker_sim.errors import IntegrationError

# subcommand -> (module, function adding its parser(s) to the subparsers, help)
SUBCOMMANDS: dict[str, tuple[str, str, str]] = {
    "gait": ("walker_analysis.gait_cli", "add_gait_parser", "find the limit cycle and its stability"),
    "simulate": ("walker_analysis.gait_cli", "add_simulate_parser", "walk N steps, one record per step"),
    "robustness": (
        "walker_analysis.robustness_cli",
        "add_parser",
        "largest survivable pushes and ground steps, gait sensitivity norm",
    ),
    "basin": ("walker_analysis.basin", "add_parser", "basin of attraction on the post-impact section"),
    "run": ("walker_analysis.executables", "add_parser", "run a node like `ros2 run compass_walker <exe>`"),
    "bringup": (
        "walker_analysis.bringup",
        "add_parser",
        "start the whole stack (sim, controllers, analysis, bag)",
    ),
    "analyze": ("walker_analysis.analyze_cli", "add_parser", "per-step table of a recorded bag"),
    "figures": ("walker_analysis.figures", "add_parser", "PNG figures reproducing the paper's"),
    "sweep": ("walker_analysis.sweep", "add_parser", "limit cycles along a parameter"),
    "animate": ("walker_analysis.animate.cli", "add_parser", "GIF or MP4 of a bag or of an offline run"),
    "bag": ("walker_analysis.bag.cli", "add_bag_parser", "bag tools: info, recover"),
    "demo": ("walker_analysis.demo", "add_parser", "what `make demo` runs"),
}


def build_parser(command: str | None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="walker",
        description="Compass-like biped after Asano & Luo: simulate, analyse, run the ROS 2 stack.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, adder, help_text) in SUBCOMMANDS.items():
        if name == command:
            add: Callable[[argparse._SubParsersAction[argparse.ArgumentParser]], None] = getattr(
                importlib.import_module(module), adder
            )
            add(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


_OWN_PACKAGES = ("walker_analysis", "walker_sim", "walker_control")
_shown_as: dict[str, str] = {}  # the command the one-line warnings are labelled with


def print_warnings_as_lines(command: str) -> None:
    """Show the project's warnings (e.g. a bag's garbage metadata.yaml) as one line each:
    ``walker CMD: warning: ...``; other warnings as Python shows them."""
    _shown_as["command"] = command
    if "installed" in _shown_as:
        return
    _shown_as["installed"] = "yes"
    default = warnings.showwarning

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        if category.__module__.startswith(_OWN_PACKAGES):
            print(f"walker {_shown_as['command']}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in args_list if not a.startswith("-")), None)
    if command not in SUBCOMMANDS:
        command = None
    else:
        print_warnings_as_lines(command)
    parser = build_parser(command)
    if not args_list or command is None:
        if args_list and args_list[0] not in ("-h", "--help"):
            parser.error(f"unknown command {args_list[0]!r}: expected one of {', '.join(SUBCOMMANDS)}")
        parser.print_help()
        return 0 if args_list else 2
    args = parser.parse_args(args_list)
    func = getattr(args, "func", None)
    if func is None:
        parser.error(f"{command}: choose a subcommand (see `walker {command} --help`)")
    from walker_sim.engine.warm import note_if_cold

    note_if_cold()
    try:
        return int(func(args))
    except UsageError as exc:
        print(f"walker {command}: error: {exc}", file=sys.stderr)
        return 2
    except DistributedError as exc:
        print(f"walker {command}: error: {exc}", file=sys.stderr)
        return 1
    except IntegrationError as exc:  # the message says where, why, and what to try
        print(f"walker {command}: error: the integration failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `walker ... | head`: the reader left; stay quiet as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


def run_subcommand(command: str, argv: Sequence[str] | None = None) -> int:
    """``python -m walker_analysis.<module> ARGS`` = ``walker <command> ARGS``: one parser and one
    error path (UsageError -> exit 2) for both."""
    return main([command, *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
