"""Benchmark of the full ROS 2 stack (simulator + controller + analysis + recorder), as
`walker bringup` runs it.

* lockstep: real-time factor at 500 Hz = sim seconds / wall seconds from the first tick to the end
  of --duration (target >= 5, issue 10); CPU time per tick of every node (utime + stime of the
  whole process from /proc/<pid>/stat over the middle 60 % of the run: less load-sensitive than
  the real-time factor on a shared machine); time spent at the ack gate's acknowledgement points;
* realtime: tick lateness (wall time a tick ran after it was due) p50/p99, and command latency
  (joint_states k published -> the active controller's command for stamp k received) p50/p99
  (target p99 < 2 ms), from the simulator's own measurements (its `finished` status event).

Each figure is the median over --repeats runs. Usage:

    python bench/stack_bench.py [--repeats 3] [--duration 10] [--no-record] [--no-analysis]
                                [--lockstep-only | --realtime-only] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.proc_cpu import CpuSampler
from walker_analysis import bringup

STEADY = (0.2, 0.8)  # per-tick CPU is measured over this part of the run's wall time


def run_once(mode: str, duration: float, record: bool, analysis: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="stack_bench_") as tmp:
        argv = ["--mode", mode, "--duration", repr(duration), "--quiet"]
        if record:
            argv += ["--record", str(Path(tmp) / "bag")]
        if not analysis:
            argv.append("--no-analysis")
        args = bringup.build_parser().parse_args(argv)
        plan = bringup.make_plan(args)
        names = [n.name for n in plan.nodes]
        with CpuSampler(names) as cpu, open(os.devnull, "w") as quiet:
            rc, state = bringup.run_plan(plan, args, out=quiet)
        if rc != 0 or state.finished is None:
            raise RuntimeError(f"{mode} run failed (exit code {rc})")
        f = state.finished
        # The simulator exits right after its last tick (and a flush): its run is the wall_time
        # before it was last seen; per-tick CPU over the middle of that span.
        end = cpu.last_seen.get("simulator", 0.0)
        start = end - f["wall_time"]
        t0, t1 = start + STEADY[0] * f["wall_time"], start + STEADY[1] * f["wall_time"]
        ticks = f["ticks"] * (STEADY[1] - STEADY[0])
        per_tick = {}
        for name in names:
            used = cpu.cpu_between(name, t0, t1)
            per_tick[name] = None if used is None or ticks <= 0 else used / ticks * 1e6
        return {
            "cpu_us_per_tick": per_tick,
            "nodes": [n.name for n in plan.nodes],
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


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (5 min {five:.1f})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--duration", type=float, default=10.0, help="sim seconds per lockstep run")
    p.add_argument("--realtime-duration", type=float, default=6.0, help="seconds per realtime run")
    p.add_argument("--no-record", action="store_true", help="leave the recorder out")
    p.add_argument("--no-analysis", action="store_true", help="leave the analysis node out")
    p.add_argument("--lockstep-only", action="store_true", help="skip the realtime runs")
    p.add_argument("--realtime-only", action="store_true", help="skip the lockstep runs")
    p.add_argument("--json", action="store_true", help="print the raw runs as JSON too")
    args = p.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", "99")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    record, analysis = not args.no_record, not args.no_analysis
    lock = (
        []
        if args.realtime_only
        else [run_once("lockstep", args.duration, record, analysis) for _ in range(args.repeats)]
    )
    real = (
        []
        if args.lockstep_only
        else [run_once("realtime", args.realtime_duration, record, analysis) for _ in range(args.repeats)]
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
