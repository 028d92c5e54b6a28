"""Compiled-engine benchmark (issue 10): the engine (ahead-of-time module, and its JIT fallback)
against the pure-Python engine it replaced (commit 2019f3b, extracted with `git archive` into a
temporary directory and run from there) and Drake's CompassGait, all measured in this one run.

Drake is pydrake (`pip install drake==1.51.1` into the venv, for this bench only; not a
requirement): without it the Drake rows say so and the rest runs. It steps the passive gait its
CompassGait models (Table I masses and legs, point feet, slope 0.0525 rad) with its default
integrator (RK3) at accuracy 1e-6, in process, on one thread.

Reported (medians of ``--runs`` runs, 3 by default, with the load average before and after; the
machine is shared, so the CPU times are the figures to compare, and wall rates are measured
interleaved with Drake's so both see the same load):
* heel strikes per second of a 200 x 200 ``walker basin`` of the passive point-foot gait (the gait
  Drake steps), 40 steps a cell, default workers (the CPU count), whole process, wall and CPU
  (all processes), against Drake's in-process single-thread rate of the same gait; the same for
  the UVPDW gait on round feet (2x costlier per step, no Drake model);
* the in-process cost per heel strike: the compiled kernel alone (walker_sim.engine.walking.walk),
  ``walker_sim.hybrid.simulate`` (records included), the pure-Python engine, Drake;
* whole-process CPU of ``walker simulate --steps 300`` and ``--steps 3000`` (passive gait):
  ahead-of-time module, JIT (WALKER_ENGINE=jit, cached), pure Python, Drake;
* for reading the Drake ratios: how far Drake's heel-strike times at accuracy 1e-6 (the rows
  above) and 1e-9 lie from its own at 1e-12 over 40 steps, and its CPU per heel strike at each
  (this project's engine locates them to better than 1e-9 s: test_engine_regression.py).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_COMMIT = "2019f3b"  # the last commit with the pure-Python engine
PASSIVE = (-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
UVPDW = (-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)
PERIOD = 0.7344606213968882  # of the passive gait, s

IN_PROCESS = """
import statistics, sys, time
import numpy as np
from walker_control.laws import make_law
from walker_sim.hybrid import simulate
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters
from walker_sim.state import WalkerState
feet, radius, slope = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
law, start = sys.argv[4], sys.argv[5:]
model = WalkerModel(WalkerParameters(feet=Feet.parse(feet), radius=radius, slope=slope))
law = make_law(law, model, phi=0.01)
st = WalkerState(*map(float, start))
simulate(model, law.torque_flagged, st, 5)
api, kernel = [], []
for _ in range(5):
    c0 = time.process_time()
    recs, fail = simulate(model, law.torque_flagged, st, 300)
    api.append((time.process_time() - c0) / len(recs))
try:
    from walker_sim.engine import walking
    from walker_sim.hybrid import engine_params
except ImportError:  # the pure-Python engine
    kernel = [float("nan")]
else:
    p = engine_params(model, law.torque_flagged)
    rows, fail = np.empty((1000, walking.STEP_SIZE)), np.empty(walking.STEP_SIZE)
    y0, no_push, level = np.array(st), np.zeros((0, 4)), np.zeros(0)
    for _ in range(5):
        c0 = time.process_time()
        done, code = walking.walk(p, y0, 1000, no_push, level, rows, fail)
        kernel.append((time.process_time() - c0) / done)
