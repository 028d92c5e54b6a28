"""``walker animate [BAG] --out walk.gif|walk.mp4``: the walker as a moving picture.

From a bag (what the stack recorded) or, without one, from an offline run of the engine with the
model and controller flags of ``walker gait`` (``--duration`` s of sim time from the law's limit
cycle, optionally ``--swap-at T --swap-phi PHI2 [--swap-mu MU2]`` as ``walker bringup`` does, and
the disturbances of ``walker simulate``: ``--push STEP:PX[,PZ]`` at the midstance of step STEP,
``--step-down STEP:H`` at the heel strike ending step STEP, ``--terrain-sigma M --terrain-seed N``).
Plays in real time by default (``--speed 2`` plays twice as fast), ``--fps`` frames per second
(25), ``--start/--end`` cut the sim-time window. Exit 0 written, 1 the run or the writer failed,
2 bad arguments or input (one line).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from walker_analysis.animate.errors import AnimateError
from walker_analysis.animate.track import Track
from walker_analysis.animate.writers import MAX_FPS, MIN_FPS, SUFFIXES, open_writer
from walker_analysis.model_args import UsageError, add_model_arguments, finite_float
from walker_analysis.outputs import OutputError, check_writable, report
from walker_sim.disturbances import Terrain

MIN_WIDTH, MAX_WIDTH = 640, 1920
DEFAULT_FPS = 25.0
DEFAULT_DURATION = 10.0  # s of sim time, offline
MAX_FRAMES = 20_000
MAX_DURATION = 600.0  # s of sim time, offline (the run is simulated whole, 500 ticks a second)
DISTURBANCES = ("push", "step_down", "terrain_sigma", "terrain_seed")
MODEL_DESTS = (
    "feet",
    "radius",
    "slope",
    "mass_hip",
    "mass_leg",
    "a",
    "b",
    "gravity",
    "controller",
    "phi",
    "mu",
    "torque_limit",
)


class Progress:
    """``animate [#####.....] 120/250 frames, 3.1 s`` on one stderr line."""

    def __init__(self, total: int, enabled: bool, stream: TextIO | None = None) -> None:
        self.total, self.enabled = total, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.monotonic()
        self._shown = -1

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        width = 30
        full = width * done // max(1, self.total)
        if full == self._shown and done != self.total:
            return
        self._shown = full
        bar = "#" * full + "." * (width - full)
        self.stream.write(f"\ranimate [{bar}] {done}/{self.total} frames, {time.monotonic() - self.t0:.1f} s")
        if done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def frame_count(start: float, end: float, speed: float, fps: float) -> int:
    """round((end - start) / speed * fps), at least 1; UsageError (naming MAX_FRAMES) past it,
    an infinite or NaN count included (--speed 1e-308: no OverflowError, no list of 1e300 times)."""
    n = (end - start) / speed * fps
    if not n <= MAX_FRAMES + 0.5:
        shown = "too many" if not math.isfinite(n) else f"{n:.0f}" if n < 1e9 else f"{n:.3g}"
        raise UsageError(
            f"{shown} frames ({end - start:g} s of sim time at --speed {speed:g}, --fps {fps:g}): "
            f"expected at most {MAX_FRAMES} (raise --speed, lower --fps, or show less with "
            "--start/--end or --duration)"
        )
    return max(1, round(n))


def frame_times(start: float, end: float, speed: float, fps: float) -> list[float]:
    """Sim times of the frames: n = round((end - start) / speed * fps) frames, 1/fps apart on screen."""
    n = frame_count(start, end, speed, fps)
    return [start + k * speed / fps for k in range(n)]


def write_animation(
    track: Track,
    out: Path,
    *,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
    start: float | None = None,
    end: float | None = None,
    width: int = 800,
    progress: Callable[[int, int], None] | None = None,
) -> int:
    """Render the track's [start, end] window to ``out`` (.gif or .mp4); returns the frame count."""
    from walker_analysis.animate.render import Renderer

    t0, t1 = window(track, start, end)
    times = frame_times(t0, t1, speed, fps)
    renderer = Renderer(track, width)
    try:
        with open_writer(out, renderer.width, renderer.height, fps) as writer:
            for i, t in enumerate(times):
                writer.write(renderer.render(t))
                if progress is not None:
                    progress(i + 1, len(times))
    finally:
        renderer.close()
    return len(times)


def window(track: Track, start: float | None, end: float | None) -> tuple[float, float]:
    """The sim-time window [start, end] cut to the run; UsageError if nothing of the run is left."""
    t0 = track.start if start is None else max(start, track.start)
    t1 = track.end if end is None else min(end, track.end)
    if not t1 > t0:
        raise UsageError(
            f"--start {t0:g} s / --end {t1:g} s leave nothing of the run "
            f"({track.start:g} to {track.end:g} s of sim time)"
        )
    return t0, t1


# --- the command ----------------------------------------------------------------------------------
def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("animate", help="GIF or MP4 of a bag or of an offline run")
    _configure(p)


def _configure(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", nargs="?", default=None, help="a recorded bag (default: an offline run)")
    p.add_argument("--out", required=True, help="output file: .gif (Pillow) or .mp4 (H.264)")
    p.add_argument("--speed", type=finite_float, default=1.0, help="playback speed (1 = real time)")
    p.add_argument("--fps", type=finite_float, default=DEFAULT_FPS, help="frames per second (25)")
    p.add_argument("--start", type=finite_float, default=None, help="first sim second shown")
    p.add_argument("--end", type=finite_float, default=None, help="last sim second shown")
    p.add_argument(
        "--width", type=int, default=800, help=f"pixels ({MIN_WIDTH}-{MAX_WIDTH}; height = width/2)"
    )
    p.add_argument("--namespace", default=None, help="the simulator's namespace when the bag has several")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    o = p.add_argument_group("offline run (without a bag)")
    o.add_argument("--duration", type=finite_float, default=None, help=f"sim seconds ({DEFAULT_DURATION:g})")
    o.add_argument("--swap-at", type=finite_float, default=None, help="swap the gains at this sim time")
    o.add_argument("--swap-phi", type=finite_float, default=None, help="phi after the swap")
    o.add_argument("--swap-mu", type=finite_float, default=None, help="mu after the swap (ctr)")
    o.add_argument(
        "--push", action="append", default=None, metavar="STEP:PX[,PZ]",
        help="impulse at the hip at the midstance of step STEP [N s] (repeatable)",
    )  # fmt: skip
    o.add_argument(
        "--step-down", action="append", default=None, metavar="STEP:H",
        help="the ground beyond the heel strike ending step STEP is H lower [m] (H < 0: up; repeatable)",
    )  # fmt: skip
    o.add_argument("--terrain-sigma", default=None, metavar="M", help="random ground steps ~ N(0, M^2) [m]")
    o.add_argument("--terrain-seed", default=None, metavar="N", help="seed of the random terrain (0)")
    add_model_arguments(p)
    p.set_defaults(func=run, _defaults={d: p.get_default(d) for d in MODEL_DESTS})


def check_args(args: argparse.Namespace) -> Path:
    """Validate what does not need the data; returns the output path."""
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise UsageError(f"--out {args.out}: unknown suffix {suffix or '(none)'!r}; expected .gif or .mp4")
    if not (args.speed > 0.0):
        raise UsageError(f"--speed {args.speed:g}: expected a playback speed > 0 (1 = real time)")
    hi = MAX_FPS[suffix]
    if not (MIN_FPS <= args.fps <= hi):
        why = " (GIF delays under 2/100 s play as 1/10 s)" if suffix == ".gif" else ""
        raise UsageError(f"--fps {args.fps:g}: expected {MIN_FPS:g} to {hi:g} for {suffix}{why}")
    if not (MIN_WIDTH <= args.width <= MAX_WIDTH):
        raise UsageError(f"--width {args.width}: expected {MIN_WIDTH} to {MAX_WIDTH} pixels")
    if args.start is not None and args.end is not None and not args.start < args.end:
        raise UsageError(f"--start {args.start:g} must be before --end {args.end:g}")
    offline_only = [
        f"--{n.replace('_', '-')}"
        for n in ("duration", "swap_at", "swap_phi", "swap_mu", *DISTURBANCES)
        if getattr(args, n) is not None
    ]
    if args.bag is not None:
        changed = [f"--{d.replace('_', '-')}" for d, v in args._defaults.items() if getattr(args, d) != v]
        if offline_only or changed:
            raise UsageError(
                f"{', '.join(offline_only + changed)}: only for offline runs "
                "(the bag carries its model and run)"
            )
    else:
        duration = DEFAULT_DURATION if args.duration is None else args.duration
        if not 0.0 < duration <= MAX_DURATION:
            raise UsageError(
                f"--duration {duration:g}: expected > 0 and at most {MAX_DURATION:g} s of sim time"
            )
        if (args.swap_at is None) != (args.swap_phi is None and args.swap_mu is None):
            raise UsageError("--swap-at needs --swap-phi and/or --swap-mu, and they need --swap-at")
        if args.swap_at is not None and not 0.0 <= args.swap_at < duration:
            raise UsageError(
                f"--swap-at {args.swap_at:g}: expected a sim time in [0, {duration:g}) s "
                f"(within --duration {duration:g} s)"
            )
        # the frames of the window the flags ask for, before anything is simulated
        t0 = 0.0 if args.start is None else max(args.start, 0.0)
        t1 = duration if args.end is None else min(args.end, duration)
        if t1 > t0:
            frame_count(t0, t1, args.speed, args.fps)
    if not out.parent.exists():
        raise UsageError(f"--out {args.out}: the directory {out.parent} does not exist")
    return out


def offline_track(args: argparse.Namespace) -> Track:
    from walker_analysis.animate.sources import simulate_track
    from walker_analysis.model_args import controller_name, model_and_law
    from walker_control.errors import ControlError
    from walker_control.laws import make_law

    model, law = model_and_law(args)
    name = controller_name(args, model.feet)

    def label(phi: float, mu: float) -> str:
        return f"{name} phi={phi:g}" + (f" mu={mu:g}" if name == "ctr" else "")

    duration = DEFAULT_DURATION if args.duration is None else args.duration
    pushes, terrain, last_step = disturbances(args, duration, model.l)
    swap: tuple[float, Any, str] | None = None
    if args.swap_at is not None:
        phi2 = args.phi if args.swap_phi is None else args.swap_phi
        mu2 = args.mu if args.swap_mu is None else args.swap_mu
        try:
            law2 = make_law(name, model, phi=phi2, mu=mu2, torque_limit=args.torque_limit)
        except ControlError as exc:
            raise UsageError(f"--swap-phi/--swap-mu: {exc}") from None
        swap = (args.swap_at, law2.torque_flagged, label(phi2, mu2))
    track = simulate_track(
        model,
        law.torque_flagged,
        label(args.phi, args.mu),
        duration,
        swap=swap,
        pushes=pushes,
        terrain=terrain,
    )
    reached = len(track.strike_times) + 1  # the step under way at the end
    if last_step is not None and last_step[0] > reached:
        raise UsageError(
            f"{last_step[1]}: step {last_step[0]} is not reached in --duration {duration:g} s "
            f"(the run ends in step {reached})"
        )
    return track


def disturbances(
    args: argparse.Namespace, duration: float, leg_length: float
) -> tuple[dict[int, tuple[float, float]], Terrain | None, tuple[int, str] | None]:
    """The offline run's pushes (by 0-based step), terrain, and the last step a flag names."""
    from walker_analysis.disturbance_args import pushes_from_args, terrain_from_args

    count = int(duration * 20.0) + 20  # heel strikes a terrain covers (a step takes > 0.05 s)
    last: tuple[int, str] | None = None
    for flag, texts in (("--push", args.push or ()), ("--step-down", args.step_down or ())):
        for text in texts:
            head = text.partition(":")[0].strip()
            try:
                step = int(head)
            except ValueError:
                raise UsageError(
                    f"{flag} {text!r}: STEP={head!r} is not an integer: expected a step >= 1"
                ) from None
            if not 1 <= step <= count:
                raise UsageError(
                    f"{flag} {text!r}: STEP={step}: expected a step in [1, {count}] "
                    f"for --duration {duration:g} s"
                )
            if last is None or step > last[0]:
                last = (step, f"{flag} {text!r}")
    ns = argparse.Namespace(
        push=args.push or [],
        step_down=args.step_down or [],
        terrain_sigma=args.terrain_sigma,
        terrain_seed=args.terrain_seed,
    )
    pushes = {i: (p.px, p.pz) for i, p in pushes_from_args(ns, count).items()}
    return pushes, terrain_from_args(ns, count, leg_length), last


def run(args: argparse.Namespace) -> int:
    out = check_args(args)
    try:
        check_writable(out)  # before anything is simulated or read; exit 1 as other commands' outputs
    except OutputError as exc:
        return report("animate", exc)
    try:
        return _run(args, out)
    except KeyboardInterrupt:
        kept = "the old file is kept" if out.exists() else "nothing written"
        print(f"\nwalker animate: interrupted: {out} not written ({kept})", file=sys.stderr)
        return 130


def _run(args: argparse.Namespace, out: Path) -> int:
    if args.bag is not None:
        from walker_analysis.animate.sources import track_from_bag
        from walker_analysis.bag.errors import BagError

        try:
            track = track_from_bag(
                args.bag, args.namespace, lambda note: print(f"walker animate: {note}", file=sys.stderr)
            )
        except BagError as exc:
            raise UsageError(str(exc)) from None
        except AnimateError as exc:
            raise UsageError(f"{args.bag}: {exc}") from None
    else:
        try:
            track = offline_track(args)
        except AnimateError as exc:
            print(f"walker animate: {exc}", file=sys.stderr)
            return 1
    bar: Progress | None = None

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if bar is None:
            bar = Progress(total, not args.no_progress)
        bar.update(done)

    try:
        n = write_animation(
            track,
            out,
            fps=args.fps,
            speed=args.speed,
            start=args.start,
            end=args.end,
            width=args.width,
            progress=progress,
        )
    except AnimateError as exc:
        print(f"walker animate: {exc}", file=sys.stderr)
        return 1
    t0, t1 = window(track, args.start, args.end)
    print(
        f"wrote {out}: {n} frames, {n / args.fps:.2f} s at {args.fps:g} fps "
        f"(sim {t0:.2f} to {t1:.2f} s at {args.speed:g}x)"
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("animate", argv)


if __name__ == "__main__":
    sys.exit(main())
