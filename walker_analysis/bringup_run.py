"""``walker bringup``'s run: start the plan's processes, follow the simulator's status and heel
strikes, swap and push as planned, and stop everything in order (the recorder last).
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO

from walker_analysis import executables
from walker_analysis.bringup_plan import BRINGUP_NODE, CONTAINER, NodeSpec, Plan, processes
from walker_analysis.bringup_tables import brief, is_number, step_label
from walker_sim.payloads import finite_number, json_object
from walker_sim.ros_runtime import FLUSH_TIMEOUT, PARENT_VARIABLE, STACKS_SIGNAL

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

EXIT_OK, EXIT_DIED, EXIT_USAGE, EXIT_FELL = 0, 1, 2, 3
STACKS_WAIT = 0.5  # s a node that ignored SIGINT gets to write its stacks before SIGTERM
# Set (to anything but "" or "0"): a node that ignored SIGINT also gets its native stacks taken by
# gdb, when gdb is on PATH, into a file named in the log. For hangs inside C (rcl, Fast DDS), where
# the Python stacks end at the call; opt-in, as attaching a debugger is not for every run.
NATIVE_STACKS_VARIABLE = "WALKER_NATIVE_STACKS"
GDB_TIMEOUT = 60.0  # s for one gdb attach and backtrace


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
    events: list[dict[str, Any]] = field(default_factory=list)
    analysis_steps: list[dict[str, Any]] = field(default_factory=list)  # analysis/steps records
    push_sent: bool = False


def _stop(children: list[Child], out: TextIO, timeout: float = 15.0) -> None:
    """SIGINT in order (simulator first, recorder last); escalate to SIGTERM/SIGKILL if needed."""
    rank = {"simulator": 0, CONTAINER: 0, "recorder": 2}
    order = sorted(children, key=lambda c: rank.get(c.spec.exe, 1))
    # A frozen node (SIGSTOP, Ctrl-Z on its terminal) takes no signal but SIGKILL: it would be killed
    # after the timeout with its last messages unacknowledged (the simulator's flush waits for
    # them) and a recorder's bag unclosed. So every node runs again first, as systemd continues a
    # unit's processes when it stops them; the ones that were frozen are named.
    _continue_stopped(order, out)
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
        done = _wait(c, timeout)
        if not done and _continue_stopped([c], out):  # frozen again while it stopped
            done = _wait(c, timeout)
        if not done:
            # its threads' stacks first, on its stderr (ros_runtime.STACKS_SIGNAL): the evidence
            print(
                f"bringup: {c.spec.name} ignored SIGINT for {timeout:g} s: its threads' stacks are on "
                "stderr (SIGUSR1); terminating",
                file=out,
                flush=True,
            )
            c.proc.send_signal(STACKS_SIGNAL)
            time.sleep(STACKS_WAIT)
            if os.environ.get(NATIVE_STACKS_VARIABLE, "") not in ("", "0"):
                print(f"bringup: {c.spec.name}: {native_stacks(c)}", file=out, flush=True)
            c.proc.terminate()
            if not _wait(c, 5.0):
                c.proc.kill()
                c.proc.wait()


def _bag_hint(c: Child, out: TextIO) -> None:
    """After a recorder died: where its bag is and how to get at what it wrote (a killed writer
    leaves no MCAP footer; every chunk it finished is still there)."""
    bag = c.spec.params.get("output") if c.spec.exe == "recorder" else None
    if bag:
        arg = shlex.quote(str(bag))
        print(
            f"bringup: its bag {bag} may be unclosed: `walker bag info {arg}` checks it, "
            f"`walker bag recover {arg}` makes what it wrote readable",
            file=out,
        )


def is_stopped(pid: int) -> bool:
    """Whether process ``pid`` is in job-control stop (SIGSTOP, SIGTSTP): state T in
    /proc/PID/stat. False where /proc is missing, or for a process that is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return False
    # "pid (comm) state ...": comm may hold spaces and parentheses, so split at the last ")"
    fields = stat[stat.rfind(b")") + 1 :].split()
    return bool(fields) and fields[0] == b"T"


def _continue_stopped(children: list[Child], out: TextIO) -> bool:
    """SIGCONT every running child in job-control stop, each named in the log; whether any was."""
    found = False
    for c in children:
        if c.proc.poll() is None and is_stopped(c.proc.pid):
            found = True
            print(
                f"bringup: {c.spec.name} is stopped (SIGSTOP): continuing it (SIGCONT) so that it "
                "can take its last messages and exit",
                file=out,
                flush=True,
            )
            c.proc.send_signal(signal.SIGCONT)
    return found