print(statistics.median(api), statistics.median(kernel))
"""

# pydrake.systems first: `from pydrake.examples import CompassGait` alone fails to initialize
DRAKE = """
import sys, time
from pydrake.systems.analysis import Simulator
from pydrake.examples import CompassGait
steps, period = int(sys.argv[1]), float(sys.argv[2])
accuracy = float(sys.argv[3]) if len(sys.argv) > 3 else 1e-6
plant = CompassGait()  # Table I's masses and legs; slope 0.0525 rad by default
ctx = plant.CreateDefaultContext()
ctx.get_mutable_continuous_state_vector().SetFromVector([0.0, 0.0, 0.4, -2.0])
ctx.SetAccuracy(accuracy)  # the default integrator (RK3), accuracy 1e-6 unless asked
sim = Simulator(plant, ctx)
sim.Initialize()
t0, c0 = time.perf_counter(), time.process_time()
sim.AdvanceTo(steps * period)
print(time.perf_counter() - t0, time.process_time() - c0)
"""

BASINS = {
    # the gait Drake steps: passive, point feet, slope 0.0525 rad
    "passive": [
        *("--feet", "flat", "--controller", "passive", "--slope", "0.0525"),
        *("--x", "theta1:-0.36:-0.18:200", "--y", "dtheta2:0.0:0.75:200"),
    ],
    # the same map at --rtol 1e-8 (each heel strike within 1e-9 s of the default's; the same
    # outcome in every cell: test_basin.py)
    "passive --rtol 1e-8": [
        *("--feet", "flat", "--controller", "passive", "--slope", "0.0525", "--rtol", "1e-8"),
        *("--x", "theta1:-0.36:-0.18:200", "--y", "dtheta2:0.0:0.75:200"),
    ],
    # the default gait: UVPDW, R = 0.5, phi = 0.01
    "uvpdw": ["--x", "theta1:-0.40:-0.22:200", "--y", "dtheta2:0.5:1.2:200"],
}


def _env(pythonpath: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "WALKER_ENGINE"}
    env["PYTHONPATH"] = str(pythonpath)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.update(extra)
    return env


def _load() -> str:
    return "load average " + " ".join(f"{v:.1f}" for v in os.getloadavg())


def _timed(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, str]:
    """(wall, CPU of the process and its children, stdout) of one whole process."""
    t0, before = time.perf_counter(), os.times()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=cwd)
    wall, after = time.perf_counter() - t0, os.times()
    cpu = after.children_user - before.children_user + after.children_system - before.children_system
    return wall, cpu, out.stdout


def _median_process(cmd: list[str], env: dict[str, str], runs: int, cwd: Path) -> tuple[float, float]:
    walls, cpus = [], []
    for _ in range(runs):
        wall, cpu, _ = _timed(cmd, env, cwd)
        walls.append(wall)
        cpus.append(cpu)
    return statistics.median(walls), statistics.median(cpus)


def _per_step(pythonpath: Path, args: list[str]) -> tuple[float, float]:
    """(simulate, kernel) CPU seconds per heel strike in process; cwd = the tree imported."""
    out = subprocess.run(
        [sys.executable, "-c", IN_PROCESS, *args],
        capture_output=True,
        text=True,
        check=True,
        env=_env(pythonpath),
        cwd=pythonpath,
    )
    api, kernel = out.stdout.split()
    return float(api), float(kernel)


def _simulate_cmd(steps: int) -> list[str]:
    cmd = [sys.executable, "-m", "walker_analysis.cli", "simulate", "--steps", str(steps), "--feet", "flat"]
    return [*cmd, "--controller", "passive", "--slope", "0.0525", "--initial", *map(str, PASSIVE), "--json"]


# Drake's heel-strike times: a monitor sees the step after each impact (the discrete and
# abstract state change there); the times of 40 strikes at each accuracy, and the CPU they took.
DRAKE_STRIKES = """
import json, sys
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus
from pydrake.examples import CompassGait
steps, period = int(sys.argv[1]), float(sys.argv[2])
out = {}
for accuracy in map(float, sys.argv[3:]):
    plant = CompassGait()
    ctx = plant.CreateDefaultContext()
    ctx.get_mutable_continuous_state_vector().SetFromVector([0.0, 0.0, 0.4, -2.0])
    ctx.SetAccuracy(accuracy)
    sim = Simulator(plant, ctx)
    times, last = [], [None]
    def monitor(c):
        key = (c.get_abstract_state(0).get_value(), tuple(c.get_discrete_state_vector().CopyToVector()))
        if last[0] is not None and key != last[0]:
            times.append(c.get_time())
        last[0] = key
        return EventStatus.Succeeded()
    sim.set_monitor(monitor)
    sim.Initialize()
    sim.AdvanceTo((steps + 0.5) * period)
    out[repr(accuracy)] = times
