"""``walker bag info BAG [--json]`` and ``walker bag recover BAG [--out PATH] [--force] [--json]``.

The main ``walker`` command adds these with :func:`add_bag_parser` and dispatches to
:func:`run_bag`; ``python -m walker_analysis.bag.cli info BAG`` runs them standalone.
Exit status: 0 success, 1 bag error (one line on stderr, no traceback), 2 bad usage (also an
empty bag path or ``--out``, a bag path that is a FIFO/device rather than a regular file or
directory, an ``--out`` that is the bag itself). ``info`` exits 1 too when it finds the bag
damaged (truncated file, corrupt chunks), after printing what it could read and one ``error:``
line per problem naming ``walker bag recover``; what it could work around (a garbage
metadata.yaml) is a ``warning:`` line and exit 0.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from walker_analysis.bag.errors import BagError, BagPathError
from walker_analysis.bag.info import bag_info, format_info, info_to_dict
from walker_analysis.bag.recover import recover

EXIT_OK = 0
EXIT_BAG_ERROR = 1
EXIT_USAGE = 2
PROG = "walker bag"


def _add_commands(parser: argparse.ArgumentParser) -> None:
    commands = parser.add_subparsers(dest="bag_command", metavar="{info,recover}")
    commands.required = True
    info = commands.add_parser(
        "info", help="summarize a bag (files, size, duration, topics) from its MCAP summary"
    )
    info.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    info.add_argument("--json", action="store_true", help="print the summary as JSON")
    info.add_argument(
        "--no-check",
        action="store_true",
        help="summary only: skip verifying the chunks and counting missing ticks (reads the whole file)",
    )
    rescue = commands.add_parser(
        "recover",
        help="rebuild a bag whose recorder was killed (in place, keeping the damaged original as .damaged)",
    )
    rescue.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    rescue.add_argument(
        "--out",
        metavar="PATH",
        help="write the recovered bag to PATH and leave BAG as it is (e.g. on a read-only medium): a new "
        "bag directory for a bag directory; for a .mcap a new file, or an existing directory to put it "
        "in. Never an existing path. Default: rewrite BAG in place",
    )
    rescue.add_argument("--force", action="store_true", help="rewrite even a bag that opens cleanly")
    rescue.add_argument("--json", action="store_true", help="print the report as JSON")


def add_bag_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``bag`` command to ``subparsers`` (from ``ArgumentParser.add_subparsers()``).

    The parsed namespace has ``bag_command`` (``info``/``recover``) and ``func`` = :func:`run_bag`
    (the ``walker`` CLI calls ``args.func(args)``).
    """
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "bag", help="inspect and repair rosbag2 MCAP bags", description="Inspect and repair bags."
    )
    _add_commands(parser)
    parser.set_defaults(func=run_bag)
    return parser


def _warn(message: str) -> None:
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def _fail(message: str, code: int) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def run_bag(args: argparse.Namespace) -> int:
    """Run the parsed ``bag`` command; returns the exit status."""
    command = getattr(args, "bag_command", None)
    try:
        if command == "info":
            info = bag_info(args.bag, check=not args.no_check)
            if args.json:
                print(json.dumps(info_to_dict(info), indent=2))
            else:
                print(format_info(info))
            for warning in info.warnings:
                _warn(warning)
            for problem in info.problems:
                print(f"{PROG}: error: {problem}", file=sys.stderr)
            return EXIT_BAG_ERROR if info.problems else EXIT_OK
        if command == "recover":
            report = recover(args.bag, force=args.force, out=args.out)
            if args.json:
                print(json.dumps(report.to_dict(), indent=2))
            else:
                print(report.summary())
            return EXIT_OK
    except BagPathError as error:  # empty path, a FIFO or device: bad usage
        return _fail(str(error).replace("\n", " "), EXIT_USAGE)
    except BagError as error:
        return _fail(str(error).replace("\n", " "), EXIT_BAG_ERROR)
    except OSError as error:
        where = f"{error.filename}: " if error.filename else ""
        return _fail(f"{where}{error.strerror or error}", EXIT_BAG_ERROR)
    return _fail(f"unknown bag command {command!r} (expected info or recover)", EXIT_USAGE)


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone entry: ``python -m walker_analysis.bag.cli {info,recover} BAG``."""
    parser = argparse.ArgumentParser(prog=PROG, description="Inspect and repair rosbag2 MCAP bags.")
    _add_commands(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:
        return int(exit_.code) if isinstance(exit_.code, int) else EXIT_USAGE
    try:
        return run_bag(args)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
