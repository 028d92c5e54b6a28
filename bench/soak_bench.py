"""Memory over a long lockstep run (issue 9): the RSS of every node of ``walker bringup``.

Starts ``walker bringup`` (lockstep, UVPDW, the analysis node and the recorder writing a bag into
a temporary directory) for ``--minutes`` wall minutes (``make bench``: 30), reads VmRSS from
/proc/<pid>/status of the simulator, the controller (one process, "simulator+controller", when
bringup composes them), the analysis node and the recorder every
``--interval`` s (default 60), and prints per node the RSS at the first sample after start-up,
at the end, and the growth per 1000 steps (steps counted from bringup's live lines: step k ends
with heel strike k). The README quotes the figures.

``python bench/soak_bench.py [--minutes 30] [--interval 60]`` (ROS_DOMAIN_ID from the
environment, else 167; localhost discovery).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NODES = ("simulator", "controller", "analysis", "recorder")
COMPOSED = "simulator+controller"  # the `container` process of a composed (default lockstep) bringup
LIVE = re.compile(r"t =\s*([0-9.]+) s\s+step\s+(\d+)")


def children(pid: int) -> list[int]:
    """Direct children of ``pid`` (from /proc/*/stat's ppid)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.append(int(entry.name))
    return out


def classify(pid: int) -> str | None:
    """Which node a child of bringup is, from its command line."""
    try:
        argv = (Path("/proc") / str(pid) / "cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    args = [a.decode(errors="replace") for a in argv if a]
    # python -m walker_sim.nodes.simulator_node ..., or an ament executable .../simulator
    exe = args[args.index("-m") + 1].rsplit(".", 1)[-1] if "-m" in args[:-1] else Path(args[0]).name
    if exe == "container":
        return COMPOSED
    return next((name for name in NODES if name in exe), None)


def vm_rss_kb(pid: int) -> int | None:
    try:
        for line in (Path("/proc") / str(pid) / "status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


class Progress:
    """The last (sim time, step) of bringup's live lines, read by a thread."""

    def __init__(self, stream: object) -> None:
        self.sim_time = 0.0
        self.step = 0
        self.lines = 0
        self.tail: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: object) -> None:
        for raw in stream:  # type: ignore[attr-defined]
            line = raw.decode(errors="replace") if isinstance(raw, bytes) else str(raw)
            self.tail = [*self.tail[-20:], line.rstrip()]
            m = LIVE.search(line)
            if m:
                self.sim_time, self.step = float(m.group(1)), int(m.group(2))
                self.lines += 1


def soak(minutes: float, interval: float) -> int:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.setdefault("ROS_DOMAIN_ID", "167")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "soak"
        cmd = [sys.executable, "-m", "walker_analysis.bringup", "--duration", "0", "--record", str(bag)]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=ROOT)
        progress = Progress(proc.stdout)
        samples: list[tuple[float, int, dict[str, int]]] = []  # (wall s, steps, node -> kB)
        try:
            t0 = time.monotonic()
            while progress.step < 2:  # started: the walker walks
                if proc.poll() is not None or time.monotonic() - t0 > 120:
                    print(
                        "soak: bringup did not start walking:\n" + "\n".join(progress.tail), file=sys.stderr
                    )
                    return 1
                time.sleep(0.2)
            pids: dict[str, int] = {}
            for child in children(proc.pid):
                name = classify(child)
                if name is not None:
                    pids[name] = child
            expected = (COMPOSED, "analysis", "recorder") if COMPOSED in pids else NODES
            missing = [n for n in expected if n not in pids]
            if missing:
                print(f"soak: nodes not found among bringup's children: {missing}", file=sys.stderr)
                return 1
            start = time.monotonic()
            end = start + minutes * 60.0
            while True:
                now = time.monotonic()
                rss = {n: vm_rss_kb(p) for n, p in pids.items()}
                if any(v is None for v in rss.values()) or proc.poll() is not None:
                    print("soak: a node died:\n" + "\n".join(progress.tail), file=sys.stderr)
                    return 1
                samples.append((now - start, progress.step, {n: int(v or 0) for n, v in rss.items()}))
                line = "  ".join(f"{n} {v / 1024:.1f} MB" for n, v in samples[-1][2].items())
                print(f"  {(now - start) / 60:5.1f} min  step {progress.step:6d}  {line}", flush=True)
                if now >= end:
                    break
                time.sleep(max(0.0, min(interval, end - time.monotonic())))
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    (_w0, _s0, r0), (w1, s1, r1) = samples[0], samples[-1]
    # growth from the end of the warm-up (the first sample at >= 10 % of the run, >= 1 interval)
    warm = next((x for x in samples if x[0] >= max(interval, 0.1 * w1)), samples[0])
    wm, sm, rm = warm
    sim_rate = progress.sim_time / w1 if w1 > 0 else float("nan")
    print(
        f"soak, lockstep bringup with analysis and recorder, {w1 / 60:.1f} min wall, {s1} steps "
        f"(sim/wall ~ {sim_rate:.2f}); growth from {wm / 60:.1f} min (step {sm}) to the end:"
    )
    head = ("node", "start [MB]", f"at {wm / 60:.1f} min", "end [MB]", "growth/1000 steps [kB]")
    print("  " + " ".join(f"{h:>12}" for h in head))
    for n in expected:
        per = (r1[n] - rm[n]) / max(s1 - sm, 1) * 1000.0
        cells = (n, f"{r0[n] / 1024:.1f}", f"{rm[n] / 1024:.1f}", f"{r1[n] / 1024:.1f}", f"{per:.1f}")
        print("  " + " ".join(f"{c:>12}" for c in cells))
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=30.0, help="wall minutes of walking (default 30)")
    p.add_argument("--interval", type=float, default=60.0, help="seconds between RSS samples (default 60)")
    args = p.parse_args()
    if not (args.minutes > 0 and args.interval > 0):
        print("soak: --minutes and --interval must be > 0", file=sys.stderr)
        return 2
    return soak(args.minutes, args.interval)


if __name__ == "__main__":
    sys.exit(main())
