"""`walker basin` (walker_analysis.basin): grid, cell outcomes, chunked execution in order, the
files it writes, bad input."""

from __future__ import annotations

import concurrent.futures as cf
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import walker_analysis.basin as basin
from walker_analysis.cli import main
from walker_control.laws import make_law
from walker_sim.hybrid import StepRecord, simulate, simulate_step
from walker_sim.integrator import Tolerances
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.state import WalkerState

FP = (-0.3001310130093143, 1.1185826004828414, 0.8408012079056443)  # default UVPDW gait, post-impact


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = int(exc.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_axis_points_include_both_ends_and_the_grid_fixes_the_third_coordinate() -> None:
    a = basin.parse_axis("--x", "dtheta1:0.8:1.4:7")
    assert a.values[0] == 0.8 and a.values[-1] == 1.4 and len(a.values) == 7
    b = basin.parse_axis("--y", " theta1 : -0.4 : -0.2 : 3")
    cells = basin.grid(a, b, FP)
    assert len(cells) == 21
    assert cells[0] == (0, 0, (-0.4, 0.8, FP[2]))
    assert cells[-1] == (6, 2, (-0.2, 1.4, FP[2]))
    assert [c[:2] for c in cells[:8]] == [(i, 0) for i in range(7)] + [(0, 1)]


def test_cell_outcomes_are_what_walking_gives() -> None:
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    assert basin.walk_cell(model, law, FP, FP, 40, 1e-3) == ("converged", 0, "")
    z = (FP[0], FP[1] + 0.05, FP[2] - 0.1)
    outcome, steps, reason = basin.walk_cell(model, law, z, FP, 40, 1e-3)
    assert outcome == "converged" and steps > 3 and reason == ""
    # replay: within tol after `steps` heel strikes, not after one fewer
    state, devs = WalkerState(z[0], -z[0], z[1], z[2]), []
    for _ in range(steps):
        rec = simulate_step(model, law, state)
        assert isinstance(rec, StepRecord)
        state = rec.next_start
        devs.append(basin.deviation((state.theta1, state.dtheta1, state.dtheta2), FP))
    assert devs[-1] < 1e-3 <= devs[-2]
    assert basin.walk_cell(model, law, z, FP, steps - 1, 1e-3) == ("undecided", steps - 1, "")
    outcome, steps, reason = basin.walk_cell(model, law, (FP[0], 0.5, FP[2]), FP, 40, 1e-3)
    assert (
        outcome == "fell" and steps == 0 and reason.split(":")[0] in ("fall", "singularity", "no-heel-strike")
    )


class ReversedExecutor(cf.Executor):
    """Completes the submitted work in reverse order (what a real pool may do)."""

    def __init__(self) -> None:
        self.pending: list[tuple[cf.Future[Any], Callable[..., Any], tuple[Any, ...]]] = []

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> cf.Future[Any]:
        fut: cf.Future[Any] = cf.Future()
        self.pending.append((fut, fn, args))
        if len(self.pending) == 4:
            for f, g, a in reversed(self.pending):
                f.set_result(g(*a))
        return fut


def test_run_chunks_keeps_the_order_and_reports_each_chunk() -> None:
    seen: list[int] = []
    chunks = [[1, 2], [3], [4, 5, 6], [7]]
    out = basin.run_chunks(sum, chunks, ReversedExecutor(), lambda i, r: seen.append(i))
    assert out == [3, 3, 15, 7]
    assert sorted(seen) == [0, 1, 2, 3]
    assert basin.run_chunks(sum, chunks, None) == [3, 3, 15, 7]
    with cf.ThreadPoolExecutor(2) as pool:
        assert basin.run_chunks(sum, chunks, pool) == [3, 3, 15, 7]


def test_chunks_are_coarse_and_cover_every_cell() -> None:
    cells = [(i, 0, (0.0, 0.0, 0.0)) for i in range(10_000)]
    chunks = basin.split(cells, 2)
    assert all(len(c) == 250 for c in chunks) and sum(len(c) for c in chunks) == 10_000
    assert [c for ch in basin.split(cells[:7], 2) for c in ch] == cells[:7]


def test_basin_end_to_end_same_with_one_or_two_workers(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    args = ["basin", "--x", "dtheta1:0.9:1.3:3", "--y", "dtheta2:0.6:1.0:3", "--json", "--no-progress"]
    code, out1, _ = run(capsys, *args, "--workers", "1", "--out", str(tmp_path / "a"))
    assert code == 0
    code, out2, _ = run(capsys, *args, "--workers", "2", "--out", str(tmp_path / "b"))
    assert code == 0
    s1, s2 = json.loads(out1), json.loads(out2)
    assert s1["cells"] == 9 == s1["converged"] + s1["fell"] + s1["undecided"]
    assert s1["fixed_point"] == s2["fixed_point"]
    # the default gait's fixed point, to the engine regression's 1e-10
    assert list(s1["fixed_point"]) == list(basin.AXES)
    assert all(abs(s1["fixed_point"][k] - v) < 1e-10 for k, v in zip(basin.AXES, FP, strict=True))
    for key in ("cells", "converged", "fell", "undecided", "heel_strikes"):
        assert s1[key] == s2[key]
    assert (tmp_path / "a" / "basin.csv").read_text() == (tmp_path / "b" / "basin.csv").read_text()
    rows = basin.read_csv(tmp_path / "a" / "basin.csv")
    assert [r[:2] for r in rows] == [(ix, iy) for iy in range(3) for ix in range(3)]
    fp0 = s1["fixed_point"]["theta1"]
    assert rows[4][2] == (fp0, 1.1, 0.8) and rows[4][3] == "converged"  # full precision round trip
    fp = (fp0, s1["fixed_point"]["dtheta1"], s1["fixed_point"]["dtheta2"])
    cells = basin.grid(
        basin.parse_axis("--x", "dtheta1:0.9:1.3:3"), basin.parse_axis("--y", "dtheta2:0.6:1.0:3"), fp
    )
    assert [r[2] for r in rows] == [c[2] for c in cells]
    assert (tmp_path / "a" / "basin.png").stat().st_size > 10_000
    assert not list((tmp_path / "a").glob("*.tmp"))


def test_csv_is_what_csv_writer_writes_and_reads_back(tmp_path: Path) -> None:
    """write_csv builds the file as one string: byte for byte csv.writer's (QUOTE_MINIMAL, "\\n"),
    with -0.0 kept apart from 0.0 (one dict key), and reasons that need quoting read back."""
    import csv
    import io
    import random

    rng = random.Random(7)
    reasons = ["", "fall: the hip dropped below 0.5 l", 'a, "quoted" reason', "two\nlines"]
    rows: list[basin.CellResult] = []
    for i in range(3000):
        z0 = rng.choice([0.0, -0.0, -0.25, rng.uniform(-1.2, 0.0)])
        z = (z0, rng.choice([-0.0, 1.1, rng.uniform(-20, 20)]), rng.uniform(-20, 20))
        rows.append(
            (
                i % 60,
                i // 60,
                z,
                rng.choice(["converged", "fell", "undecided"]),
                rng.randint(0, 40),
                rng.choice(reasons),
            )
        )
    basin.write_csv(rows, tmp_path / "basin.csv")
    want = io.StringIO(newline="")
    w = csv.writer(want, lineterminator="\n")
    w.writerow(basin.CSV_FIELDS)
    for ix, iy, z, outcome, steps, reason in rows:
        w.writerow([ix, iy, repr(z[0]), repr(z[1]), repr(z[2]), outcome, steps, reason])
    assert (tmp_path / "basin.csv").read_bytes() == want.getvalue().encode()
    back = basin.read_csv(tmp_path / "basin.csv")
    assert back == rows
    assert [str(r[2][0]) for r in back] == [str(r[2][0]) for r in rows]  # the sign of -0.0 too
    # a carriage return in a reason is quoted as well (csv.writer with "\\n" lines would not), so
    # it reads back
    cr = [(0, 0, (-0.3, 1.0, 0.5), "fell", 1, "odd\rreason")]
    basin.write_csv(cr, tmp_path / "cr.csv")
    assert basin.read_csv(tmp_path / "cr.csv") == cr


def test_basin_text_summary_and_progress(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(
        capsys, "basin", "--x", "theta1:-0.32:-0.28:2", "--y", "dtheta1:1.1:1.15:2", "--steps", "3",
        "--workers", "1", "--out", str(tmp_path),
    )  # fmt: skip
    assert code == 0 and out.startswith("4 cells: ") and "basin.csv" in out
    assert "basin [" in err and "4/4 cells" in err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--x", "theta3:0:1:5"], "axis 'theta3' does not exist: expected one of theta1, dtheta1, dtheta2"),
        (["--x", "dtheta1:nan:1:5"], "LO and HI must be finite: expected LO < HI within [-20, 20] rad/s"),
        (["--x", "dtheta1:1:1:5"], "an empty grid"),
        (["--x", "dtheta1:1.2:1.0:5"], "an empty grid"),
        (["--x", "dtheta1:0.8:1.2:1"], "N=1: expected 2 <= N <= 2000"),
        (["--x", "dtheta1:0.8:1.2:0"], "N=0: expected 2 <= N <= 2000"),
        (["--x", "dtheta1:0.8:1.2:2.5"], "N='2.5' is not an integer"),
        (["--x", "dtheta1:0.8:1.2:99999"], "N=99999"),
        (["--x", "dtheta1:-50:1.2:5"], "out of range: expected LO < HI within [-20, 20] rad/s"),
        (["--x", "theta1:-0.3:0.1:5"], "expected LO < HI within (-1.2, 0) rad"),
        (["--x", "dtheta1:0.8:1.2"], "expected NAME:LO:HI:N"),
        (["--x", "dtheta1:a:1.2:5"], "LO and HI must be numbers"),
        (["--y", "dtheta1:0.8:1.2:5"], "--x and --y are both dtheta1"),
        (["--x", "dtheta1:0.8:1.2:2000", "--y", "dtheta2:0:1:2000"], "at most 1000000"),
        (["--steps", "0"], "--steps 0: expected an integer in [1, 10000]"),
        (["--steps", "nan"], "--steps 'nan': expected an integer"),
        (["--tol", "nan"], "--tol 'nan': expected a finite number with 0 < TOL < 1"),
        (["--tol", "0"], "--tol '0'"),
        (["--tol", "2"], "--tol '2'"),
        (["--workers", "0"], "--workers 0: expected an integer in [1, 256]"),
        (["--rtol", "1e-3"], "--rtol '1e-3': expected a number in [1e-13, 1e-06]"),
        (["--rtol", "0"], "--rtol '0'"),
        (["--rtol", "nan"], "--rtol 'nan'"),
        (["--rtol", "fast"], "--rtol 'fast'"),
        (["--phi", "inf"], "--phi"),
    ],
)
def test_basin_bad_input(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, args: list[str], needle: str
) -> None:
    base = {"--x": "dtheta1:0.8:1.2:5", "--y": "dtheta2:0.5:1.0:5"}
    for flag, value in zip(args[::2], args[1::2], strict=True):
        base[flag] = value
    flat = [s for kv in base.items() for s in kv]
    code, out, err = run(capsys, "basin", *flat, "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    last = err.strip().splitlines()[-1]
    assert needle in last, last
    assert not (tmp_path / "o").exists()


def test_rtol_trades_accuracy_the_map_does_not_see(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """--rtol 1e-8 (the fast setting the help names): the same outcome in every cell of a grid
    across the basin's edge, each cell as walk_cell gives it at that tolerance, and heel strikes
    located within 1e-9 s of the default's along a disturbed 20-step walk."""
    args = ["basin", "--x", "theta1:-0.40:-0.22:6", "--y", "dtheta2:0.5:1.2:5", "--json", "--no-progress"]
    code, out_default, _ = run(capsys, *args, "--workers", "1", "--out", str(tmp_path / "a"))
    assert code == 0
    code, out_fast, _ = run(capsys, *args, "--workers", "1", "--rtol", "1e-8", "--out", str(tmp_path / "b"))
    assert code == 0
    s_default, s_fast = json.loads(out_default), json.loads(out_fast)
    assert s_default["rtol"] == 1e-11 and s_fast["rtol"] == 1e-8
    assert 0 < s_default["fell"] < s_default["cells"]  # the grid crosses the basin's edge
    rows_default = basin.read_csv(tmp_path / "a" / "basin.csv")
    rows_fast = basin.read_csv(tmp_path / "b" / "basin.csv")
    assert [r[3] for r in rows_default] == [r[3] for r in rows_fast]
    model = WalkerModel(WalkerParameters())
    law = make_law("uvpdw", model, phi=0.01).torque_flagged
    loose = Tolerances(rtol=1e-8, atol=1e-8)
    for row in rows_fast[::7]:
        assert basin.walk_cell(model, law, row[2], FP, 40, 1e-3, loose) == row[3:]
    # the help's figures: 1e-8 locates each heel strike within 1e-9 s of the default (its period);
    # 1e-9 keeps the heel-strike times within 1e-9 s over 20 steps (measured: 4.7e-10 s and
    # 6.8e-10 s on the default gait)
    start = WalkerState(FP[0] + 0.01, -FP[0] - 0.01, FP[1], FP[2] - 0.1)
    a, _ = simulate(model, law, start, 20)
    b, _ = simulate(model, law, start, 20, tolerances=loose)
    c, _ = simulate(model, law, start, 20, tolerances=Tolerances(rtol=1e-9, atol=1e-9))
    assert len(a) == len(b) == len(c) == 20
    assert max(abs(x.period - y.period) for x, y in zip(a, b, strict=True)) < 1e-9
    assert max(abs((x.t_start + x.period) - (y.t_start + y.period)) for x, y in zip(a, c, strict=True)) < 1e-9
