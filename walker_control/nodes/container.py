"""The ``container`` executable: the simulator and controllers as separate nodes in ONE process.

The ROS 2 component-container pattern for rclpy: every node keeps its own name, parameters,
topics and publisher GIDs (the simulator still applies only the active controller's publisher,
controllers still swap over ``select_controller``, a controller can still run as its own process
beside them), but they share one rclpy Context, so one DDS participant, and Fast DDS hands a
message from one to the other inside the process (intra-process delivery: no shared-memory copy,
no semaphore, no receive thread). On top of that the controllers' joint_states subscriptions are
served by the simulator's command thread (``CommandPort``): publishing state k queues it for the
controller, the same thread then takes it, evaluates the law, publishes the command, takes that
and integrates tick k+1, with no thread wake-up and no hand-over of the GIL in between.
The controllers' model_description and bootstrap subscriptions are served there too, with their
publisher GIDs (a controller takes them from its ``simulator`` only); everything else (timers,
parameter services, the simulator's latched topics) runs on one EventsExecutor in the main thread.

Usage (``walker bringup --compose`` builds this command line)::

    container --node "simulator --ros-args -p mode:=lockstep" \\
              --node "uvpdw_controller --ros-args -r __node:=uvpdw_controller -p phi:=0.01" \\
              --ros-args -r __ns:=/walker

Each ``--node`` is an executable of this package (the simulator, at most once, and the
``*_controller`` ones) with that node's own ROS arguments (``-r __node:=NAME``, ``-p``); the
``--ros-args`` at the end apply to every node (namespace, ``--params-file``, ``--log-level``).
Exit codes: 0 stopped normally (or the simulator reached ``duration``), 1 a controller's law
cannot drive the model or the simulator's command thread failed, 2 invalid arguments.
"""

from __future__ import annotations

import argparse
import itertools
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.node import Node

from walker_control.errors import ControlError
from walker_control.nodes.controller_node import ControllerNode
from walker_control.nodes.ctr_controller import CTRController
from walker_control.nodes.passive_controller import PassiveController
from walker_control.nodes.uvpdw_controller import UVPDWController
from walker_control.nodes.vpdw_controller import VPDWController
from walker_sim.nodes.simulator_node import SimulatorNode
from walker_sim.ros_runtime import RosArgumentsError, RosSession, StopRequest, help_requested, spin
from walker_sim.sim_config import ConfigError

EXIT_OK, EXIT_FATAL, EXIT_USAGE = 0, 1, 2
SIMULATOR = "simulator"
CONTROLLERS: dict[str, type[ControllerNode]] = {
    "passive_controller": PassiveController,
    "vpdw_controller": VPDWController,
    "ctr_controller": CTRController,
    "uvpdw_controller": UVPDWController,
}
EXECUTABLES = (SIMULATOR, *CONTROLLERS)


class ContainerUsageError(ValueError):
    pass


@dataclass
class NodeEntry:
    exe: str
    ros_args: list[str]  # this node's own arguments, "--ros-args ..." or empty

    @property
    def flag(self) -> str:
        """Which ``--node`` this is, for messages: its executable and, if renamed, its name."""
        names = [name for name in _node_renames(self.ros_args) if name]
        name = names[-1] if names else self.exe
        return f"--node {self.exe}" + (f" named {name}" if name != self.exe else "")


class NodeStartError(Exception):
    """A node of the container could not be made; says which (its ``--node``) and why."""

    def __init__(self, entry: NodeEntry, cause: BaseException, invalid_arguments: bool) -> None:
        self.entry, self.cause = entry, cause
        why = f"invalid node arguments: {cause}" if invalid_arguments else str(cause)
        super().__init__(f"{entry.flag}: {why}")


def parse_node(text: str) -> NodeEntry:
    """``"EXE [--ros-args ...]"`` -> NodeEntry; ContainerUsageError naming what is wrong."""
    try:
        words = shlex.split(text)
    except ValueError as exc:
        raise ContainerUsageError(f"--node {text!r}: {exc}") from None
    if not words:
        raise ContainerUsageError("--node '': expected an executable, one of " + ", ".join(EXECUTABLES))
    exe, rest = words[0], words[1:]
    if exe not in EXECUTABLES:
        raise ContainerUsageError(
            f"--node {text!r}: unknown executable {exe!r}; expected one of {', '.join(EXECUTABLES)}"
        )
    if rest and rest[0] != "--ros-args":
        raise ContainerUsageError(
            f"--node {text!r}: expected '{exe} --ros-args ...' (the node's own ROS arguments), "
            f"got {rest[0]!r}"
        )
    return NodeEntry(exe, rest)


