"""``walker bringup``: the whole ROS 2 stack as separate processes, like a launch file would.

Starts, in namespace ``/walker`` (``--namespace``): the controller(s), ``analysis``, ``recorder``
(with ``--record DIR``) and last the ``simulator``, which waits until every one of them (and this
process's own ``walker_bringup`` node) is connected before its first tick. Then it prints one
progress line per step, swaps controllers at ``--swap-at`` (a second controller of the same law,
named ``<law>_controller_b``, runs with ``--swap-phi``/``--swap-mu`` from the start and is selected
on ``select_controller``), and stops everything with SIGINT when the simulator reports that
``--duration`` seconds of SIM time are done, when the walker falls, or on Ctrl-C (the recorder
is stopped last, so the bag is finalized with everything in it). Finally it prints the per-step
table (period, step length, speed, specific resistance), from the simulator's heel_strike events.

ROS_AUTOMATIC_DISCOVERY_RANGE is set to LOCALHOST unless the user set it. Exit codes: 0 done,
1 a node died or did not start, 2 invalid arguments, 3 the walker fell.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from walker_analysis import executables
from walker_analysis.model_args import finite_float
from walker_sim.ros_runtime import FLUSH_TIMEOUT

EXIT_OK, EXIT_DIED, EXIT_USAGE, EXIT_FELL = 0, 1, 2, 3
LAWS = ("passive", "vpdw", "ctr", "uvpdw")
FEET = ("flat", "semicircular", "virtual_flat")
BRINGUP_NODE = "walker_bringup"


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
        help="the ground beyond heel strike STEP (from 0) is H lower [m] (repeatable)",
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


# --- the plan: which processes with which arguments -------------------------------------------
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

    def simulator(self) -> NodeSpec:
        return next(n for n in self.nodes if n.exe == "simulator")


class UsageError(ValueError):
    pass


def _ros_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_ros_value(x) for x in v) + "]"
    return str(v)


def make_plan(args: argparse.Namespace, available: Any = executables.available) -> Plan:
    """The nodes to start; checks the flags (UsageError) before anything is started."""
    from walker_control.errors import ControlError
    from walker_control.laws import make_law
    from walker_sim.errors import ParameterError
    from walker_sim.model import WalkerModel
    from walker_sim.parameters import Feet, WalkerParameters

    if args.duration < 0 or not math.isfinite(args.duration):
        raise UsageError(f"--duration={args.duration}: expected seconds of sim time >= 0")
    if args.rate is not None and not 0.0 < args.rate <= 10000.0:
        raise UsageError(f"--rate={args.rate}: expected a tick rate in (0, 10000] Hz")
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
    gains: dict[str, Any] = {}
    if args.phi is not None and args.controller in ("vpdw", "ctr", "uvpdw"):
        gains["phi"] = float(args.phi)
    if args.mu is not None and args.controller == "ctr":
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
    if args.record:
        if not available("recorder"):
            raise UsageError("--record: the recorder node is not available in this build")
        nodes.append(NodeSpec("recorder", "recorder", {"output": str(args.record)}))
        waits.append("recorder")
    sim["controller"] = first
    sim["controllers"] = controllers
    sim["wait_for_nodes"] = waits
    sim["startup_timeout"] = float(args.startup_timeout)
    push = _disturbance_plan(args, sim)
    nodes.append(NodeSpec("simulator", "simulator", sim))
    return Plan(nodes, controllers, swap_to, args.namespace, args.params_file, notes, push)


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
                raise UsageError(str(exc).replace("--steps 100000", "heel strikes 0..99999")) from None
            if index in heights:
                raise UsageError(f"--step-down: heel strike {index} is given twice")
            heights[index] = h
        sim["terrain"] = [heights.get(i, 0.0) for i in range(max(heights) + 1)]
    return push


def node_argv(spec: NodeSpec, plan: Plan, log_level: str | None) -> list[str]:
    ros = ["--ros-args", "-r", f"__ns:={plan.namespace}", "-r", f"__node:={spec.name}"]
    if plan.params_file:
        ros += ["--params-file", plan.params_file]
    for k, v in spec.params.items():
        ros += ["-p", f"{k}:={_ros_value(v)}"]
    if log_level:
        ros += ["--log-level", log_level]
    return executables.command(spec.exe, ros)


# --- running -----------------------------------------------------------------------------------
@dataclass
class Child:
    spec: NodeSpec
    proc: subprocess.Popen[bytes]
    stopping: bool = False


@dataclass
class RunState:
    started: bool = False
    finished: dict[str, Any] | None = None
    fall: dict[str, Any] | None = None
    strikes: list[dict[str, Any]] = field(default_factory=list)
    swapped: bool = False
    swap_sent_at: float | None = None
    sim_time: float = 0.0
    model: dict[str, Any] | None = None
    events: list[dict[str, Any]] = field(default_factory=list)
    analysis_steps: list[dict[str, Any]] = field(default_factory=list)  # analysis/steps records
    push_sent: bool = False


def _stop(children: list[Child], out: TextIO, timeout: float = 15.0) -> None:
    """SIGINT in order (simulator first, recorder last); escalate to SIGTERM/SIGKILL if needed."""
    rank = {"simulator": 0, "recorder": 2}
    order = sorted(children, key=lambda c: rank.get(c.spec.exe, 1))
    for i, c in enumerate(order):
        if c.proc.poll() is None:
            c.stopping = True
            c.proc.send_signal(signal.SIGINT)
        # Each rank flushes its last messages (ros_runtime.flush_publishers) while the ranks after
        # it, the recorder last, still take them.
        nxt = order[i + 1] if i + 1 < len(order) else None
        if nxt is not None and rank.get(nxt.spec.exe, 1) != rank.get(c.spec.exe, 1):
            for d in order[: i + 1]:
                _wait(d, FLUSH_TIMEOUT + 2.0)
    for c in order:
        if not _wait(c, timeout):
            print(f"bringup: {c.spec.name} ignored SIGINT for {timeout:g} s: terminating", file=out)
            c.proc.terminate()
            if not _wait(c, 5.0):
                c.proc.kill()
                c.proc.wait()


def _wait(c: Child, timeout: float) -> bool:
    try:
        c.proc.wait(timeout=timeout)
        return True
    except subprocess.TimeoutExpired:
        return False


def run_plan(plan: Plan, args: argparse.Namespace, out: TextIO = sys.stdout) -> tuple[int, RunState]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from walker_sim.ros_contract import latched_qos, stream_qos

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env = executables.child_env()
    state = RunState()
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Node(BRINGUP_NODE, namespace=plan.namespace, context=context)
    select_pub = node.create_publisher(String, "select_controller", stream_qos(10))
    from geometry_msgs.msg import Vector3Stamped

    push_pub = node.create_publisher(Vector3Stamped, "push", stream_qos(10))

    def on_status(msg: String) -> None:
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        kind = ev.get("event")
        if isinstance(ev.get("time"), int | float):
            state.sim_time = float(ev["time"])
        if kind == "started":
            state.started = True
            print(f"bringup: simulator started ({ev.get('mode')} at {ev.get('rate'):g} Hz)", file=out)
        elif kind == "finished":
            state.finished = ev
        elif kind == "fall":
            state.fall = ev
        elif kind == "push":
            state.events.append(ev)
            imp = ev.get("impulse", [0.0, 0.0])
            print(
                f"bringup: push ({imp[0]:g}, {imp[1]:g}) N s at t = {ev.get('time', 0.0):.3f} s (tick "
                f"{ev.get('tick')}): {ev.get('energy_change', 0.0):+.4g} J",
                file=out,
            )
        elif kind in ("push_rejected", "ground_step_rejected"):
            print(f"bringup: {kind}: {ev.get('reason')}", file=out)
        elif kind in ("controller_swap", "swap_refused", "watchdog", "watchdog_cleared", "reset"):
            state.events.append(ev)
            print(f"bringup: {kind}: {_brief(ev)}", file=out)
            if kind == "controller_swap":
                state.swapped = True

    def on_strike(msg: String) -> None:
        try:
            ev = json.loads(msg.data)
        except ValueError:
            return
        state.strikes.append(ev)
        state.sim_time = float(ev.get("time", state.sim_time))
        if not args.quiet:
            v = ev.get("speed")
            print(
                f"  t = {ev['time']:8.3f} s  step {len(state.strikes):4d}  x = {ev.get('com_x', 0.0):7.3f} m"
                f"  v = {v if v is None else round(v, 4)} m/s  [{ev.get('controller', '')}]",
                file=out,
                flush=True,
            )

    def on_model(msg: String) -> None:
        with contextlib.suppress(ValueError):
            state.model = json.loads(msg.data)

    node.create_subscription(String, "status", on_status, stream_qos(100))
    node.create_subscription(String, "heel_strike", on_strike, stream_qos(1000))

    def on_analysis_step(msg: String) -> None:
        try:
            rec = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(rec, dict):
            state.analysis_steps.append(rec)

    node.create_subscription(String, "model_description", on_model, latched_qos())
    node.create_subscription(String, "analysis/steps", on_analysis_step, stream_qos(100))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    children: list[Child] = []
    log_level = None if args.verbose else "warn"
    rc = EXIT_OK
    interrupted = False
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for note in plan.notes:
            print(f"bringup: {note}", file=out)
        for spec in plan.nodes:
            argv = node_argv(spec, plan, log_level)
            proc = subprocess.Popen(argv, env=env, start_new_session=True)
            children.append(Child(spec, proc))
        names = ", ".join(c.spec.name for c in children)
        print(f"bringup: started {names} in {plan.namespace}; waiting for discovery", file=out, flush=True)
        t0 = time.monotonic()
        while True:
            executor.spin_once(timeout_sec=0.05)
            dead = [c for c in children if c.proc.poll() is not None and not c.stopping]
            sim_done = [c for c in dead if c.spec.exe == "simulator" and c.proc.returncode == 0]
            if sim_done and state.finished is None:
                # At --duration the simulator flushes and exits 0 on its own: its 'finished' event
                # was acknowledged before it exited, so it is here or arrives within a spin.
                end = time.monotonic() + 2.0
                while state.finished is None and time.monotonic() < end:
                    executor.spin_once(timeout_sec=0.05)
            if state.finished is not None:
                for c in sim_done:
                    c.stopping = True
                dead = [c for c in dead if c not in sim_done]
            if dead:
                for c in dead:
                    print(f"bringup: node {c.spec.name} died (exit code {c.proc.returncode})", file=out)
                rc = EXIT_DIED
                break
            if state.fall is not None:
                ev = state.fall
                print(
                    f"bringup: the walker FELL at t = {ev.get('time', 0.0):.3f} s: {ev.get('reason')}",
                    file=out,
                )
                rc = EXIT_FELL
                break
            if state.finished is not None:
                break
            if not state.started and time.monotonic() - t0 > args.startup_timeout + 30.0:
                print("bringup: the simulator did not start in time", file=out)
                rc = EXIT_DIED
                break
            if plan.push is not None and not state.push_sent and push_pub.get_subscription_count() > 0:
                # sent as soon as the simulator subscribes (before its first tick, in lockstep):
                # it waits in the simulator's queue for the first tick stamped at or after it
                msg = Vector3Stamped()
                ns = round(plan.push[0] * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
                msg.header.frame_id = "world"
                msg.vector.x, msg.vector.z = plan.push[1], plan.push[2]
                push_pub.publish(msg)
                state.push_sent = True
            if (
                plan.swap_to is not None
                and args.swap_at is not None
                and state.swap_sent_at is None
                and state.sim_time >= args.swap_at
            ):
                select_pub.publish(String(data=plan.swap_to))
                state.swap_sent_at = state.sim_time
                print(f"bringup: selecting {plan.swap_to} at t ~ {state.sim_time:.3f} s", file=out)
    except KeyboardInterrupt:
        interrupted = True
        print("\nbringup: Ctrl-C: stopping the nodes", file=out)
    finally:
        signal.signal(signal.SIGINT, previous)
        _stop(children, out)
        # A little more spinning collects the last events before the node goes away.
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown(context=context)  # type: ignore[attr-defined]
    for c in children:
        code = c.proc.returncode
        if c.stopping and code not in (0, -signal.SIGINT, 130) and rc == EXIT_OK:
            print(f"bringup: node {c.spec.name} exited with code {code} while stopping", file=out)
            rc = EXIT_DIED
    if interrupted and rc == EXIT_OK:
        rc = EXIT_OK
    if state.finished is not None:
        f = state.finished
        rtf = f.get("rtf")
        print(
            f"bringup: done: {f.get('time', 0.0):.3f} s of sim time in {f.get('wall_time', 0.0):.2f} s "
            f"({rtf:.2f}x real time)"
            if isinstance(rtf, float)
            else "bringup: done",
            file=out,
        )
    return rc, state


def _brief(ev: dict[str, Any]) -> str:
    keys = ("from", "to", "controller", "reason", "time")
    return ", ".join(
        f"{k}={ev[k]:.3f}" if isinstance(ev[k], float) else f"{k}={ev[k]}" for k in keys if k in ev
    )


# --- the per-step table --------------------------------------------------------------------------
def step_rows(strikes: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per completed step, from the simulator's heel_strike events."""
    rows = []
    for i, ev in enumerate(strikes):
        if ev.get("first_step") or ev.get("period") is None:
            continue
        rows.append(
            {
                "step": i + 1,
                "t_end": ev["time"],
                "period": ev["period"],
                "step_length": ev["step_length"],
                "speed": ev["speed"],
                "specific_resistance": ev["specific_resistance"],
                "controller": ev.get("controller", ""),
            }
        )
    return rows