print(json.dumps(out))
"""


def _drake_strike_accuracy(runs: int) -> str:
    """Drake's heel-strike time error at accuracy 1e-6 and 1e-9 against its own heel strikes at
    1e-12 (one run with a monitor), and its CPU per strike at each (medians of ``runs`` runs of
    1000 steps without the monitor, which costs as much as the step)."""
    accuracies = ("1e-06", "1e-09", "1e-12")
    r = subprocess.run(
        [sys.executable, "-c", DRAKE_STRIKES, "40", str(PERIOD), *accuracies],
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    times: dict[str, list[float]] = json.loads(r.stdout)
    ref = times["1e-12"]
    parts = []
    for a in accuracies[:-1]:
        n = min(len(times[a]), len(ref))
        err = max(abs(x - y) for x, y in zip(times[a][:n], ref[:n], strict=True)) if n else float("nan")
        cpu = _med([_drake_in_process(1000, float(a))[1] for _ in range(runs)])
        parts.append(
            f"accuracy {float(a):g}: {len(times[a])} strikes within {err:.1e} s of accuracy 1e-12's, "
            f"{cpu * 1e6:.0f} us CPU each"
        )
    return "Drake's heel-strike times over 40 steps: " + "; ".join(parts)


def _has_drake() -> bool:
    probe = subprocess.run(
        [sys.executable, "-c", "import pydrake.systems.analysis, pydrake.examples"],
        capture_output=True,
        check=False,
        cwd=tempfile.gettempdir(),
    )
    return probe.returncode == 0


def _drake_in_process(steps: int, accuracy: float = 1e-6) -> tuple[float, float]:
    """Drake's (wall, CPU) seconds per heel strike, in process, one thread."""
    r = subprocess.run(
        [sys.executable, "-c", DRAKE, str(steps), str(PERIOD), repr(accuracy)],
        capture_output=True,
        text=True,
        check=True,
        cwd=tempfile.gettempdir(),
    )
    wall, cpu = map(float, r.stdout.split())
    return wall / steps, cpu / steps


def _basin(name: str, out_dir: Path) -> tuple[float, float, dict[str, object]]:
    cmd = [sys.executable, "-m", "walker_analysis.cli", "basin", *BASINS[name], "--steps", "40"]
    cmd += ["--no-progress", "--json", "--out", str(out_dir)]
    wall, cpu, stdout = _timed(cmd, _env(ROOT), ROOT)
    summary: dict[str, object] = json.loads(stdout)
    return wall, cpu, summary


def _med(values: list[float]) -> float:
    return statistics.median(values)


def _pure_tree(tmp: Path) -> Path:
    pure = tmp / "pure"
    pure.mkdir()
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", PURE_COMMIT, "walker_sim", "walker_control", "walker_analysis"],
        capture_output=True,
        check=True,
    )
    subprocess.run(["tar", "-x", "-C", str(pure)], input=archive.stdout, check=True)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(pure)], check=True)  # as for ROOT
    return pure


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="runs of each measurement (median)")
    ap.add_argument("--only", choices=("basin", "steps", "simulate"), help="one part of the bench")
    args = ap.parse_args(argv)
    runs = max(1, args.runs)
    drake = _has_drake()
    # whole-process start-up is measured: with the package's bytecode written, as `make bench`
    # (make pyc) leaves it, whether or not PYTHONDONTWRITEBYTECODE is set
    subprocess.run(
        [sys.executable, "-m", "compileall", "-q", "walker_sim", "walker_analysis", "walker_control"],
        cwd=ROOT,
        check=True,
    )
    now = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"engine bench, {now}, {_load()}, {os.cpu_count()} CPUs")
    if not drake:
        print(
            "Drake: pydrake is not importable in this venv, so its rows are skipped "
            "(`.venv/bin/pip install drake==1.51.1` for this bench only; it is not a requirement)"
        )
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        parts: dict[str, Callable[[], None]] = {
            "basin": lambda: _bench_basins(tmp, runs, drake),
            "steps": lambda: _bench_steps(tmp, runs, drake),
            "simulate": lambda: _bench_simulate(tmp, runs, drake),
        }
        for name, part in parts.items():
            if args.only in (None, name):
                part()
    print(f"done, {_load()}")
    return 0


