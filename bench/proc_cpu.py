"""Per-process CPU time of a benchmark's child processes, sampled from /proc/<pid>/stat.

``CpuSampler(names)`` polls the descendants of this process every ``period`` s in a thread and
keeps, per process, the (wall time, utime + stime) samples; ``cpu_between(name, t0, t1)`` is the
CPU seconds that process spent in [t0, t1] (interpolated between samples). Linux only.
"""

from __future__ import annotations

import os
import threading
import time
from bisect import bisect_left
from collections.abc import Sequence

TICKS = os.sysconf("SC_CLK_TCK")


def _stat(pid: int) -> tuple[int, float] | None:
    """(ppid, utime + stime in s) of ``pid``, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return int(fields[1]), (int(fields[11]) + int(fields[12])) / TICKS


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return f.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


class CpuSampler:
    """Samples the CPU time of descendant processes started as ``... --ros-args -r __node:=NAME``."""

    def __init__(
        self, names: Sequence[str], period: float = 0.05, markers: dict[str, str] | None = None
    ) -> None:
        """``markers``: name -> a text in the command line that names a process instead (a
        container of several nodes has no one ``__node:=``); checked before ``names``."""
        self.names = tuple(names)
        self.markers = dict(markers or {})
        self.period = period
        self.series: dict[str, tuple[list[float], list[float]]] = {}
        self.last_seen: dict[str, float] = {}
        self._pids: dict[int, str] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> CpuSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _name(self, pid: int) -> str | None:
        cmd = _cmdline(pid) + " "
        for name, marker in self.markers.items():
            if marker in cmd:
                return name
        for name in self.names:  # matched by the node name bringup gives it
            if f"__node:={name} " in cmd:
                return name
        return None

    def _run(self) -> None:
        me = os.getpid()
        while not self._stop.is_set():
            now = time.perf_counter()
            stats: dict[int, tuple[int, float]] = {}
            for entry in os.listdir("/proc"):
                if entry.isdigit():
                    st = _stat(int(entry))
                    if st is not None:
                        stats[int(entry)] = st
            for pid, (ppid, cpu) in stats.items():
                if ppid != me and not (ppid in stats and stats[ppid][0] == me):
                    continue
                if pid not in self._pids:
                    name = self._name(pid)
                    if name is None:
                        continue
                    self._pids[pid] = name
                name = self._pids[pid]
                ts, cs = self.series.setdefault(name, ([], []))
                ts.append(now)
                cs.append(cpu)
                self.last_seen[name] = now
            self._stop.wait(self.period)

    def cpu_between(self, name: str, t0: float, t1: float) -> float | None:
        if name not in self.series:
            return None
        ts, cs = self.series[name]

        def at(t: float) -> float:
            i = bisect_left(ts, t)
            if i <= 0:
                return cs[0]
            if i >= len(ts):
                return cs[-1]
            f = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
            return cs[i - 1] + f * (cs[i] - cs[i - 1])

        return at(t1) - at(t0)