def analysis_rows(
    records: Sequence[dict[str, Any]], strikes: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Rows from the analysis node's ``analysis/steps`` records (walker_analysis.steps), with the
    controller of the heel strike that ended each step."""
    ends = [(float(ev["time"]), str(ev.get("controller", ""))) for ev in strikes if "time" in ev]
    rows = []
    for i, rec in enumerate(records):
        try:
            t_end = float(rec["t_start"]) + float(rec["period"])
        except (KeyError, TypeError, ValueError):
            continue
        ctl = next((c for t, c in ends if abs(t - t_end) < 1e-3), "")
        rows.append(
            {
                "step": i + 1,
                "t_end": t_end,
                "period": rec.get("period"),
                "step_length": rec.get("step_length"),
                "speed": rec.get("speed"),
                "specific_resistance": rec.get("specific_resistance"),
                "controller": ctl,
            }
        )
    return rows


def mark_disturbed(rows: list[dict[str, Any]], strikes: Sequence[dict[str, Any]]) -> list[str]:
    """Label the rows of disturbed steps (from the heel_strike events) and say when each recovered."""
    from walker_analysis.disturbed import disturbance_label, label_for, recovered_after

    marks = [
        (float(ev["time"]), disturbance_label(ev)) for ev in strikes if isinstance(ev.get("time"), float)
    ]
    marks = [m for m in marks if m[1]]
    speeds = [r.get("speed") for r in rows]
    lines, start = [], 0
    for i, row in enumerate(rows):
        row["disturbance"] = label_for(float(row["t_end"]), marks) if marks else ""
        if row["disturbance"]:
            j = recovered_after(speeds, i, start)
            row["recovered_after"] = j
            start = i + j if j is not None else i + 1  # the next baseline (walker_analysis.disturbed)
            after = f"{j} steps" if j is not None else "not within the run"
            lines.append(f"step {row['step']} ({row['disturbance']}): recovered_after {after}")
    return lines


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    def num(v: Any, fmt: str) -> str:
        return format(v, fmt) if isinstance(v, float) else "-"

    lines = [
        f"{'step':>5} {'t_end [s]':>10} {'T [s]':>8} {'L [m]':>8} {'v [m/s]':>8} {'SR':>8}  controller",
    ]
    for r in rows:
        lines.append(
            f"{r['step']:5d} {num(r['t_end'], '10.3f')} {num(r['period'], '8.4f')} "
            f"{num(r['step_length'], '8.4f')} {num(r['speed'], '8.4f')} "
            f"{num(r['specific_resistance'], '8.5f')}  {r['controller']}"
            + (f"  <- {r['disturbance']}" if r.get("disturbance") else "")
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        plan = make_plan(args)
    except UsageError as exc:
        print(f"walker bringup: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    rc, state = run_plan(plan, args)
    rows = analysis_rows(state.analysis_steps, state.strikes)
    source = "the analysis node's analysis/steps (walker_analysis.steps)"
    if not rows:
        rows = step_rows(state.strikes)
        source = "the simulator's heel_strike events"
    recoveries = mark_disturbed(rows, state.strikes)
    if rows:
        print(f"\nper-step table (from {source}; SR = specific resistance, Eq. 24):")
        print(format_table(rows))
        for line in recoveries:
            print(line)
    else:
        print("bringup: no complete step")
    if args.record:
        print(f"bag: {args.record}")
    return rc


def demo(duration: float = 20.0, record: str | None = None) -> int:
    """What `make demo` runs: UVPDW phi 0.01 -> 0.02 halfway, recorded."""
    if record is None:
        record = str(Path("bags") / time.strftime("demo-%Y%m%d-%H%M%S"))
    argv = [
        "--duration",
        repr(float(duration)),
        "--swap-at",
        repr(float(duration) / 2.0),
        "--swap-phi",
        "0.02",
        "--record",
        record,
    ]
    return main(argv)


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
