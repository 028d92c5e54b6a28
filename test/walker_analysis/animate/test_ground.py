"""`walker animate` draws the ground of the run: the slope, ground steps down and up where the
walker meets them, a random terrain; from a bag (heel_strike ground_step, com_pose z) and offline
(--step-down, --terrain-sigma), with the walker standing on the level of its stance foot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from animate_bags import run_animate, write_track_bag

from walker_analysis.animate import cli as animate_cli
from walker_analysis.animate.render import Renderer, level_at
from walker_analysis.animate.sources import simulate_track, track_from_bag
from walker_analysis.animate.track import Track
from walker_analysis.cli import build_parser
from walker_control.laws import make_law
from walker_sim.disturbances import Terrain, random_terrain
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters

DOWN, UP = 0.03, -0.015  # m at the heel strikes ending steps 3 and 5


_animate = run_animate


@pytest.fixture(scope="module")
def stepped() -> Track:
    """4.5 s of UVPDW on semicircular feet: 3 cm down at strike 3, 1.5 cm up at strike 5."""
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    return simulate_track(model, law, "uvpdw", 4.5, terrain=Terrain((0.0, 0.0, DOWN, 0.0, UP)))


def _contact_x(tr: Track, k: int) -> float:
    """World x of the stance foot's contact point at sample k (X = R theta1, Sec. IV-C)."""
    return float(tr.x_offset[k] + tr.model.R * tr.theta1[k])


def test_steps_are_edges_between_the_feet_and_the_walker_stands_on_them(stepped: Track) -> None:
    assert len(stepped.strike_times) >= 5
    assert stepped.ground_steps is not None and stepped.z_offset is not None
    assert list(stepped.ground_steps[:5]) == [0.0, 0.0, DOWN, 0.0, UP]
    down, up = stepped.ground
    assert (down.time, up.time) == (stepped.strike_times[2], stepped.strike_times[4])
    assert down.z_before == 0.0 and down.z_after == pytest.approx(-DOWN, abs=1e-12)
    assert up.z_before == pytest.approx(-DOWN, abs=1e-12)
    assert up.z_after == pytest.approx(-DOWN - UP, abs=1e-12)
    for edge in (down, up):
        k = stepped.index_at(edge.time)  # the last sample before the strike
        behind, ahead = _contact_x(stepped, k), _contact_x(stepped, k + 1)
        assert behind < edge.x < ahead  # between the old stance foot and where the swing foot lands
        # the stance ground of the samples: the old level before the strike, the new one after
        assert stepped.z_offset[k] == pytest.approx(edge.z_before, abs=1e-12)
        assert stepped.z_offset[k + 1] == pytest.approx(edge.z_after, abs=1e-12)
    # the new stance foot stands on the level beyond the edge: its round sole touches it
    r = Renderer(stepped, 640)
    for edge in (down, up):
        k = stepped.index_at(edge.time) + 5
        t1, x_off, z_off = (float(a[k]) for a in (stepped.theta1, stepped.x_offset, stepped.z_offset))
        hx, hz = r.model.hip_position(t1)
        sole_z = np.asarray(r._leg_points((hx + x_off, hz + z_off), t1, True, x_off)["sole"][1])
        assert sole_z.min() == pytest.approx(edge.z_after, abs=1e-3 * r.R)
        assert level_at(stepped.ground_at(float(stepped.t[k])), [_contact_x(stepped, k)], 0.0)[0] == (
            pytest.approx(edge.z_after)
        )
    r.close()


def _top_of_ground(rgba: np.ndarray, column: int) -> int:
    """The first image row (from the top, in the lower half) of the ground line (0.25 grey) in a
    pixel column: legs and soles are coloured, the text is in the upper half."""
    half = int(rgba.shape[0]) // 2
    px = rgba[half:, column, :3].astype(int)
    grey = (px[:, 0] == px[:, 1]) & (px[:, 1] == px[:, 2]) & (px[:, 0] < 110)
    rows = np.flatnonzero(grey)
    assert len(rows), f"no ground line in column {column}"
    return half + int(rows[0])


def _pixels_either_side(tr: Track, time: float, x_edge: float, width: int = 1280) -> tuple[int, int, float]:
    """Ground rows 0.15 m before and after x_edge in the frame at ``time``; pixels per metre."""
    r = Renderer(tr, width)
    rgba = np.asarray(r.render(time)).copy()
    rows = []
    for x in (x_edge - 0.15, x_edge + 0.15):
        vx, _vz = r.to_view(x, 0.0)
        col = round(float(r.ax.transData.transform((vx, 0.0))[0]))
        rows.append(_top_of_ground(rgba, col))
    scale = r.height / r.view_h
    r.close()
    return rows[0], rows[1], scale