def native_stacks(c: Child, gdb: str | None = None) -> str:
    """Every thread's native stack of a running child by gdb (NATIVE_STACKS_VARIABLE), into a
    file: what was written, for the log."""
    gdb = gdb or shutil.which("gdb")
    if gdb is None:
        return f"no native stacks: gdb is not on PATH ({NATIVE_STACKS_VARIABLE} is set)"
    fd, path = tempfile.mkstemp(prefix=f"walker_native_stacks_{c.spec.name}_{c.proc.pid}_", suffix=".txt")
    cmd = [gdb, "-p", str(c.proc.pid), "-batch", "-nx", "-ex", "info threads", "-ex", "thread apply all bt"]
    with os.fdopen(fd, "w") as f:
        try:
            done = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, timeout=GDB_TIMEOUT, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"gdb failed ({exc}); its output so far: {path}"
    if done.returncode != 0:
        return f"gdb exited with code {done.returncode}; its output: {path}"
    with open(path, errors="replace") as f:  # a failed attach still exits 0
        refused = next((line.strip() for line in f if line.startswith("ptrace:")), None)
    if refused is not None:
        return f"gdb could not attach ({refused}); its output: {path}"
    return f"native stacks (gdb): {path}"


def _wait(c: Child, timeout: float) -> bool:
    try:
        c.proc.wait(timeout=timeout)
        return True
    except subprocess.TimeoutExpired:
        return False


def reaches(node: Any, publisher: Any, namespace: str, name: str) -> bool:
    """Whether a one-off message on ``publisher`` reaches node ``name``: its subscription is in the
    graph and every subscription of the topic there is matched to the publisher. (The recorder
    subscribes to every topic, often first: "any subscriber matched" let the push go to it alone.)"""
    infos = node.get_subscriptions_info_by_topic(publisher.topic_name)
    if not any(i.node_name == name and i.node_namespace == namespace for i in infos):
        return False
    return bool(publisher.get_subscription_count() >= len(infos))


def gated_topics(simulator: str, namespace: str) -> dict[str, tuple[QoSProfile, str]]:
    """bringup's subscriptions that count one node's messages only: topic -> (QoS, that node).

    Keep-all, so that a stranger's burst cannot push the owner's messages out of the history
    before they are taken (the keep-last(100) status subscription of before lost the simulator's
    ``finished`` to a burst of 1,200 so: test_bringup_gates.py). analysis/steps is
    transient_local: matched late (1.6 s on a loaded CI host), it still gets every step the
    analysis node's history holds.
    """
    from walker_sim.ros_contract import input_qos, latched_input_qos

    return {
        "status": (input_qos(), simulator),
        "heel_strike": (input_qos(), simulator),
        "analysis/steps": (latched_input_qos(), f"{namespace}/analysis"),
    }


