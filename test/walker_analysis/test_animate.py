"""`walker animate`: frame count, duration and changing frames of GIF and MP4, from a bag and offline;
the foot geometry; swaps and pushes visible; bad input (one line, exit 2)."""

from __future__ import annotations

import io
import json
import math
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from walker_analysis.animate import cli as animate_cli
from walker_analysis.animate.render import Renderer
from walker_analysis.animate.sources import simulate_track, track_from_bag
from walker_analysis.animate.track import Track
from walker_analysis.animate.writers import gif_delays_cs
from walker_analysis.bag.writer import BagWriter
from walker_analysis.codec import (
    JOINT_STATE,
    POSE_STAMPED,
    STRING,
    VECTOR3_STAMPED,
    encode_joint_state,
    encode_pose_stamped,
    encode_string,
    encode_vector3_stamped,
)
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters


def _animate(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = animate_cli.main(list(argv))
        except SystemExit as exc:  # argparse: its usage line, then the error line
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def _gif_frames(path: Path) -> tuple[list[bytes], list[int]]:
    from PIL import Image

    frames, durations = [], []
    with Image.open(path) as im:
        for i in range(im.n_frames):
            im.seek(i)
            durations.append(int(im.info["duration"]))
            frames.append(im.convert("RGB").tobytes())
    return frames, durations


@pytest.fixture(scope="module")
def swap_track() -> Track:
    """4 s of UVPDW on semicircular feet, phi 0.01 -> 0.03 at 1.2 s (offline, engine)."""
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    law2 = make_law("uvpdw", model, phi=0.03).torque_flagged
    return simulate_track(model, law, "uvpdw phi=0.01", 4.0, swap=(1.2, law2, "uvpdw phi=0.03"))


def test_gif_delays_keep_the_total_duration() -> None:
    for fps, n in ((25.0, 50), (30.0, 90), (7.0, 21), (50.0, 10)):
        d = gif_delays_cs(n, fps)
        assert len(d) == n
        assert sum(d) == round(100 * n / fps)  # the clip's length, to the hundredth
        assert max(d) - min(d) <= 1
    assert set(gif_delays_cs(30, 30.0)) == {3, 4}  # not 3 cs each: that plays 10 % fast


def test_offline_gif_frames_duration_and_change(tmp_path: Path) -> None:
    out = tmp_path / "walk.gif"
    code, stdout, err = _animate(
        "--out", str(out), "--duration", "1.2", "--fps", "10", "--width", "640", "--speed", "1"
    )
    assert code == 0, err
    assert "animate [" in err and "12/12 frames" in err  # progress on stderr
    assert f"wrote {out}: 12 frames" in stdout
    frames, durations = _gif_frames(out)
    assert len(frames) == 12  # 1.2 s at 10 fps, real time
    assert sum(durations) == 1200  # ms
    assert len(set(frames)) == len(frames)  # every frame differs (the walker moves, the clock runs)
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (640, 320)


def test_gif_at_30_fps_plays_in_real_time(swap_track: Track, tmp_path: Path) -> None:
    out = tmp_path / "fast.gif"
    n = animate_cli.write_animation(swap_track, out, fps=30.0, speed=2.0, start=0.4, end=1.4, width=640)
    frames, durations = _gif_frames(out)
    assert n == len(frames) == 15  # 1 s of sim time at 2x: 0.5 s, 15 frames
    assert sum(durations) == 500  # 3/4 cs delays, not 15 x 30 ms = 450 ms


def test_mp4_frames_duration_and_change(swap_track: Track, tmp_path: Path) -> None:
    import imageio_ffmpeg

    out = tmp_path / "walk.mp4"
    n = animate_cli.write_animation(swap_track, out, fps=25.0, speed=1.0, start=0.0, end=0.8, width=640)
    assert n == 20
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert meta["codec"].startswith("h264") and meta["size"] == (640, 320)
    assert meta["fps"] == pytest.approx(25.0)
    frames = [bytes(f) for f in reader]
    assert len(frames) == 20
    assert meta["duration"] == pytest.approx(0.8, abs=0.05)
    first, last = (np.frombuffer(f, np.uint8).astype(int) for f in (frames[0], frames[-1]))
    assert np.abs(first - last).mean() > 0.5  # the picture changed
    counted, _secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert counted == 20


def test_swap_is_visible_and_speed_changes(swap_track: Track) -> None:
    (swap,) = swap_track.swaps
    assert swap.before == "uvpdw phi=0.01" and swap.after == "uvpdw phi=0.03"
    assert 1.2 <= swap.time <= 1.2 + 0.002
    assert (
        swap_track.controller_at(0.5) == "uvpdw phi=0.01"
        and swap_track.controller_at(2.0) == "uvpdw phi=0.03"
    )
    r = Renderer(swap_track, 640)
    r.draw(1.0)
    assert r.banner.get_text() == ""
    assert "uvpdw phi=0.01" in r.ctrl.get_text()
    r.draw(1.5)
    assert r.banner.get_text() == "controller swap:\nuvpdw phi=0.01 \u2192 uvpdw phi=0.03"
    assert "uvpdw phi=0.03" in r.ctrl.get_text()
    r.close()
    speeds = swap_track.step_speeds[np.isfinite(swap_track.step_speeds)]
    assert len(speeds) >= 3 and speeds[-1] > speeds[0]  # phi 0.03 walks faster
    # the first step (from the fixed point) walks at the limit cycle's speed, 0.7225 m/s (README)
    assert swap_track.speed_at(swap_track.strike_times[0]) == pytest.approx(0.7225, abs=2e-3)
    assert math.isnan(swap_track.speed_at(0.5))


def test_round_sole_touches_the_ground_at_r_theta1(swap_track: Track) -> None:
    """The stance sole is an arc of radius R whose centre is R above the contact point R theta1."""
    r = Renderer(swap_track, 640)
    R = r.R
    for k in range(0, len(swap_track.t), 97):
        t1, x_off = float(swap_track.theta1[k]), float(swap_track.x_offset[k])
        hx, hz = r.model.hip_position(t1)
        pts = r._leg_points((hx + x_off, hz), t1, True, x_off)
        sx, sz = np.asarray(pts["sole"][0]), np.asarray(pts["sole"][1])
        cx = R * t1 + x_off
        assert np.hypot(sx - cx, sz - R) == pytest.approx(np.full(len(sx), R), abs=1e-12)
        assert sz.min() >= -1e-12 and sz.min() < 1e-3 * R  # touches, does not sink
    r.close()


def test_flat_soles_and_slope(tmp_path: Path) -> None:
    code, _out, err = _animate(
        "--out", str(tmp_path / "flat.gif"), "--feet", "flat", "--phi", "0.02", "--mu", "8",
        "--slope", "0.02", "--duration", "0.4", "--fps", "10", "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    assert err == ""
    frames, durations = _gif_frames(tmp_path / "flat.gif")
    assert len(frames) == 4 and sum(durations) == 400


COM_SHIFT = 0.25  # m added to the recorded com_pose x


@pytest.fixture(scope="module")
def bag_run() -> Track:
    """2.6 s of UVPDW at 250 Hz, phi 0.01 -> 0.03 at 0.8 s: what the bags of these tests hold."""
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    law2 = make_law("uvpdw", model, phi=0.03).torque_flagged
    return simulate_track(model, law, "a", 2.6, rate=250.0, swap=(0.8, law2, "b"))


def _write_bag(tr: Track, path: Path, with_joint_states: bool = True) -> Path:
    """A bag as the stack records one: the run's joint states, a status swap and push, f_g."""
    model = tr.model
    ns = "/walker"
    with BagWriter(path) as w:
        w.add_topic(f"{ns}/model_description", STRING)
        w.add_topic(f"{ns}/status", STRING)
        w.add_topic(f"{ns}/heel_strike", STRING)
        w.add_topic(f"{ns}/analysis/virtual_gravity", VECTOR3_STAMPED)
        w.add_topic(f"{ns}/com_pose", POSE_STAMPED)
        if with_joint_states:
            w.add_topic(f"{ns}/joint_states", JOINT_STATE)
        w.write(f"{ns}/model_description", encode_string(json.dumps(model.params.to_dict())), 0)
        events = [
            {"event": "controller_swap", "from": "uvpdw_controller", "to": "uvpdw_controller_b", "time": 0.8},
            {"event": "push", "time": 1.0, "force": [30.0, 0.0], "duration": 0.1},
        ]
        for e in events:
            w.write(f"{ns}/status", encode_string(json.dumps(e)), round(e["time"] * 1e9))  # type: ignore[arg-type]
        for ts in tr.strike_times:
            w.write(f"{ns}/heel_strike", encode_string(json.dumps({"time": float(ts), "speed": 0.5})), 1)
        for k in range(len(tr.t)):
            t_ns = round(float(tr.t[k]) * 1e9)
            if with_joint_states:
                th = float(tr.theta1[k] - tr.theta2[k])
                w.write(
                    f"{ns}/joint_states",
                    encode_joint_state(t_ns, (float(tr.theta1[k]), th), (0.0, 0.0), (0.0, 0.0)),
                    t_ns,
                )
            # the simulator's CoM, shifted here by COM_SHIFT so that the test sees it is the one used
            com = (float(tr.com_x[k]) + COM_SHIFT, 0.0, float(tr.com_z[k]))
            w.write(f"{ns}/com_pose", encode_pose_stamped(t_ns, com), t_ns)
            if k % 10 == 0:
                w.write(f"{ns}/analysis/virtual_gravity", encode_vector3_stamped(t_ns, (1.5, 0.0, 2.5)), t_ns)
    return path


def test_bag_track_has_swap_push_and_recorded_f_g(bag_run: Track, tmp_path: Path) -> None:
    bag = _write_bag(bag_run, tmp_path / "run")
    tr = track_from_bag(bag)
    assert [(s.time, s.before, s.after) for s in tr.swaps] == [
        (0.8, "uvpdw_controller", "uvpdw_controller_b")
    ]
    assert tr.controller_at(0.1) == "uvpdw_controller" and tr.controller_at(1.0) == "uvpdw_controller_b"
    assert [(p.time, p.force) for p in tr.pushes] == [(1.0, (30.0, 0.0))]
    assert np.nanmax(tr.f_g_x) == 1.5 and np.nanmax(tr.f_g_z) == 2.5  # the recorded vector, held
    assert len(tr.strike_times) >= 2 and np.all(tr.step_speeds == 0.5)  # the heel_strike events' speeds
    # the recorded com_pose is the CoM drawn, and the stance origin follows it
    assert tr.com_x == pytest.approx(bag_run.com_x + COM_SHIFT, abs=1e-9)
    assert tr.x_offset == pytest.approx(bag_run.x_offset + COM_SHIFT, abs=1e-9)
    assert tr.com_z == pytest.approx(bag_run.com_z, abs=1e-12)
    r = Renderer(tr, 640)
    r.draw(1.05)
    assert r.push_arrow.get_visible()
    assert r.banner.get_text().startswith("controller swap")  # within 2 s of the swap
    r.draw(0.5)
    assert not r.push_arrow.get_visible()
    r.close()
    out = tmp_path / "run.gif"
    code, _out, err = _animate(
        str(bag), "--out", str(out), "--fps", "10", "--start", "0.5", "--end", "1.5", "--no-progress"
    )
    assert code == 0, err
    frames, durations = _gif_frames(out)
    assert len(frames) == 10 and sum(durations) == 1000


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--out", "{tmp}/x.avi"], "unknown suffix '.avi'"),
        (["--out", "{tmp}/x"], "unknown suffix '(none)'"),
        (["--out", "{tmp}/x.gif", "--speed", "0"], "--speed 0: expected a playback speed > 0"),
        (["--out", "{tmp}/x.gif", "--speed", "-1"], "--speed -1"),
        (["--out", "{tmp}/x.gif", "--speed", "nan"], "is not a finite number"),
        (["--out", "{tmp}/x.gif", "--start", "2", "--end", "1"], "--start 2 must be before --end 1"),
        (["--out", "{tmp}/x.gif", "--start", "1", "--end", "1"], "must be before"),
        (["--out", "{tmp}/x.gif", "--fps", "0"], "--fps 0: expected 1 to 50 for .gif"),
        (["--out", "{tmp}/x.gif", "--fps", "60"], "--fps 60: expected 1 to 50"),
        (["--out", "{tmp}/x.mp4", "--fps", "61"], "expected 1 to 60 for .mp4"),
        (["--out", "{tmp}/x.gif", "--width", "320"], "--width 320: expected 640 to 1920"),
        (["--out", "{tmp}/nodir/x.gif"], "does not exist"),
        (["--out", "{tmp}/x.gif", "--duration", "0"], "--duration 0"),
        (["--out", "{tmp}/x.gif", "--swap-at", "1"], "--swap-at needs"),
        (["--out", "{tmp}/x.gif", "--start", "50", "--duration", "0.2"], "leave nothing of the run"),
        (["{tmp}/missing_bag", "--out", "{tmp}/x.gif"], "no such bag"),
        (["{bag}", "--out", "{tmp}/x.gif", "--phi", "0.02"], "--phi: only for offline runs"),
        (["{nojs}", "--out", "{tmp}/x.gif"], "no joint_states topic"),
    ],
)
def test_bad_input_one_line_exit_2(argv: list[str], needle: str, tmp_path: Path, bag_run: Track) -> None:
    bag = tmp_path / "bag"
    nojs = tmp_path / "nojs"
    if "{bag}" in argv:
        _write_bag(bag_run, bag)
    if "{nojs}" in argv:
        _write_bag(bag_run, nojs, with_joint_states=False)
    args = [a.format(tmp=tmp_path, bag=bag, nojs=nojs) for a in argv]
    code, out, err = _animate(*args)
    assert code == 2, err
    last = err.strip().splitlines()[-1]
    assert needle in last, err
    assert last.startswith("walker animate: error:") and out == ""
    assert err.count("\n") == 1 or err.startswith("usage:")  # ours: one line; argparse's: usage + one
    assert not list(tmp_path.glob("x.*"))  # nothing written


def test_frame_times_and_nan_speed() -> None:
    times = animate_cli.frame_times(1.0, 3.0, 0.5, 25.0)
    assert len(times) == 100 and times[0] == 1.0 and times[1] == pytest.approx(1.02)
    assert math.isclose(times[-1], 3.0 - 0.02)