def _node_renames(ros_args: Sequence[str]) -> list[str]:
    """The names of every ``-r __node:=NAME`` (or ``__name``, ``--remap``) in ``ros_args``."""
    return [
        arg.partition(":=")[2]
        for prev, arg in itertools.pairwise(ros_args)
        if prev in ("-r", "--remap") and arg.split(":=", 1)[0] in ("__node", "__name")
    ]


def _renames_every_node(ros_args: Sequence[str]) -> bool:
    """A process-wide ``-r __node:=X`` would give every node of the container the same name."""
    return bool(_node_renames(ros_args))


def parse_args(argv: Sequence[str]) -> tuple[list[NodeEntry], list[str]]:
    """argv (without the program name) -> the nodes and the process-wide ROS arguments."""
    args = list(argv)
    cut = args.index("--ros-args") if "--ros-args" in args else len(args)
    own, ros = args[:cut], args[cut:]
    parser = argparse.ArgumentParser(prog="container", add_help=False, exit_on_error=False)
    parser.add_argument("--node", action="append", default=[])
    try:
        ns, unknown = parser.parse_known_args(own)
    except argparse.ArgumentError as exc:
        raise ContainerUsageError(str(exc)) from None
    if unknown:
        raise ContainerUsageError(
            f"unexpected argument {unknown[0]!r}; expected --node 'EXE [--ros-args ...]'"
        )
    nodes = [parse_node(t) for t in ns.node]
    if not nodes:
        raise ContainerUsageError("no --node given; expected e.g. --node simulator --node uvpdw_controller")
    sims = sum(n.exe == SIMULATOR for n in nodes)
    if sims > 1:
        raise ContainerUsageError(f"--node simulator given {sims} times; expected at most one simulator")
    if _renames_every_node(ros):
        raise ContainerUsageError(
            "a process-wide '-r __node:=NAME' would give every node that name; "
            "rename each node in its own --node '... --ros-args -r __node:=NAME'"
        )
    return nodes, ros


HELP = (__doc__ or "").strip() + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv if argv is None else argv)
    if help_requested(args):
        print(HELP, end="")
        return EXIT_OK
    try:
        entries, ros = parse_args(args[1:])
    except ContainerUsageError as exc:
        print(f"container: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:
        with RosSession([args[0] if args else "container", *ros]) as stop:
            return _run(entries, stop)
    except RosArgumentsError as exc:
        print(f"container: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


def _build(entries: list[NodeEntry]) -> tuple[SimulatorNode | None, list[ControllerNode], list[Node]]:
    sim: SimulatorNode | None = None
    built: list[Node] = []
    controllers: list[ControllerNode] = []
    try:
        # The simulator first: the controllers' state subscriptions go on its command thread.
        for entry in sorted(entries, key=lambda e: e.exe != SIMULATOR):
            try:
                if entry.exe == SIMULATOR:
                    sim = SimulatorNode(cli_args=entry.ros_args)
                    built.append(sim)
                else:
                    port = sim.port if sim is not None else None
                    ctrl = CONTROLLERS[entry.exe](state_port=port, cli_args=entry.ros_args)
                    controllers.append(ctrl)
                    built.append(ctrl)
            except (ConfigError, ControlError) as exc:  # a parameter refused, with its reason
                raise NodeStartError(entry, exc, invalid_arguments=False) from exc
            except Exception as exc:  # rcl refused the node's own --ros-args (an RCLError)
                raise NodeStartError(entry, exc, invalid_arguments=True) from exc
    except BaseException:
        _destroy(sim, built)
        raise
    return sim, controllers, built


def _destroy(sim: SimulatorNode | None, nodes: list[Node]) -> None:
    if sim is not None:
        sim.port.close()  # its thread serves the controllers' subscriptions too: first
    for node in reversed(nodes):
        node.destroy_node()  # type: ignore[no-untyped-call]


def _run(entries: list[NodeEntry], stop: StopRequest) -> int:
    try:
        sim, controllers, nodes = _build(entries)
    except NodeStartError as exc:
        print(f"container: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    try:

        def until() -> bool:
            return (sim is not None and sim.should_exit()) or any(c.fatal is not None for c in controllers)

        spin(nodes[0], stop, until=until, on_stop=sim.port.close if sim else None, others=nodes[1:])
        if sim is not None and sim.port.error is not None:
            print(f"container: the simulator's command thread failed: {sim.port.error!r}", file=sys.stderr)
            return EXIT_FATAL
        return EXIT_FATAL if any(c.fatal is not None for c in controllers) else EXIT_OK
    finally:
        _destroy(sim, nodes)  # only after the executor stopped (ros_runtime)


if __name__ == "__main__":
    sys.exit(main())