def _bench_basins(tmp: Path, runs: int, drake: bool) -> None:
    for name in BASINS:
        walls, cpus, rates, cpu_rates, d_walls, d_cpus, d9_walls = [], [], [], [], [], [], []
        summary: dict[str, object] = {}
        for i in range(runs):
            if drake and name.startswith("passive"):  # interleaved: Drake sees the same load
                dw, dc = _drake_in_process(1000)
                d_walls.append(dw)
                d_cpus.append(dc)
                d9_walls.append(_drake_in_process(1000, 1e-9)[0])
            wall, cpu, summary = _basin(name, tmp / f"basin-{name}-{i}")
            strikes = float(summary["heel_strikes"])  # type: ignore[arg-type]
            walls.append(wall)
            cpus.append(cpu)
            rates.append(strikes / wall)
            cpu_rates.append(strikes / cpu)
        line = (
            f"200 x 200 basin, {name} gait, 40 steps a cell, {summary['workers']} workers, whole process: "
            f"{summary['heel_strikes']:,} heel strikes ({summary['converged']} converged, {summary['fell']} "
            f"fell, {summary['undecided']} undecided) in {_med(walls):.2f} s wall, {_med(cpus):.2f} s CPU: "
            f"{_med(rates):,.0f} heel strikes/s wall, {_med(cpu_rates):,.0f} per CPU s"
        )
        if d_walls:
            d_rate, d_cpu_rate = 1 / _med(d_walls), 1 / _med(d_cpus)
            line += (
                f"; Drake in process, one thread, interleaved: {d_rate:,.0f}/s wall, {d_cpu_rate:,.0f} per "
                f"CPU s: basin / Drake x{_med(rates) / d_rate:.1f} wall, x{_med(cpu_rates) / d_cpu_rate:.1f} "
                "per CPU s (target: x50 wall); against Drake at accuracy 1e-9 (heel strikes within "
                f"1e-9 s, as this engine's), {1 / _med(d9_walls):,.0f}/s wall: "
                f"x{_med(rates) * _med(d9_walls):.1f}"
            )
        print(line + f" [{_load()}]", flush=True)


def _bench_steps(tmp: Path, runs: int, drake: bool) -> None:
    pure = _pure_tree(tmp)
    gaits = {
        "passive, point feet, slope 0.0525": ["flat", "0", "0.0525", "passive", *map(str, PASSIVE)],
        "UVPDW, R = 0.5, phi = 0.01": ["semicircular", "0.5", "0", "uvpdw", *map(str, UVPDW)],
    }
    for name, gait in gaits.items():
        api, kernel = zip(*(_per_step(ROOT, gait) for _ in range(runs)), strict=True)
        pure_api = _per_step(pure, gait)[0]
        k_us, api_us = _med(list(kernel)) * 1e6, _med(list(api)) * 1e6
        line = (
            f"one heel strike in process, {name}, CPU: kernel {k_us:.1f} us, simulate() {api_us:.1f} us, "
            f"pure Python {pure_api * 1e6:.0f} us (x{pure_api * 1e6 / api_us:.0f})"
        )
        if drake and name.startswith("passive"):
            d_cpu = _med([_drake_in_process(1000)[1] for _ in range(runs)])
            line += f", Drake {d_cpu * 1e6:.0f} us (kernel x{d_cpu / _med(list(kernel)):.0f})"
        print(line + f" [{_load()}]", flush=True)
    if drake:
        print(_drake_strike_accuracy(runs) + f" [{_load()}]", flush=True)


def _bench_simulate(tmp: Path, runs: int, drake: bool) -> None:
    pure = _pure_tree(tmp) if not (tmp / "pure").exists() else tmp / "pure"
    # the JIT's cache is warm (make venv): its start-up is numba's import and cache load
    jit_env = _env(ROOT, WALKER_ENGINE="jit")
    subprocess.run(_simulate_cmd(3), env=jit_env, cwd=ROOT, check=True, capture_output=True)
    for steps in (300, 3000):
        aot_w, aot_c = _median_process(_simulate_cmd(steps), _env(ROOT), max(runs, 5), ROOT)
        jit_w, jit_c = _median_process(_simulate_cmd(steps), jit_env, runs, ROOT)
        pure_w, pure_c = _median_process(_simulate_cmd(steps), _env(pure), runs, pure)
        line = (
            f"walker simulate --steps {steps}, whole process, CPU (wall): ahead-of-time {aot_c:.2f} s "
            f"({aot_w:.2f}), JIT {jit_c:.2f} s ({jit_w:.2f}), pure Python {pure_c:.2f} s ({pure_w:.2f})"
        )
        if drake:
            cmd = [sys.executable, "-c", DRAKE, str(steps), str(PERIOD)]
            d_w, d_c = _median_process(cmd, dict(os.environ), runs, Path(tempfile.gettempdir()))
            target = 1.0 if steps == 300 else 1 / 3
            line += (
                f", Drake {d_c:.2f} s ({d_w:.2f}): ahead-of-time / Drake {aot_c / d_c:.2f} in CPU "
                f"(target <= {target:.2f})"
            )
        print(line + f" [{_load()}]", flush=True)


if __name__ == "__main__":
    sys.exit(main())
