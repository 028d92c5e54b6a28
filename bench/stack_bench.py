"""Benchmark of the full ROS 2 stack (simulator + controller + analysis + recorder), as
`walker bringup` runs it.

* lockstep: real-time factor at 500 Hz = sim seconds / wall seconds from the first tick to the end
  of --duration (target >= 5, issue 10); CPU time per tick of every node (utime + stime of the
  whole process from /proc/<pid>/stat over the middle 60 % of the run: less load-sensitive than
  the real-time factor on a shared machine); time spent at the ack gate's acknowledgement points;
* realtime: tick lateness (wall time a tick ran after it was due) p50/p99, and command latency
  (joint_states k published -> the active controller's command for stamp k received) p50/p99
  (target p99 < 2 ms), from the simulator's own measurements (its `finished` status event).

Each figure is the median over --repeats runs, each run in a fresh Python process. The stack is
run as `walker bringup` runs it (lockstep: simulator and controller composed in one process;
realtime: one process per node); --separate: one process per node in both (`walker bringup
--no-compose`); --compare: lockstep runs of both, alternating, for an A/B on a shared machine.
Usage:

    python bench/stack_bench.py [--repeats 3] [--duration 10] [--no-record] [--no-analysis]
                                [--lockstep-only | --realtime-only] [--separate | --compare] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.proc_cpu import CpuSampler
from walker_analysis import bringup
from walker_analysis.bringup_plan import CONTAINER, processes
from walker_analysis.bringup_run import NATIVE_STACKS_VARIABLE

STEADY = (0.2, 0.8)  # per-tick CPU is measured over this part of the run's wall time


def run_once(
    mode: str, duration: float, record: bool, analysis: bool, compose: bool | None = None
) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="stack_bench_") as tmp:
        argv = ["--mode", mode, "--duration", repr(duration), "--quiet"]
        if record:
            argv += ["--record", str(Path(tmp) / "bag")]
        if not analysis:
            argv.append("--no-analysis")
        if compose is not None:  # else bringup's default: composed in lockstep, not in realtime
            argv.append("--compose" if compose else "--no-compose")
        args = bringup.build_parser().parse_args(argv)
        plan = bringup.make_plan(args)
        specs = [spec for spec, _ in processes(plan, None)]
        names = [n.name for n in specs]
        # The simulator's process: the simulator alone, or the container holding it.
        sim = next(n.name for n in specs if n.exe in ("simulator", CONTAINER))
        markers = {sim: "--node simulator "} if plan.compose else {}
        log = Path(tmp) / "bringup.log"
        with CpuSampler(names, markers=markers) as cpu, open(log, "w") as quiet:
            rc, state = bringup.run_plan(plan, args, out=quiet)
        if rc != 0 or state.finished is None:
            tail = "".join(log.read_text().splitlines(keepends=True)[-10:])
            raise RuntimeError(f"{mode} run failed (exit code {rc}); bringup said:\n{tail}")
        f = state.finished
        # The simulator exits right after its last tick (and a flush): its run is the wall_time
        # before it was last seen; per-tick CPU over the middle of that span.
        end = cpu.last_seen.get(sim, 0.0)
        start = end - f["wall_time"]
        t0, t1 = start + STEADY[0] * f["wall_time"], start + STEADY[1] * f["wall_time"]
        ticks = f["ticks"] * (STEADY[1] - STEADY[0])
        per_tick = {}
        for name in names:
            used = cpu.cpu_between(name, t0, t1)
            per_tick[name] = None if used is None or ticks <= 0 else used / ticks * 1e6
        return {
            "cpu_us_per_tick": per_tick,
            "nodes": names,
            "compose": plan.compose,
            "rtf": f["rtf"],
            "wall_time": f["wall_time"],
            "ticks": f["ticks"],
            "late_ticks": f["late_ticks"],
            "lateness_ms": f["lateness_ms"],
            "command_latency_ms": f["command_latency_ms"],
            "rejected": sum(f["rejected"].values()),
            "watchdog": f["watchdog"],
            "ack_s": f.get("ack_blocked_s", 0.0) + f.get("ack_wait_total_s", 0.0),
        }


def run_isolated(
    mode: str, duration: float, record: bool, analysis: bool, compose: bool | None = None
) -> dict[str, Any]:
    """run_once in a fresh Python process: a second bringup participant in one process sometimes
    missed every status event of a composed stack (a fresh process never did)."""
    spec = json.dumps([mode, duration, record, analysis, compose])
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--one-run", spec],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"{mode} run failed:\n{proc.stdout[-2000:]}{proc.stderr[-30000:]}")
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def median(runs: list[dict[str, Any]], key: str, sub: str | None = None) -> float:
    values = [r[key][sub] if sub else r[key] for r in runs if r[key] is not None]
    return float(statistics.median(values)) if values else float("nan")


def print_lockstep(lock: list[dict[str, Any]]) -> None:
    print(
        f"lockstep  real-time factor      {median(lock, 'rtf'):6.2f} x   (target >= 5; runs: "
        + ", ".join(f"{r['rtf']:.2f}" for r in lock)
        + ")"
    )
    for name in lock[0]["nodes"]:
        us = [r["cpu_us_per_tick"][name] for r in lock if r["cpu_us_per_tick"].get(name) is not None]
        if us:
            print(f"lockstep  CPU per tick {name:18s} {statistics.median(us):6.0f} us")
    ack, wall = median(lock, "ack_s"), median(lock, "wall_time")
    print(f"lockstep  at ack points        {ack:6.3f} s of {wall:.2f} s wall")
    print(f"lockstep  command latency p50  {median(lock, 'command_latency_ms', 'p50'):6.3f} ms")
    print(f"lockstep  command latency p99  {median(lock, 'command_latency_ms', 'p99'):6.3f} ms")


def compare(repeats: int, duration: float, record: bool, analysis: bool, as_json: bool) -> int:
    """Lockstep, separate processes and composed alternating (separate first), then both medians."""
    runs: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    loads: list[float] = []
    for _ in range(repeats):
        for compose in (False, True):
            loads.append(os.getloadavg()[0])
            runs[compose].append(run_isolated("lockstep", duration, record, analysis, compose))
    for compose in (False, True):
        how = "composed (simulator + controller in one process)" if compose else "one process per node"
        print(f"{how}: {', '.join(runs[compose][0]['nodes'])} (500 Hz, medians of {repeats} runs)")
        print_lockstep(runs[compose])
    print(f"load average (1 min) before each run: {', '.join(f'{x:.1f}' for x in loads)}; {load()}")
    if as_json:
        print(json.dumps({"separate": runs[False], "composed": runs[True]}, indent=2))
    return 0


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (5 min {five:.1f})"


def main(argv: list[str] | None = None) -> int:
    # a node that hangs at its end (1 realtime run in 748 here) leaves its native stacks too
    os.environ.setdefault(NATIVE_STACKS_VARIABLE, "1")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--duration", type=float, default=10.0, help="sim seconds per lockstep run")
    p.add_argument("--realtime-duration", type=float, default=6.0, help="seconds per realtime run")
    p.add_argument("--no-record", action="store_true", help="leave the recorder out")
    p.add_argument("--no-analysis", action="store_true", help="leave the analysis node out")
    p.add_argument("--lockstep-only", action="store_true", help="skip the realtime runs")
    p.add_argument("--realtime-only", action="store_true", help="skip the lockstep runs")
    p.add_argument("--json", action="store_true", help="print the raw runs as JSON too")
    p.add_argument(
        "--separate",
        action="store_true",
        help="one process per node (walker bringup --no-compose); default: as walker bringup runs "
        "them (lockstep composed, realtime not)",
    )
    p.add_argument(
        "--compare",
        action="store_true",
        help="lockstep runs one process per node and composed, alternating (A/B on a shared machine)",
    )
    p.add_argument("--one-run", default=None, help=argparse.SUPPRESS)  # run_isolated's child
    args = p.parse_args(argv)
    if args.one_run is not None:
        mode, duration, record, analysis, compose = json.loads(args.one_run)
        print(json.dumps(run_once(mode, float(duration), bool(record), bool(analysis), compose)))
        return 0
    os.environ.setdefault("ROS_DOMAIN_ID", "99")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    record, analysis = not args.no_record, not args.no_analysis
    if args.compare:
        return compare(args.repeats, args.duration, record, analysis, args.json)
    lock = (
        []
        if args.realtime_only
        else [
            run_isolated("lockstep", args.duration, record, analysis, False if args.separate else None)
            for _ in range(args.repeats)
        ]
    )
    real = (
        []
        if args.lockstep_only
        else [
            run_isolated(
                "realtime", args.realtime_duration, record, analysis, False if args.separate else None
            )
            for _ in range(args.repeats)
        ]
    )
    runs = lock or real
    print(f"stack: {', '.join(runs[0]['nodes'])} (500 Hz, medians of {args.repeats} runs; {load()})")
    if lock:
        print_lockstep(lock)
    if args.json:
        print(json.dumps({"lockstep": lock, "realtime": real}, indent=2))
    if not real:
        return 0
    print(f"realtime  tick lateness  p50   {median(real, 'lateness_ms', 'p50'):6.3f} ms")
    print(f"realtime  tick lateness  p99   {median(real, 'lateness_ms', 'p99'):6.3f} ms")
    print(f"realtime  command latency p50  {median(real, 'command_latency_ms', 'p50'):6.3f} ms")
    print(
        f"realtime  command latency p99  {median(real, 'command_latency_ms', 'p99'):6.3f} ms   (target < 2)"
    )
    print(f"realtime  late ticks           {median(real, 'late_ticks'):6.0f} of {median(real, 'ticks'):.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
