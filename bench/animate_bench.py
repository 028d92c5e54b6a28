"""`walker animate` benchmark (issue 12): CPU time to render and encode a 10 s clip.

The track is 10 s of UVPDW on semicircular feet (offline engine, not timed); the clip is 250
frames (25 fps, real time), 800 x 400 px. Reports the median CPU time (process time: this process
plus, for MP4, the ffmpeg child) of 3 runs for
* GIF and MP4 through walker_analysis.animate (each frame drawn once, its RGBA buffer encoded);
* the stock way for comparison: the same artists moved, then matplotlib's PillowWriter / FFMpegWriter
  grab_frame() (which draws the figure again into a PNG-like buffer per frame).
"""

from __future__ import annotations

import os
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from walker_analysis.animate.cli import frame_times, write_animation
from walker_analysis.animate.render import Renderer
from walker_analysis.animate.sources import simulate_track
from walker_analysis.animate.track import Track
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

RUNS = 3
FPS = 25.0
WIDTH = 800


def cpu() -> float:
    """CPU seconds of this process and its finished children (ffmpeg)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def measure(job: Callable[[], None]) -> tuple[float, float]:
    """Median (CPU s, wall s) of RUNS runs."""
    cpus, walls = [], []
    for _ in range(RUNS):
        c0, w0 = cpu(), time.perf_counter()
        job()
        cpus.append(cpu() - c0)
        walls.append(time.perf_counter() - w0)
    return statistics.median(cpus), statistics.median(walls)


def stock(track: Track, out: Path) -> None:
    import imageio_ffmpeg
    import matplotlib

    matplotlib.rcParams["animation.ffmpeg_path"] = imageio_ffmpeg.get_ffmpeg_exe()
    from matplotlib.animation import FFMpegWriter, PillowWriter

    r = Renderer(track, WIDTH)
    writer = PillowWriter(fps=FPS) if out.suffix == ".gif" else FFMpegWriter(fps=FPS, codec="libx264")
    with writer.saving(r.fig, str(out), dpi=r.fig.dpi):
        for t in frame_times(track.start, track.end, 1.0, FPS):
            r.draw(t)
            writer.grab_frame()
    r.close()


def main() -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    track = simulate_track(model, law, "uvpdw phi=0.01", 10.0)
    with tempfile.TemporaryDirectory() as tmp:
        rows = []
        for suffix in (".gif", ".mp4"):
            out = Path(tmp) / f"clip{suffix}"
            ours = measure(lambda out=out: (write_animation(track, out, fps=FPS, width=WIDTH), None)[1])
            size = os.path.getsize(out)
            theirs = measure(lambda out=out: stock(track, Path(tmp) / f"stock{out.suffix}"))
            rows.append((suffix, ours, theirs, size))
    print(f"10 s clip, 250 frames at 25 fps, {WIDTH} px wide; medians of {RUNS} runs (CPU incl. ffmpeg)")
    for suffix, (c, w), (sc, sw), size in rows:
        print(
            f"  {suffix}: walker animate {c:.2f} s CPU ({w:.2f} s wall, {size / 1e6:.2f} MB); "
            f"stock matplotlib writer {sc:.2f} s CPU ({sw:.2f} s wall): {sc / c:.1f}x"
        )


if __name__ == "__main__":
    sys.exit(main())
