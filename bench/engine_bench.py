"""Compiled-engine benchmark (issue 10): the numba engine against the pure-Python engine it
replaced (commit 2019f3b, extracted with `git archive` into a temporary directory and run from
there) and, when pydrake is installed in the venv, Drake's CompassGait.

Reports, in one run so the ratios are measured under the same load:
* heel strikes per second of a 200 x 200 `walker basin` around the default gait (UVPDW, R = 0.5,
  theta1 in [-0.40, -0.22], dtheta2 in [0.5, 1.2], 40 steps a cell, all
  cores), whole process, against the pure-Python engine's in-process rate on one core;
* whole-process wall time of `walker simulate --steps 300` and `--steps 3000` (passive gait,
  slope 0.0525 rad, point feet), compiled and pure Python (medians);
* the in-process cost per heel strike of both engines (median of 5 runs of 300 steps);
* Drake's CompassGait stepping the same passive gait (in-process rate, and whole processes of 300
  and 3000 steps), if `import pydrake` works; otherwise it says so.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_COMMIT = "2019f3b"  # the last commit with the pure-Python engine
PASSIVE = (-0.27127461799231717, 0.27127461799231717, 1.0928668105488477, 0.3761345933977209)
UVPDW = (-0.3001310130093143, 0.3001310130093143, 1.1185826004828414, 0.8408012079056443)

IN_PROCESS = """
import statistics, sys, time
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
runs, cpus = [], []
for _ in range(5):
    t0, c0 = time.perf_counter(), time.process_time()
    recs, fail = simulate(model, law.torque_flagged, st, 300)
    runs.append((time.perf_counter() - t0) / len(recs))
    cpus.append((time.process_time() - c0) / len(recs))
print(statistics.median(runs), statistics.median(cpus))
"""

DRAKE = """
import sys, time
from pydrake.examples import CompassGait
from pydrake.systems.analysis import Simulator
steps = int(sys.argv[1])
plant = CompassGait()  # Table I's masses and legs; slope 0.0525 rad by default
ctx = plant.CreateDefaultContext()
state = ctx.get_mutable_continuous_state_vector()
state.SetFromVector([0.0, 0.0, 0.4, -2.0])
ctx.SetAccuracy(1e-6)  # the default integrator (RK3) at accuracy 1e-6
sim = Simulator(plant, ctx)
sim.Initialize()
period = 0.7344606213968882
t0, c0 = time.perf_counter(), time.process_time()
sim.AdvanceTo(steps * period)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def _env(pythonpath: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(pythonpath))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def _wall(cmd: list[str], env: dict[str, str], runs: int, cwd: Path) -> tuple[float, float]:
    """Median wall time and median CPU time (user + system) of whole processes."""
    walls, cpus = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        before = os.times()
        subprocess.run(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True, env=env, cwd=cwd
        )
        after = os.times()
        walls.append(time.perf_counter() - t0)
        cpus.append(
            after.children_user - before.children_user + after.children_system - before.children_system
        )
    return statistics.median(walls), statistics.median(cpus)