def test_frame_pixels_show_the_step_down_and_up(stepped: Track) -> None:
    down, up = stepped.ground
    before, after, px_per_m = _pixels_either_side(stepped, down.time + 0.2, down.x)
    assert after - before == pytest.approx(DOWN * px_per_m, abs=2.0)  # lower beyond: larger row
    before, after, px_per_m = _pixels_either_side(stepped, up.time + 0.2, up.x)
    assert before - after == pytest.approx(-UP * px_per_m, abs=2.0)


def _bag_of(tr: Track, path: Path, with_heights: bool, fall: tuple[float, str] | None = None) -> Path:
    status = [{"event": "fall", "time": fall[0], "reason": fall[1]}] if fall is not None else []
    return write_track_bag(tr, path, with_heights=with_heights, status=status)


@pytest.mark.parametrize("with_heights", [True, False], ids=["heel_strike_ground_step", "com_pose_only"])
def test_bag_draws_the_ground_of_the_run(stepped: Track, tmp_path: Path, with_heights: bool) -> None:
    tr = track_from_bag(_bag_of(stepped, tmp_path / "bag", with_heights))
    assert tr.ground_steps is not None and tr.z_offset is not None
    assert tr.ground_steps == pytest.approx(stepped.ground_steps, abs=1e-9)
    assert [g.time for g in tr.ground] == [g.time for g in stepped.ground]
    for got, want in zip(tr.ground, stepped.ground, strict=True):
        assert (got.x, got.z_before, got.z_after) == pytest.approx(
            (want.x, want.z_before, want.z_after), abs=1e-9
        )
    assert tr.z_offset == pytest.approx(stepped.z_offset, abs=1e-9)
    down = tr.ground[0]
    before, after, px_per_m = _pixels_either_side(tr, down.time + 0.2, down.x)
    assert after - before == pytest.approx(DOWN * px_per_m, abs=2.0)


def test_a_fall_at_a_step_is_shown_as_such(tmp_path: Path) -> None:
    """4 cm down is too much for this gait: the run ends at the fall, and the last frames say so;
    a bag's status fall event does the same."""
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    tr = simulate_track(model, law, "uvpdw", 5.0, terrain=Terrain((0.0, 0.0, 0.04)))
    ((t_fall, reason),) = tr.falls
    assert t_fall == tr.end < 5.0 and reason
    r = Renderer(tr, 640)
    r.draw(t_fall - 0.5)
    assert not r.banner.get_text().startswith("fell")
    r.draw(t_fall)
    assert r.banner.get_text().startswith("fell:\n")
    r.close()
    bag = _bag_of(tr, tmp_path / "bag", True, fall=(t_fall, reason))
    assert track_from_bag(bag).falls == [(t_fall, reason)]


def test_level_ground_follows_the_slope() -> None:
    """No step: one straight ground line, at the slope's angle in the picture."""
    model = WalkerModel(WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5, slope=0.02))
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    tr = simulate_track(model, law, "uvpdw", 1.0)
    assert tr.ground == []
    r = Renderer(tr, 640)
    r.draw(0.5)
    x, z = (np.asarray(a, dtype=float) for a in r.ground.get_data())
    assert len(x) == 2 and (z[1] - z[0]) / (x[1] - x[0]) == pytest.approx(-math.tan(0.02), rel=1e-9)
    r.close()


