"""``walker bringup``'s plan: which processes with which ROS arguments, from the flags.

:func:`make_plan` checks every flag (``UsageError``) before anything is started; :func:`node_argv`
is one node's command line. ``walker_analysis.bringup`` is the command, ``bringup_run`` starts and
watches the plan's processes.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
from dataclasses import dataclass, field
from typing import Any

from walker_analysis import executables
from walker_analysis.param_rules import namespace_problem

BRINGUP_NODE = "walker_bringup"


@dataclass
class NodeSpec:
    name: str  # node name (inside the namespace)
    exe: str  # executable of the package
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class Plan:
    nodes: list[NodeSpec]
    controllers: list[str]  # node names, the first one active
    swap_to: str | None
    namespace: str
    params_file: str | None
    notes: list[str] = field(default_factory=list)
    push: tuple[float, float, float] | None = None  # (sim time, P_x, P_z)
    compose: bool = False  # the simulator and the controllers in one process (executable container)

    def simulator(self) -> NodeSpec:
        return next(n for n in self.nodes if n.exe == "simulator")


class UsageError(ValueError):
    pass


def _node_rule(flag: str, parameter: str, check: Any, value: Any) -> None:
    """Apply a node's own validator to what a flag passes on; its reason, with the flag's name."""
    from walker_sim.sim_config import ConfigError

    try:
        check(value)
    except ConfigError as exc:
        raise UsageError(str(exc).replace(f"{parameter}=", f"{flag}=", 1)) from None


def check_node_flags(args: argparse.Namespace) -> None:
    """Check what bringup passes to the nodes with the nodes' own validators (the same bounds and
    reasons), before anything is started: a bad value refused by a node would leave a half-started
    stack (and an empty bag)."""
    from walker_analysis.recorder_params import validate_parameter as recorder_rule
    from walker_sim.sim_config import check_dynamic, check_rate, check_startup_timeout

    why = namespace_problem(args.namespace)
    if why is not None:
        raise UsageError(
            f"--namespace {args.namespace!r} is invalid ({why}): expected an absolute ROS namespace "
            "of letters, digits and '_' (e.g. /walker)"
        )
    _node_rule("--duration", "duration", lambda v: check_dynamic("duration", v), float(args.duration))
    if args.rate is not None:
        _node_rule("--rate", "rate", check_rate, float(args.rate))
    _node_rule("--startup-timeout", "startup_timeout", check_startup_timeout, float(args.startup_timeout))
    if args.record is not None:
        reason = recorder_rule("output", args.record)
        if reason is not None:
            raise UsageError(f"--record {args.record!r}: {reason.replace('-p output:=', '--record ')}")


# The gain flags and the gain each sets: --phi/--mu on every controller of the run, --swap-phi/
# --swap-mu on the one swapped in.
GAIN_FLAGS = (("--phi", "phi"), ("--mu", "mu"), ("--swap-phi", "phi"), ("--swap-mu", "mu"))


def check_gain_flags(args: argparse.Namespace, laws: list[str]) -> None:
    """Refuse a gain flag that no controller of the run (``laws``: every law it starts or swaps
    to) reads, as walker gait and simulate refuse it (model_args.gain_refusal): the run would walk
    on other gains than asked (dropped here, or passed on to a controller that has no such
    parameter, which ignores an override it did not declare)."""
    from walker_analysis.model_args import gain_refusal

    for flag, gain in GAIN_FLAGS:
        if getattr(args, flag[2:].replace("-", "_"), None) is not None:
            why = gain_refusal(flag, gain, laws)
            if why is not None:
                raise UsageError(why)


def make_plan(args: argparse.Namespace, available: Any = executables.available) -> Plan:
    """The nodes to start; checks the flags (UsageError) before anything is started."""
    from walker_control.errors import ControlError
    from walker_control.laws import make_law
    from walker_sim.errors import ParameterError
    from walker_sim.model import WalkerModel
    from walker_sim.parameters import Feet, WalkerParameters

    check_node_flags(args)
    if args.params_file is not None and not os.path.isfile(args.params_file):
        raise UsageError(f"--params-file {args.params_file}: no such file")
    sim: dict[str, Any] = {}
    if args.feet is not None:
        sim["feet"] = args.feet
    radius = args.radius
    if radius is None and args.feet == "flat":
        radius = 0.0
    for key, value in (("radius", radius), ("slope", args.slope), ("rate", args.rate)):
        if value is not None:
            sim[key] = float(value)
    if args.mode is not None:
        sim["mode"] = args.mode
    # Every controller of the run is --controller's law (the swap's, <law>_controller_b, too).
    check_gain_flags(args, [args.controller])
    gains: dict[str, Any] = {}
    if args.phi is not None:
        gains["phi"] = float(args.phi)
    if args.mu is not None:
        gains["mu"] = float(args.mu)
    # The simulator starts on the limit cycle of the controller's gait.
    sim["initial_gait.law"] = args.controller
    if args.phi is not None:
        sim["initial_gait.phi"] = float(args.phi)
    if args.mu is not None:
        sim["initial_gait.mu"] = float(args.mu)
    sim["duration"] = float(args.duration)
    if args.params_file is None:
        # Without a params file every value is known here: check them before starting anything.
        try:
            params = WalkerParameters(
                feet=Feet.parse(args.feet or "semicircular"),
                radius=0.5 if radius is None else radius,
                slope=args.slope or 0.0,
            )
            model = WalkerModel(params)
            phi = 0.01 if args.phi is None else args.phi
            mu = 2.5 if args.mu is None else args.mu
            make_law(args.controller, model, phi=phi, mu=mu)
            if args.swap_phi is not None or args.swap_mu is not None:
                make_law(
                    args.controller,
                    model,
                    phi=phi if args.swap_phi is None else args.swap_phi,
                    mu=mu if args.swap_mu is None else args.swap_mu,
                )
        except (ParameterError, ControlError) as exc:
            raise UsageError(str(exc)) from None
    first = f"{args.controller}_controller"
    nodes = [NodeSpec(first, f"{args.controller}_controller", gains)]
    controllers = [first]
    swap_to = None
    if args.swap_at is not None or args.swap_phi is not None or args.swap_mu is not None:
        if args.swap_at is None:
            raise UsageError("--swap-phi/--swap-mu need --swap-at SECONDS")
        if args.swap_phi is None and args.swap_mu is None:
            raise UsageError("--swap-at needs --swap-phi and/or --swap-mu (the gains swapped in)")
        swap_gains = dict(gains)
        if args.swap_phi is not None:
            swap_gains["phi"] = float(args.swap_phi)
        if args.swap_mu is not None:
            swap_gains["mu"] = float(args.swap_mu)
        swap_to = f"{first}_b"
        # bringup follows sim time through the status events: 10 per wall second make the swap
        # land within a fraction of a step of --swap-at (mid-stride, not at the next heel strike).
        sim["stats_period"] = 0.1
        nodes.append(NodeSpec(swap_to, f"{args.controller}_controller", swap_gains))
        controllers.append(swap_to)
    notes: list[str] = []
    waits = [BRINGUP_NODE, *controllers]
    if not args.no_analysis:
        if available("analysis"):
            nodes.append(NodeSpec("analysis", "analysis"))
            waits.append("analysis")
        else:
            notes.append("analysis node not available: not started")
    if args.record is not None:
        if not available("recorder"):
            raise UsageError("--record: the recorder node is not available in this build")
        nodes.append(NodeSpec("recorder", "recorder", {"output": str(args.record)}))
        waits.append("recorder")
        sim["wait_for_recorders"] = ["recorder"]  # it records every command, from tick 0's answer
    if args.foxglove_port is not None and not args.foxglove:
        raise UsageError("--foxglove-port needs --foxglove")
    if args.foxglove:
        if not available("foxglove_bridge"):
            raise UsageError("--foxglove: the foxglove_bridge node is not available in this build")
        bridge: dict[str, Any] = {}
        if args.foxglove_port is not None:
            if not 0 <= args.foxglove_port <= 65535:
                raise UsageError(f"--foxglove-port {args.foxglove_port}: expected a TCP port, 0 to 65535")
            bridge["port"] = int(args.foxglove_port)
        nodes.append(NodeSpec("foxglove_bridge", "foxglove_bridge", bridge))
    sim["controller"] = first
    sim["controllers"] = controllers
    sim["wait_for_nodes"] = waits
    sim["startup_timeout"] = float(args.startup_timeout)
    push = _disturbance_plan(args, sim)
    nodes.append(NodeSpec("simulator", "simulator", sim))
    # Lockstep composes by default; realtime does not (the pacer and the controller would share
    # one interpreter: 227 against 37 late ticks of 3000, bench/stack_bench.py, 2026-12-20).
    compose = getattr(args, "compose", None)
    if compose is None:
        compose = args.mode != "realtime"
    compose = bool(compose)
    if compose and not available("container"):
        raise UsageError("--compose: the container executable is not available in this build")
    return Plan(nodes, controllers, swap_to, args.namespace, args.params_file, notes, push, compose)


def _disturbance_plan(args: argparse.Namespace, sim: dict[str, Any]) -> tuple[float, float, float] | None:
    """Checks the disturbance flags; puts the terrain and max_push into the simulator's parameters."""
    from walker_sim.disturbances import MAX_PUSH

    push = None
    if (args.push_at is None) != (args.push_impulse is None):
        raise UsageError("--push-at SIM_SECONDS and --push-impulse NS go together (the push's time and size)")
    if args.push_at is None and args.push_normal != 0.0:
        raise UsageError("--push-normal needs --push-at and --push-impulse")
    if args.push_at is not None:
        if args.push_at < 0.0 or (args.duration > 0.0 and args.push_at >= args.duration):
            end = f"{args.duration:g}" if args.duration > 0.0 else "inf"
            raise UsageError(f"--push-at={args.push_at:g}: expected sim seconds in [0, {end}) (--duration)")
        size = math.hypot(args.push_impulse, args.push_normal)
        if size > MAX_PUSH:
            raise UsageError(
                f"--push-impulse/--push-normal: |P| = {size:g} N s: expected at most {MAX_PUSH:g} N s"
            )
        sim["max_push"] = max(50.0, float(size))
        push = (float(args.push_at), float(args.push_impulse), float(args.push_normal))
    leg = 1.0  # the default model's l = a + b (bringup has no --a/--b)
    if args.terrain_sigma is not None:
        if args.step_down:
            raise UsageError("--terrain-sigma and --step-down: expected one of them (random, or given steps)")
        if not 0.0 < args.terrain_sigma < leg / 6.0:
            raise UsageError(
                f"--terrain-sigma={args.terrain_sigma:g}: expected a number in (0, {leg / 6:g}) m"
            )
        sim["terrain_sigma"] = float(args.terrain_sigma)
    if args.terrain_seed is not None:
        if args.terrain_sigma is None:
            raise UsageError("--terrain-seed needs --terrain-sigma M")
        if not 0 <= args.terrain_seed < 2**63:
            raise UsageError(f"--terrain-seed={args.terrain_seed}: expected an integer in [0, 2**63)")
        sim["terrain_seed"] = int(args.terrain_seed)
    if args.step_down:
        from walker_analysis.disturbance_args import parse_step
        from walker_analysis.model_args import UsageError as ArgsError

        heights: dict[int, float] = {}
        for text in args.step_down:
            try:
                index, h = parse_step(text, 100_000, leg)
            except ArgsError as exc:
                raise UsageError(str(exc).replace("; --steps 100000", "")) from None
            if index in heights:
                raise UsageError(f"--step-down: heel strike {index + 1} is given twice")
            heights[index] = h
        sim["terrain"] = [heights.get(i, 0.0) for i in range(max(heights) + 1)]
    return push