def run_plan(plan: Plan, args: argparse.Namespace, out: TextIO = sys.stdout) -> tuple[int, RunState]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from walker_sim.ros_contract import stream_qos
    from walker_sim.ros_gid_subscription import subscribe_from
    from walker_sim.ros_runtime import StopRequest, use_fastdds_profile

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # The nodes' Fast DDS profile for bringup's own participant too (UDP only): its readers of the
    # status events and steps were the one subscriber of the stack left on a shared-memory port,
    # which a writer's process may mark broken and stop serving (fastdds_profile.xml).
    use_fastdds_profile()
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
        ev = json_object(msg.data)
        if ev is None:
            return
        kind = ev.get("event")
        if is_number(ev.get("time")):
            state.sim_time = float(ev["time"])
        if kind == "started":
            state.started = True
            rate = ev.get("rate")
            rate_text = f" at {rate:g} Hz" if is_number(rate) else ""
            print(f"bringup: simulator started ({ev.get('mode')}{rate_text})", file=out)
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
            print(f"bringup: {kind}: {brief(ev)}", file=out)
            if kind == "controller_swap":
                state.swapped = True

    def on_strike(msg: String) -> None:
        ev = json_object(msg.data)
        if ev is None or not is_number(ev.get("time")):
            return
        state.strikes.append(ev)
        state.sim_time = float(ev["time"])
        if not args.quiet:
            x_m, v = finite_number(ev.get("com_x")), finite_number(ev.get("speed"))
            v_text = None if v is None else round(v, 4)
            print(
                f"  t = {ev['time']:8.3f} s  step {step_label(ev)}  x = {x_m or 0.0:7.3f} m"
                f"  v = {v_text} m/s  [{ev.get('controller', '')}]",
                file=out,
                flush=True,
            )

    # Only the simulator's own status and heel strikes (and the analysis node's steps) count: anyone
    # can publish on these topics, and a stranger's "fall" or "finished" would end the run.
    ns = plan.namespace.rstrip("/")
    sim_node = f"{ns}/{next((n.name for n in plan.nodes if n.exe == 'simulator'), 'simulator')}"
    # what was not handed on, by (topic, publishing node): reported at the end, never silent
    ignored: dict[tuple[str, str], int] = {}

    def counter(topic: str) -> Callable[[str], None]:
        def count(who: str) -> None:
            ignored[(topic, who)] = ignored.get((topic, who), 0) + 1

        return count

    def on_analysis_step(msg: String) -> None:
        rec = json_object(msg.data)
        if rec is not None:
            state.analysis_steps.append(rec)

    callbacks = {"status": on_status, "heel_strike": on_strike, "analysis/steps": on_analysis_step}
    gates = gated_topics(sim_node, ns)
    gated = {
        topic: subscribe_from(node, String, topic, qos, owner, callbacks[topic], counter(topic))
        for topic, (qos, owner) in gates.items()
    }
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    children: list[Child] = []
    log_level = None if args.verbose else "warn"
    rc = EXIT_OK
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    # Ctrl-C (and SIGTERM, or the nodes, each in its own session, would outlive bringup) sets a
    # flag that the loop polls, not a KeyboardInterrupt: one raised inside a __del__ (rclpy's
    # Future.__del__, run by the garbage collector in spin_once) is printed as "Exception ignored"
    # and lost, and bringup then ran on for good (a CI-like run at load 9).
    stop = StopRequest()
    for sig in previous:
        signal.signal(sig, stop)
    try:
        for note in plan.notes:
            print(f"bringup: {note}", file=out)
        # each node in its own session (Ctrl-C reaches bringup alone; it stops them in order), and
        # told to stop when bringup dies, even by SIGKILL (ros_runtime.stop_with_parent)
        env = {**env, PARENT_VARIABLE: str(os.getpid())}
        for spec, argv in processes(plan, log_level):
            proc = subprocess.Popen(argv, env=env, start_new_session=True)
            children.append(Child(spec, proc))
        names = ", ".join(c.spec.name for c in children)
        print(f"bringup: started {names} in {plan.namespace}; waiting for discovery", file=out, flush=True)
        t0 = time.monotonic()
        while not stop.requested:
            executor.spin_once(timeout_sec=0.05)
            dead = [c for c in children if c.proc.poll() is not None and not c.stopping]
            sim_done = [c for c in dead if c.spec.exe in ("simulator", CONTAINER) and c.proc.returncode == 0]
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
                    _bag_hint(c, out)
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
            if (
                plan.push is not None
                and not state.push_sent
                and reaches(node, push_pub, plan.namespace, plan.simulator().name)
            ):
                # sent as soon as the simulator's subscription is matched (before its first tick, in
                # lockstep): it waits in the simulator's queue for the first tick stamped at or after it
                msg = Vector3Stamped()
                push_ns = round(plan.push[0] * 1e9)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(push_ns, 1_000_000_000)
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
        if stop.requested:
            print("\nbringup: Ctrl-C (or SIGTERM): stopping the nodes", file=out)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _stop(children, out)
        # A little more spinning collects the last events before the node goes away.
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        for topic, sub in gated.items():  # still waiting for the graph to place their publisher
            waiting = len(sub.held) if sub.held is not None else 0
            if waiting:
                ignored[(topic, "")] = ignored.get((topic, ""), 0) + waiting
        executor.shutdown()
        node.destroy_node()  # type: ignore[no-untyped-call]
        rclpy.try_shutdown(context=context)  # type: ignore[attr-defined]
    for c in children:
        code = c.proc.returncode
        if c.stopping and code not in (0, -signal.SIGINT, 130) and rc == EXIT_OK:
            print(f"bringup: node {c.spec.name} exited with code {code} while stopping", file=out)
            _bag_hint(c, out)
            rc = EXIT_DIED
    for (topic, who), n in sorted(ignored.items()):
        owner = gates[topic][1]
        source = f"from {who}" if who else "from publishers this process's graph never placed"
        print(f"bringup: ignored {n} message(s) on {topic} {source} (only {owner}'s count)", file=out)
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
