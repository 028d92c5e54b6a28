"""`walker demo` (what `make demo` runs): the paper's headline results, then the ROS 2 stack.

1. The UVPDW gait with semicircular feet (R = 0.5 m, phi = 0.01 rad, Fig. 8): specific resistance
   equals tan(phi) (Eq. 27).
2. CTR on flat feet (phi = 0.02 rad): mu = 8 walks faster than mu = 2.5 (Sec. III-B).
3. Unless --offline: a ~20 s (sim time) lockstep bringup of the whole stack that swaps UVPDW
   phi 0.01 -> 0.02 halfway, records a bag and prints the per-step table.
4. Then a GIF of that run next to the bag (``<bag>.gif``, played at DEMO_SPEED x), path printed.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path

from walker_analysis.gait_cli import gait_summary
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.model_args import finite_float
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

# The demo's animation: the whole run at twice real time, 20 fps, 640 px (a 10 s GIF for 20 s).
DEMO_SPEED = 2.0
DEMO_FPS = 20.0
DEMO_WIDTH = 640


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("demo", help="the paper's headline gaits, then a recorded bringup with a swap")
    p.add_argument("--offline", action="store_true", help="only the offline gaits (no ROS 2 stack)")
    p.add_argument(
        "--duration", type=finite_float, default=20.0, help="bringup length in sim seconds (as bringup's)"
    )
    p.add_argument(
        "--record", default=None, help="bag directory to create (default: a new one under ./bags/)"
    )
    p.set_defaults(func=run)


def _row(label: str, s: dict[str, object]) -> str:
    if not s["converged"]:
        return f"  {label:<34} no gait: {s['reason']}"
    return (
        f"  {label:<34} T = {s['period']:.4f} s  L = {s['step_length']:.4f} m  v = {s['speed']:.4f} m/s  "
        f"SR = {s['specific_resistance']:.5f}  {'stable' if s['stable'] else 'unstable'}"
    )


def offline_gaits(echo: Callable[[str], None] = print) -> None:
    echo("UVPDW, semicircular feet (Fig. 8): hip torque only, Eq. (23)")
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01)
    s = gait_summary(model, find_limit_cycle(model, law.torque_flagged))
    echo(_row("R = 0.5 m, phi = 0.01 rad", s))
    echo("  (specific resistance = tan(phi) = 0.01000, Eq. 27)")
    echo("CTR formula, flat feet, phi = 0.02 rad (Fig. 3-5): Eq. (12)")
    flat = WalkerModel(WalkerParameters(feet=Feet.FLAT, radius=0.0))
    speeds = {}
    for mu in (2.5, 8.0):
        s = gait_summary(flat, find_limit_cycle(flat, make_law("ctr", flat, phi=0.02, mu=mu).torque_flagged))
        speeds[mu] = s["speed"]
        echo(_row(f"mu = {mu:g}", s))
    if all(isinstance(v, float) for v in speeds.values()):
        echo(f"  mu = 8 walks {100.0 * (speeds[8.0] / speeds[2.5] - 1.0):.1f} % faster than mu = 2.5")


def run(args: argparse.Namespace) -> int:
    online = not args.offline and importlib.util.find_spec("walker_analysis.bringup") is not None
    record = (
        args.record if args.record is not None else str(Path("bags") / time.strftime("demo-%Y%m%d-%H%M%S"))
    )
    if online:
        # the bringup's flags checked as bringup checks them, before the offline part runs
        bringup = importlib.import_module("walker_analysis.bringup")
        try:
            bringup.check_demo(duration=args.duration, record=record)
        except bringup.UsageError as exc:
            print(f"walker demo: error: {exc}", file=sys.stderr)
            return 2
    offline_gaits()
    if args.offline:
        return 0
    if not online:
        print("(the ROS 2 bringup is not available in this build)")
        return 0
    code = int(bringup.demo(duration=args.duration, record=record))
    if code == 0 or Path(record).is_dir():
        animation = animate_run(Path(record))
        if animation is not None:
            print(f"animation of the run: {animation}")
        elif code == 0:
            code = 1
    return code


def animate_run(bag: Path) -> Path | None:
    """Write ``<bag>.gif`` beside the bag; None (with the reason on stderr) if it cannot."""
    from walker_analysis.animate.cli import Progress, write_animation
    from walker_analysis.animate.errors import AnimateError
    from walker_analysis.animate.sources import track_from_bag
    from walker_analysis.bag.errors import BagError
    from walker_analysis.model_args import UsageError

    out = bag.with_name(bag.name + ".gif")
    bar: Progress | None = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        bar = bar or Progress(total, sys.stderr.isatty())
        bar.update(done)

    try:
        track = track_from_bag(bag)
        write_animation(track, out, fps=DEMO_FPS, speed=DEMO_SPEED, width=DEMO_WIDTH, progress=progress)
    except (AnimateError, BagError, UsageError) as exc:
        print(f"walker demo: no animation: {exc}", file=sys.stderr)
        return None
    return out