def test_offline_cli_step_down_and_random_terrain(tmp_path: Path) -> None:
    out = tmp_path / "steps.gif"
    code, stdout, err = _animate(
        "--out", str(out), "--duration", "3", "--fps", "5",
        "--step-down", "3:0.01", "--step-down", "4:-0.005", "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    assert "15 frames" in stdout
    args = build_parser("animate").parse_args(
        ["animate", "--out", str(out), "--duration", "6", "--terrain-sigma", "0.003", "--terrain-seed", "7"]
    )
    tr = animate_cli.offline_track(args)
    n = len(tr.strike_times)
    assert n >= 6
    want = random_terrain(0.003, 7, 6 * 20 + 20, 1.0).steps[:n]
    assert tr.ground_steps is not None and list(tr.ground_steps) == pytest.approx(want, abs=0.0)
    assert len(tr.ground) == n  # a step at every heel strike
    assert tr.z_offset is not None and tr.z_offset[-1] == pytest.approx(-sum(want), abs=1e-12)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--step-down", "0:0.01"], "--step-down '0:0.01': STEP=0: expected a step in [1, 60]"),
        (["--step-down", "x:0.01"], "STEP='x' is not an integer"),
        (["--step-down", "2:0.6"], "H=0.6 m is too large"),
        (["--step-down", "2:nan"], "is not finite"),
        (["--push", "2:1e9"], "is too large"),
        (["--push", "30:1"], "--push '30:1': step 30 is not reached in --duration 2 s"),
        (["--terrain-seed", "3"], "--terrain-seed needs --terrain-sigma"),
        (["--terrain-sigma", "1"], "--terrain-sigma"),
    ],
)
def test_offline_disturbance_flags_bad_input(argv: list[str], needle: str, tmp_path: Path) -> None:
    code, out, err = _animate("--out", str(tmp_path / "x.gif"), "--duration", "2", "--no-progress", *argv)
    assert code == 2, err
    assert needle in err.strip().splitlines()[-1] and err.count("\n") == 1 and out == ""
    assert not list(tmp_path.glob("x.*"))


def test_disturbance_flags_are_refused_with_a_bag(stepped: Track, tmp_path: Path) -> None:
    bag = _bag_of(stepped, tmp_path / "bag", True)
    code, _out, err = _animate(str(bag), "--out", str(tmp_path / "x.gif"), "--step-down", "2:0.01")
    assert code == 2 and "--step-down: only for offline runs" in err


def test_offline_push_acts_at_the_midstance_of_its_step_and_is_drawn() -> None:
    """--push 3:4: at the first tick with theta1 >= 0 in step 3 (between heel strikes 2 and 3)."""
    args = build_parser("animate").parse_args(
        ["animate", "--out", "x.gif", "--duration", "4", "--push", "3:4"]
    )
    tr = animate_cli.offline_track(args)
    (push,) = tr.pushes
    assert push.force == (4.0, 0.0) and push.label.startswith("push 4, 0 N s (+")
    assert tr.strike_times[1] < push.time < tr.strike_times[2]
    k = tr.index_at(push.time)
    assert tr.theta1[k - 1] < 0.0 <= tr.theta1[k]  # midstance: the stance leg upright
    r = Renderer(tr, 640)
    r.draw(push.time + 0.1)
    assert r.push_arrow.get_visible() and r.banner.get_text().startswith("push 4, 0 N s")
    r.draw(push.time - 0.1)
    assert not r.push_arrow.get_visible()
    r.close()


def test_a_bag_push_event_is_labelled_with_its_impulse_and_energy(stepped: Track, tmp_path: Path) -> None:
    event = {"event": "push", "time": 1.0, "impulse": [2.5, -1.0], "energy_change": 1.234}
    bag = write_track_bag(stepped, tmp_path / "bag", status=[event])
    (push,) = track_from_bag(bag).pushes
    assert (push.time, push.force, push.label) == (1.0, (2.5, -1.0), "push 2.5, -1 N s (+1.23 J)")


def test_defaults_are_real_time_25_fps_800_px(tmp_path: Path) -> None:
    from PIL import Image

    out = tmp_path / "default.gif"
    code, stdout, err = _animate("--out", str(out), "--duration", "1", "--no-progress")
    assert code == 0, err
    with Image.open(out) as im:
        assert im.size == (800, 400) and im.n_frames == 25
        delays = []
        for i in range(im.n_frames):
            im.seek(i)
            delays.append(int(im.info["duration"]))
    assert set(delays) == {40}  # 4 cs: 25 fps exactly, 1 s of sim time in 1 s
    assert "25 frames, 1.00 s at 25 fps (sim 0.00 to 1.00 s at 1x)" in stdout


def test_a_reset_starts_a_new_ground_and_clears_the_fall(stepped: Track) -> None:
    """After the simulator's reset the walker is back at the world origin on level ground: the
    steps and the fall of the episode before are not drawn in the next one."""
    import dataclasses

    down, up = stepped.ground
    reset = 0.5 * (down.time + up.time)
    tr = dataclasses.replace(stepped, resets=[reset], falls=[(reset - 0.1, "fell before the reset")])
    assert tr.ground_at(reset - 0.2) == [down] and tr.ground_at(reset + 0.01) == [up]
    assert tr.fall_at(reset - 0.05) == "fell before the reset" and tr.fall_at(reset + 0.01) is None
    assert stepped.ground_at(reset) == [down, up]  # without the reset: one ground
