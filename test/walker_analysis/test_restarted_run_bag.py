"""A bag across a simulator restarted without a reset (its joint states' time goes back to 0):
`walker analyze` gives each run's steps, as the analysis node does live; `walker figures` draws
the first run and says so; `walker animate` refuses it with the reason. Before, the bag was read
as one run sorted by stamp, the two runs' samples interleaved, with no word of it."""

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


def test_animate_refuses_it_with_the_reason(restarted: Restarted, tmp_path: Path) -> None:
    bag, _ = restarted
    code, _out, err = _run(animate_cli.main, str(bag), "--out", str(tmp_path / "walk.gif"))
    assert code == 2, err
    assert err.count("\n") == 1 and "the bag holds 2 simulator runs" in err and "own bag" in err, err
    assert not (tmp_path / "walk.gif").exists()
