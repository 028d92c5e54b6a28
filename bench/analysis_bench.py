"""Analysis benchmark (issue 4).

* ``walker analyze BAG --json`` of a 60 s, 500 Hz bag (30 001 joint states, plus com_pose and
  heel_strike topics): whole-process wall time, median of 5 runs. Target < 2 s.
* a 16-point mu sweep (CTR, flat feet, phi = 0.02, mu = 2.5..10) on all cores: whole-process
  wall time, median of 3 runs. Target < 10 s on 2 cores.
* the analysis node's own cost per joint state (callback body, rclpy receive excluded) at the
  default publish_every = 10, median of 5 runs of 5000 samples; for the real-time-factor budget.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from walker_analysis.limit_cycle import find_limit_cycle  # noqa: E402
from walker_analysis.run_bag import write_run_bag  # noqa: E402
from walker_analysis.sampled_run import simulate_samples  # noqa: E402
from walker_control.laws import make_law  # noqa: E402
from walker_sim.model import WalkerModel  # noqa: E402
from walker_sim.parameters import WalkerParameters  # noqa: E402


def _stats(walls: list[float], unit: float = 1.0, fmt: str = ".2f", name: str = "s") -> str:
    med, lo, hi = statistics.median(walls) * unit, min(walls) * unit, max(walls) * unit
    return f"median {med:{fmt}} {name} (min {lo:{fmt}}, max {hi:{fmt}})"


def _wall(cmd: list[str], runs: int) -> list[float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, stdout=subprocess.DEVNULL, check=True, env=env)
        out.append(time.perf_counter() - t0)
    return out


def bench_analyze(tmp: Path) -> None:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    cycle = find_limit_cycle(model, law.torque_flagged)
    assert cycle.fixed_point is not None
    run = simulate_samples(model, law.torque_flagged, cycle.fixed_point, 60.0, 500.0)
    bag = write_run_bag(run, tmp / "bag60s")
    size = sum(p.stat().st_size for p in bag.iterdir())
    walls = _wall([sys.executable, "-m", "walker_analysis.cli", "analyze", str(bag), "--json"], 5)
    print(f"walker analyze, 60 s at 500 Hz ({len(run.samples)} joint states, {size / 1e6:.1f} MB bag):")
    print(f"  {_stats(walls)}; target < 2 s")


def bench_sweep(tmp: Path) -> None:
    cmd = [sys.executable, "-m", "walker_analysis.cli", "sweep", "--param", "mu", "--values", "2.5:10:0.5"]
    cmd += ["--feet", "flat", "--phi", "0.02", "--out", str(tmp / "sweep"), "--no-progress"]
    walls = _wall(cmd, 3)
    print(f"walker sweep, 16 mu values on {os.cpu_count()} cores (CTR, flat feet, phi = 0.02):")
    print(f"  {_stats(walls)}; target < 10 s")


def bench_node() -> None:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "92")
    import json

    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from walker_analysis.nodes.analysis_node import AnalysisNode

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    cycle = find_limit_cycle(model, law.torque_flagged)
    assert cycle.fixed_point is not None
    s = simulate_samples(model, law.torque_flagged, cycle.fixed_point, 10.0, 500.0).samples
    msgs = []
    for k in range(len(s)):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(round(float(s.t[k]) * 1e9), 1_000_000_000)
        m.name = ["stance_ankle", "hip"]
        m.position = [float(s.theta1[k]), float(s.theta_h[k])]
        m.velocity = [float(s.dtheta1[k]), float(s.dtheta_h[k])]
        m.effort = [float(s.u1[k]), float(s.u2[k])]
        msgs.append(m)
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        per = []
        for _ in range(5):
            node = AnalysisNode(context=ctx)
            node.log.set_level(30)  # no INFO line per node
            node._on_model(String(data=json.dumps(model.params.to_dict())))
            t0 = time.perf_counter()
            for m in msgs:
                node._on_joint_state(m)
            per.append((time.perf_counter() - t0) / len(msgs))
            node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    print(f"analysis node cost per joint state (publish_every 10, markers 20 Hz, {len(msgs)} samples):")
    print(f"  {_stats(per, 1e6, '.0f', 'us')} (callback body; rclpy's receive not included)")


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        bench_analyze(Path(d))
        bench_sweep(Path(d))
    bench_node()


if __name__ == "__main__":
    main()