def _per_step(pythonpath: Path, args: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds per heel strike in process; cwd = the tree, so it is the one imported."""
    out = subprocess.run(
        [sys.executable, "-c", IN_PROCESS, *args],
        capture_output=True,
        text=True,
        check=True,
        env=_env(pythonpath),
        cwd=pythonpath,
    )
    wall, cpu = out.stdout.split()
    return float(wall), float(cpu)


def _simulate_cmd(steps: int) -> list[str]:
    cmd = [sys.executable, "-m", "walker_analysis.cli", "simulate", "--steps", str(steps), "--feet", "flat"]
    return [*cmd, "--controller", "passive", "--slope", "0.0525", "--initial", *map(str, PASSIVE), "--json"]


def _drake() -> dict[str, float] | None:
    probe = subprocess.run(
        [sys.executable, "-c", "import pydrake.examples"], capture_output=True, check=False
    )
    if probe.returncode != 0:
        return None
    out: dict[str, float] = {}
    for steps in (300, 3000):
        r = subprocess.run(
            [sys.executable, "-c", DRAKE, str(steps)], capture_output=True, text=True, check=True
        )
        wall_s, cpu_s = r.stdout.split()
        out[f"in_process_{steps}"], out[f"in_process_cpu_{steps}"] = float(wall_s), float(cpu_s)
        wall, cpu = _wall(
            [sys.executable, "-c", DRAKE, str(steps)], dict(os.environ), 3, Path(tempfile.gettempdir())
        )
        out[f"whole_{steps}"], out[f"whole_cpu_{steps}"] = wall, cpu
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        pure = Path(tmp) / "pure"
        pure.mkdir()
        archive = subprocess.run(
            [
                "git",
                "-C",
                str(ROOT),
                "archive",
                PURE_COMMIT,
                "walker_sim",
                "walker_control",
                "walker_analysis",
            ],
            capture_output=True,
            check=True,
        )
        subprocess.run(["tar", "-x", "-C", str(pure)], input=archive.stdout, check=True)
        # --- per heel strike, in process ---------------------------------------------------------
        gaits = {
            "passive, point feet, slope 0.0525": ["flat", "0", "0.0525", "passive", *map(str, PASSIVE)],
            "UVPDW, R = 0.5, phi = 0.01": ["semicircular", "0.5", "0", "uvpdw", *map(str, UVPDW)],
        }
        pure_cpu = {}
        for name, args in gaits.items():
            (cw, cc), (pw, pc) = _per_step(ROOT, args), _per_step(pure, args)
            pure_cpu[name] = pc
            print(
                f"one heel strike in process, {name}: compiled {cw * 1e6:.1f} us wall "
                f"({cc * 1e6:.1f} us CPU), pure Python {pw * 1e6:.0f} us wall ({pc * 1e6:.0f} us CPU): "
                f"x{pc / cc:.0f} in CPU"
            )
        uvpdw_pure = pure_cpu["UVPDW, R = 0.5, phi = 0.01"]
        # --- the basin, whole process -------------------------------------------------------------
        out_dir = Path(tmp) / "basin"
        cmd = [sys.executable, "-m", "walker_analysis.cli", "basin", "--x", "theta1:-0.40:-0.22:200"]
        cmd += [
            "--y",
            "dtheta2:0.5:1.2:200",
            "--steps",
            "40",
            "--no-progress",
            "--json",
            "--out",
            str(out_dir),
        ]
        t0, before = time.perf_counter(), os.times()
        res = subprocess.run(cmd, capture_output=True, text=True, check=True, env=_env(ROOT), cwd=ROOT)
        wall, after = time.perf_counter() - t0, os.times()
        cpu = after.children_user - before.children_user + after.children_system - before.children_system
        summary = json.loads(res.stdout)
        rate = summary["heel_strikes"] / wall
        cpu_rate = summary["heel_strikes"] / cpu
        print(
            f"200 x 200 basin, 40 steps a cell, {summary['workers']} workers: {summary['heel_strikes']} "
            f"heel strikes in {wall:.1f} s whole process ({summary['converged']} converged, "
            f"{summary['fell']} fell, {summary['undecided']} undecided): {rate:,.0f} heel strikes/s; "
            f"pure Python in process, one core, CPU time {1 / uvpdw_pure:,.0f}/s (x{rate * uvpdw_pure:.0f}); "
            f"per CPU second (all processes, {cpu:.1f} s CPU) {cpu_rate:,.0f} heel strikes"
        )
        # --- walker simulate, whole process ------------------------------------------------------
        for steps, runs in ((300, 5), (3000, 3)):
            cw, cc = _wall(_simulate_cmd(steps), _env(ROOT), runs, ROOT)
            pw, pc = _wall(_simulate_cmd(steps), _env(pure), max(1, runs - 2), pure)
            print(
                f"walker simulate --steps {steps}, whole process: compiled {cw:.2f} s wall ({cc:.2f} s CPU), "
                f"pure Python {pw:.2f} s wall ({pc:.2f} s CPU)"
            )
        # --- Drake -----------------------------------------------------------------------------
        drake = _drake()
        if drake is None:
            print("Drake: pydrake is not importable in this venv (pip install drake only for this bench)")
        else:
            print(
                f"Drake CompassGait (RK3, accuracy 1e-6), passive slope 0.0525: in process "
                f"{300 / drake['in_process_300']:,.0f} heel strikes/s wall, "
                f"{300 / drake['in_process_cpu_300']:,.0f} per CPU second; whole process 300 steps "
                f"{drake['whole_300']:.2f} s ({drake['whole_cpu_300']:.2f} s CPU), 3000 steps "
                f"{drake['whole_3000']:.2f} s ({drake['whole_cpu_3000']:.2f} s CPU); basin rate / Drake "
                f"x{rate * drake['in_process_300'] / 300:.0f} (wall), per CPU second "
                f"x{cpu_rate * drake['in_process_cpu_300'] / 300:.0f}"
            )


if __name__ == "__main__":
    main()
