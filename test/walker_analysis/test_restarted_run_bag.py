"""A bag across a simulator restarted without a reset (its joint states' time goes back to 0):
`walker analyze` gives each run's steps, as the analysis node does live; `walker figures` and
`walker animate` show the first run and say so. Before, the bag was read as one run sorted by
stamp, the two runs' samples interleaved, with no word of it."""

from __future__ import annotations

import io
import json
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from walker_analysis import figures
from walker_analysis.animate import cli as animate_cli
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.run_bag import write_run_bag
from walker_analysis.sampled_run import SampledRun, simulate_samples
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters

Restarted = tuple[Path, SampledRun]  # the bag, the first run


@pytest.fixture(scope="module")
def restarted(tmp_path_factory: pytest.TempPathFactory) -> Restarted:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    first = simulate_samples(model, law.torque_flagged, lc.fixed_point, 1.6)
    second = simulate_samples(model, law.torque_flagged, lc.fixed_point, 2.6)
    both = SampledRun(**{**vars(first), "later_runs": [second]})
    return write_run_bag(both, tmp_path_factory.mktemp("restart") / "bag"), first


def _run(main: object, *argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(list(argv))  # type: ignore[operator]
    return int(code), out.getvalue(), err.getvalue()


def test_analyze_gives_each_runs_steps_and_says_so(restarted: Restarted, analyze: object) -> None:
    bag, _ = restarted
    code, out, err = analyze(str(bag), "--json")  # type: ignore[operator]
    assert code == 0, err
    steps = json.loads(out)["steps"]
    assert [s["step"] for s in steps] == [1, 1, 2, 3] and [s["partial"] for s in steps][:2] == [True, True]
    assert all(s["period"] > 0.0 and s["speed"] > 0.0 for s in steps)  # none across the restart
    assert steps[1]["t_start"] == 0.0 and steps[0]["t_start"] == 0.0
    assert err.count("\n") == 1 and f"{bag} holds 2 simulator runs" in err and "time goes back" in err


def test_figures_draw_the_first_run_and_say_so(restarted: Restarted, tmp_path: Path) -> None:
    bag, first = restarted
    code, _out, err = _run(figures.main, str(bag), "--out", str(tmp_path / "figs"), "--only", "fig4")
    assert code == 0, err
    assert f"walker figures: {bag} holds 2 simulator runs" in err
    assert f"figures of the first only (t = 0 to {float(first.samples.t[-1]):.3f} s)" in err
    assert any((tmp_path / "figs").iterdir())


def test_animate_shows_the_first_run_and_says_so(restarted: Restarted, tmp_path: Path) -> None:
    bag, _ = restarted
    code, _out, err = _run(animate_cli.main, str(bag), "--out", str(tmp_path / "walk.gif"))
    assert code == 0, err
    assert f"walker animate: {bag} holds 2 simulator runs" in err and "an animation of the first only" in err
    assert (tmp_path / "walk.gif").stat().st_size > 0


def test_the_animations_overlays_stop_at_the_next_runs_first_state(tmp_path: Path) -> None:
    # The runs' sim times repeat: a fall event of the second run at t = 0.5 s would be drawn in
    # the first run's animation at t = 0.5 s. It is cut where the second run's states begin.
    from walker_analysis.animate.sources import track_from_bag
    from walker_analysis.bag.writer import BagWriter
    from walker_analysis.codec import encode_string
    from walker_analysis.run_bag import _write_samples, run_topics

    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    runs = [simulate_samples(model, law.torque_flagged, lc.fixed_point, d) for d in (1.6, 1.0)]
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        for name, type_name in run_topics():
            w.add_topic(f"/walker/{name}", type_name)
        description = {**runs[0].params.to_dict(), "rate": 500.0, "mode": "lockstep"}
        w.write("/walker/model_description", encode_string(json.dumps(description)), 0)
        log_ns = _write_samples(w, "/walker", runs[0], 0)
        fall = {"event": "fall", "time": 1.2, "reason": "first run's"}
        w.write("/walker/status", encode_string(json.dumps(fall)), 1_200_000_000)
        second = _write_samples(w, "/walker", runs[1], log_ns)
        fall = {"event": "fall", "time": 0.5, "reason": "second run's"}
        w.write("/walker/status", encode_string(json.dumps(fall)), second + 1)
    notes: list[str] = []
    track = track_from_bag(bag, warn=notes.append)
    assert track.falls == [(1.2, "first run's")]
    assert len(notes) == 1 and "holds 2 simulator runs" in notes[0]


def test_a_bag_whose_time_jumps_back_at_every_other_state_is_read_as_that_many_runs(
    tmp_path: Path, analyze: object
) -> None:
    # Hostile or broken stamps: every jump back is a new run; the bag is still read, each run
    # analysed (none has a step), with the one line saying how many there are.
    from walker_analysis.bag.writer import BagWriter
    from walker_analysis.codec import encode_joint_state, encode_string
    from walker_analysis.run_bag import load_bag, run_topics

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        for name, type_name in run_topics():
            w.add_topic(f"/walker/{name}", type_name)
        w.write("/walker/model_description", encode_string(json.dumps(WalkerParameters().to_dict())), 0)
        for k in range(2000):
            stamp = (k % 2) * 10_000_000_000 + k * 1000
            state = encode_joint_state(stamp, (-0.3, 0.6), (1.0, 0.5), (0.0, 0.0))
            w.write("/walker/joint_states", state, k * 1000 + 1)
    run = load_bag(bag)
    assert len(run.runs()) == 1000 and all(len(r.samples) == 2 for r in run.runs())
    code, out, err = analyze(str(bag), "--json")  # type: ignore[operator]
    assert code == 0 and json.loads(out) == {"steps": []}, err
    assert err.count("\n") == 1 and f"{bag} holds 1000 simulator runs" in err
