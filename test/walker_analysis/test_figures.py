"""`walker figures`: every figure is written, from offline runs and from a bag."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np

from walker_analysis import figures
from walker_analysis.limit_cycle import find_limit_cycle
from walker_analysis.offline import simulate_samples, write_run_bag
from walker_control.laws import make_law
from walker_sim.model import WalkerModel
from walker_sim.parameters import Feet, WalkerParameters


def _main(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = figures.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def _is_png(path: Path) -> bool:
    data = path.read_bytes()
    return data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_paper_figures_offline(tmp_path: Path) -> None:
    code, out, err = _main("--out", str(tmp_path))
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == sorted(
        [
            "fig3_virtual_gravity_ctr.png",
            "fig4_projections.png",
            "fig5_perpendicular_norm.png",
            "fig8_uvpdw_time_histories.png",
            "fig9_stick_diagrams.png",
            "fig10_virtual_gravity_semicircular.png",
            "fig12_virtual_flat_feet.png",
        ]
    )
    assert all(_is_png(p) for p in tmp_path.glob("*.png"))
    assert len(out.strip().splitlines()) == 7


def test_figures_from_a_bag(tmp_path: Path) -> None:
    model = WalkerModel(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5))
    law = make_law("uvpdw", model, phi=0.01)
    lc = find_limit_cycle(model, law.torque_flagged)
    assert lc.fixed_point is not None
    bag = write_run_bag(simulate_samples(model, law.torque_flagged, lc.fixed_point, 3.6), tmp_path / "bag")
    code, _out, err = _main(str(bag), "--out", str(tmp_path / "figs"))
    assert code == 0, err
    pngs = sorted((tmp_path / "figs").glob("*.png"))
    assert len(pngs) == 5 and all(_is_png(p) for p in pngs)


def test_window_covers_whole_steps() -> None:
    run = figures.gait_run(Feet.FLAT, "ctr", 0.02, 8.0, steps=2)
    w = figures.analyse(run, 2)
    s = run.samples
    assert w.start == 0  # offline runs start just after a heel strike
    assert s.theta1[w.stop - 1] > 0.0 > s.theta1[w.stop]  # ends at the second heel strike
    assert int(np.sum(np.diff(s.theta1[w.start : w.stop]) < 0.0)) == 1  # one heel strike inside


def test_bad_only_and_bad_bag(tmp_path: Path) -> None:
    code, _, err = _main("--out", str(tmp_path), "--only", "fig99")
    assert code == 2 and "fig99" in err and err.count("\n") == 1
    code, _, err = _main(str(tmp_path / "nope"), "--out", str(tmp_path))
    assert code == 1 and "no such bag" in err
