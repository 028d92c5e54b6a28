"""`make demo`'s last step (walker_analysis.demo.animate_run): the GIF beside the bag of the run,
with its frame count and timing, and the controller swap and the speed-up visible in it."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from animate_bags import write_track_bag

from walker_analysis import demo
from walker_analysis.animate.sources import simulate_track, track_from_bag
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

SWAP_AT, DURATION = 3.0, 6.0


def _red_in_banner(frame: np.ndarray) -> int:
    """Pixels of the swap banner's red (#c0152f) in the band of the banner text, left of the walker."""
    h, w = frame.shape[:2]
    band = frame[int(0.25 * h) : int(0.36 * h), : int(0.33 * w)].astype(int)
    return int(np.sum((band[..., 0] > 150) & (band[..., 1] < 90) & (band[..., 2] < 110)))


def test_demo_gif_shows_the_swap_and_the_speed_up(tmp_path: Path) -> None:
    """The demo's run (UVPDW phi 0.01 -> 0.02 halfway), shortened: recorded, then animated."""
    from PIL import Image

    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    law2 = make_law("uvpdw", model, phi=0.02).torque_flagged
    run = simulate_track(model, law, "a", DURATION, swap=(SWAP_AT, law2, "b"))
    swap = {"event": "controller_swap", "time": SWAP_AT, "from": "uvpdw_controller", "to": "uvpdw_fast"}
    bag = write_track_bag(run, tmp_path / "demo-run", status=[swap])
    out = demo.animate_run(bag)
    assert out == tmp_path / "demo-run.gif" and out.is_file()
    frames, delays = [], []
    with Image.open(out) as im:
        assert im.size == (demo.DEMO_WIDTH, demo.DEMO_WIDTH // 2)
        for i in range(im.n_frames):
            im.seek(i)
            delays.append(int(im.info["duration"]))
            frames.append(np.asarray(im.convert("RGB")))
    n = round((run.end - run.start) / demo.DEMO_SPEED * demo.DEMO_FPS)
    assert len(frames) == n and set(delays) == {round(1000 / demo.DEMO_FPS)}  # 20 fps: 50 ms each
    assert all(np.any(a != b) for a, b in itertools.pairwise(frames))  # it moves
    # frame k shows sim time k * speed / fps: no banner before the swap, the banner for 2 s after
    at = [k * demo.DEMO_SPEED / demo.DEMO_FPS for k in range(n)]
    before = [_red_in_banner(f) for f, t in zip(frames, at, strict=True) if t < SWAP_AT - 0.05]
    after = [_red_in_banner(f) for f, t in zip(frames, at, strict=True) if SWAP_AT + 0.05 < t < SWAP_AT + 1.9]
    assert before and max(before) == 0
    assert after and min(after) > 50
    # and it speeds up: the steps after the swap are faster than those before
    tr = track_from_bag(bag)
    v = tr.step_speeds
    late, early = v[tr.strike_times > SWAP_AT + 1.5], v[tr.strike_times < SWAP_AT]
    assert len(early) >= 2 and len(late) >= 1 and float(np.min(late)) > float(np.max(early)) * 1.05
    assert tr.controller_at(SWAP_AT + 0.1) == "uvpdw_fast"


def test_banners_end_left_of_the_speed_plot(tmp_path: Path) -> None:
    """At the demo's 640 px, a swap between the demo's controller names and a long fall reason stay
    clear of the speed plot (the first version ran the swap banner into it)."""
    from walker_analysis.animate.render import Renderer
    from walker_analysis.animate.track import Swap

    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    tr = simulate_track(model, make_law("uvpdw", model, phi=0.01).torque_flagged, "a", 1.0)
    tr.swaps = [Swap(0.3, "uvpdw_controller", "uvpdw_controller_b")]
    reason = "the stance leg is 1.292 rad from the ground normal (limit 1.2 rad), " * 3
    tr.falls = [(0.8, reason)]
    r = Renderer(tr, demo.DEMO_WIDTH)
    inset_left = r.inset.get_position().x0 * r.width
    for t, head in ((0.5, "controller swap:"), (0.9, "fell:")):
        r.draw(t)
        assert r.banner.get_text().startswith(head)
        box = r.banner.get_window_extent(r.canvas.get_renderer())
        assert box.x1 < inset_left, (r.banner.get_text(), box.x1, inset_left)
    r.close()


def test_no_animation_without_a_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.animate_run(tmp_path / "missing") is None
    assert "walker demo: no animation:" in capsys.readouterr().err
