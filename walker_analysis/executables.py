"""``walker run <exe> [--ros-args ...]``: run a compass_walker executable the way ``ros2 run`` does.

Resolution follows ros2run: when the package is installed in an ament prefix (colcon build, then
AMENT_PREFIX_PATH set by the workspace's setup script), the executable is
``get_package_prefix('compass_walker')/lib/compass_walker/<exe>`` (ament_index_python), run as a
child process whose exit code is returned. Otherwise (a plain venv or source checkout) the
console-script entry point of setup.py is called in-process, with the same arguments.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import shlex
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

PACKAGE = "compass_walker"
# The console scripts of setup.py (test/test_colcon.py checks that the two lists agree).
ENTRY_POINTS: dict[str, str] = {
    "simulator": "walker_sim.nodes.simulator_node:main",
    "container": "walker_control.nodes.container:main",
    "passive_controller": "walker_control.nodes.passive_controller:main",
    "vpdw_controller": "walker_control.nodes.vpdw_controller:main",
    "ctr_controller": "walker_control.nodes.ctr_controller:main",
    "uvpdw_controller": "walker_control.nodes.uvpdw_controller:main",
    "analysis": "walker_analysis.nodes.analysis_node:main",
    "recorder": "walker_analysis.nodes.recorder_node:main",
    "player": "walker_analysis.nodes.player_node:main",
    "foxglove_bridge": "walker_analysis.nodes.foxglove_bridge_node:main",
}
# The source tree root (the directory holding walker_sim/, walker_control/, walker_analysis/).
SOURCE_ROOT = Path(__file__).resolve().parent.parent


def ament_executable(exe: str) -> str | None:
    """ros2run's lookup: <prefix of compass_walker>/lib/compass_walker/<exe>, if it is executable."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:  # pragma: no cover - ament_index_python ships with the rclpy wheels
        return None
    try:
        prefix = get_package_prefix(PACKAGE)
    except (
        PackageNotFoundError,
        LookupError,
        ValueError,
        KeyError,
        OSError,
    ):  # OSError: no AMENT_PREFIX_PATH
        return None
    path = os.path.join(prefix, "lib", PACKAGE, exe)
    return path if os.path.isfile(path) and os.access(path, os.X_OK) else None


def entry_module(exe: str) -> str:
    return ENTRY_POINTS[exe].split(":", 1)[0]


def available(exe: str) -> bool:
    """The executable can be started: installed in an ament prefix, or its module exists."""
    if exe not in ENTRY_POINTS:
        return False
    if ament_executable(exe) is not None:
        return True
    try:
        return importlib.util.find_spec(entry_module(exe)) is not None
    except (ImportError, ValueError):
        return False


def ros_value(v: Any) -> str:
    """A parameter value as ``-p NAME:=VALUE`` writes it (YAML): bools lower case, floats by repr
    (so 0.1 stays a double and 1.0 does not become an integer), lists in brackets."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(ros_value(x) for x in v) + "]"
    return str(v)


def command(exe: str, args: Sequence[str] = ()) -> list[str]:
    """The argv that starts ``exe`` as its own process (ament path, else ``python -m module``)."""
    if exe not in ENTRY_POINTS:
        raise KeyError(exe)
    path = ament_executable(exe)
    if path is not None:
        return [path, *args]
    return [sys.executable, "-m", entry_module(exe), *args]


def child_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for child nodes: localhost discovery unless the user chose otherwise, and the
    source tree on PYTHONPATH when the package runs from a checkout."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    root = str(SOURCE_ROOT)
    parts = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    if (SOURCE_ROOT / "walker_sim").is_dir() and root not in parts:
        env["PYTHONPATH"] = os.pathsep.join([*parts, root])
    return env


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "run",
        help="run a compass_walker executable (like `ros2 run compass_walker <exe>`)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    configure_parser(parser)
    return parser


def configure_parser(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--prefix",
        default=None,
        help="prefix command, e.g. 'gdb -ex run --args' or 'time' (like ros2 run --prefix)",
    )
    parser.add_argument(
        "executable", choices=sorted(ENTRY_POINTS), metavar="EXECUTABLE", help="one of %(choices)s"
    )
    parser.add_argument(
        "argv", nargs=argparse.REMAINDER, help="arguments for the node, e.g. --ros-args -p x:=1"
    )
    parser.set_defaults(func=run)


def _run_child(cmd: list[str]) -> int:
    """As ros2run: a child process; Ctrl-C reaches it through the terminal, we keep waiting."""
    proc = subprocess.Popen(cmd, env=child_env())
    while True:
        try:
            return proc.wait()
        except KeyboardInterrupt:
            continue


def run(args: argparse.Namespace) -> int:
    exe: str = args.executable
    argv: list[str] = list(args.argv)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    prefix = shlex.split(args.prefix) if args.prefix else []
    path = ament_executable(exe)
    if path is not None or prefix:
        return _run_child([*prefix, *command(exe, argv)])
    module_name, _, func_name = ENTRY_POINTS[exe].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        print(f"walker run: executable {exe!r} is not available ({exc})", file=sys.stderr)
        return 1
    main = getattr(module, func_name)
    old_argv = sys.argv
    sys.argv = [exe, *argv]
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        rc = main()
    except KeyboardInterrupt:
        rc = 0
    finally:
        sys.argv = old_argv
    return int(rc or 0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="walker run", description=__doc__)
    configure_parser(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