def _own_args(spec: NodeSpec) -> list[str]:
    """A node's own ROS arguments: its name and its parameters."""
    ros = ["-r", f"__node:={spec.name}"]
    for k, v in spec.params.items():
        ros += ["-p", f"{k}:={executables.ros_value(v)}"]
    return ros


def _shared_args(plan: Plan, log_level: str | None) -> list[str]:
    ros = ["-r", f"__ns:={plan.namespace}"]
    if plan.params_file:
        ros += ["--params-file", plan.params_file]
    if log_level:
        ros += ["--log-level", log_level]
    return ros


def node_argv(spec: NodeSpec, plan: Plan, log_level: str | None) -> list[str]:
    return executables.command(spec.exe, ["--ros-args", *_shared_args(plan, log_level), *_own_args(spec)])


CONTAINER = "container"


def processes(plan: Plan, log_level: str | None) -> list[tuple[NodeSpec, list[str]]]:
    """The processes to start: (what to call it, argv). With ``plan.compose`` the simulator and the
    controllers are one ``container`` process, named ``simulator+<controllers>``, started where the
    simulator was (last)."""
    if not plan.compose:
        return [(spec, node_argv(spec, plan, log_level)) for spec in plan.nodes]
    # the simulator first, then the controllers in the plan's order
    inside = sorted(
        (n for n in plan.nodes if n.exe == "simulator" or n.name in plan.controllers),
        key=lambda n: n.exe != "simulator",
    )
    out: list[tuple[NodeSpec, list[str]]] = []
    for spec in plan.nodes:
        if spec.exe == "simulator":
            argv: list[str] = []
            for each in inside:
                argv += ["--node", shlex.join([each.exe, "--ros-args", *_own_args(each)])]
            argv += ["--ros-args", *_shared_args(plan, log_level)]
            name = "+".join(n.name for n in inside)
            out.append((NodeSpec(name, CONTAINER), executables.command(CONTAINER, argv)))
        elif spec not in inside:
            out.append((spec, node_argv(spec, plan, log_level)))
    return out
