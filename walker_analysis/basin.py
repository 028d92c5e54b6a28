"""`walker basin`: the basin of attraction on the post-impact Poincare section.

The section is the state just after heel strike, theta2 = -theta1 (:mod:`walker_analysis.limit_cycle`),
a point on it z = (theta1, dtheta1, dtheta2). Two of the three coordinates span a grid
(``--x NAME:LO:HI:N --y NAME:LO:HI:N``, N points from LO to HI, both included); the third sits at
its fixed-point value. Each cell is walked from its state for up to ``--steps`` heel strikes:

* ``converged``: the post-impact state came within ``--tol`` (max norm over the three coordinates)
  of the fixed point; ``steps`` = heel strikes completed until then (0: the cell starts there);
* ``fell``: the walker fell as the simulator node defines it (:data:`walker_sim.hybrid.SIMULATOR_LIMITS`:
  hip below 0.5 l, stance leg beyond 1.2 rad, no heel strike for 3 s), with the reason;
* ``undecided``: neither within ``--steps``;
* ``error``: its integration failed (the dynamics too stiff or singular there for these
  parameters), with the reason and what to try; the other cells go on.

The cells run in coarse chunks (:func:`run_chunks`) on any ``concurrent.futures.Executor``
(local processes by default, ``--workers N``), in the grid's order whatever the completion order;
each chunk is one compiled batch (:func:`walker_sim.batch.simulate_batch`), not a Python call per
cell.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import csv
import functools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from walker_analysis import distributed, outputs
from walker_analysis.model_args import UsageError, add_model_arguments, model_and_law
from walker_sim.batch import ERROR, simulate_batch
from walker_sim.errors import IntegrationError
from walker_sim.hybrid import DEFAULT_TOLERANCES, SIMULATOR_LIMITS, Failure, engine_params, simulate_step
from walker_sim.integrator import Tolerances
from walker_sim.state import WalkerState

AXES = ("theta1", "dtheta1", "dtheta2")
AXIS_RANGE = {"theta1": (-1.2, 0.0), "dtheta1": (-20.0, 20.0), "dtheta2": (-20.0, 20.0)}  # open, closed
AXIS_UNIT = {"theta1": "rad", "dtheta1": "rad/s", "dtheta2": "rad/s"}
MAX_POINTS = 2000  # per axis
MAX_CELLS = 1_000_000
MAX_STEPS = 10_000
RTOL_RANGE = (1e-13, 1e-6)  # --rtol: tighter is round-off; 1e-6 is the accuracy Drake defaults to
CSV_FIELDS = ("ix", "iy", "theta1", "dtheta1", "dtheta2", "outcome", "steps", "reason")
OUTCOMES = ("converged", "fell", "undecided", ERROR)  # in basin_png's kind order
CANCEL_CHECK_CELLS = 16  # cells per sub-batch of a chunk running on Dask
Section = tuple[float, float, float]
Cell = tuple[int, int, Section]  # (ix, iy, post-impact section point)
CellResult = tuple[int, int, Section, str, int, str]  # + (outcome, steps, reason)

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class Axis:
    name: str
    lo: float
    hi: float
    n: int

    @property
    def values(self) -> list[float]:
        """n points from lo to hi, both included exactly."""
        step = (self.hi - self.lo) / (self.n - 1)
        return [self.lo + i * step for i in range(self.n - 1)] + [self.hi]


def parse_axis(flag: str, text: str) -> Axis:
    """'NAME:LO:HI:N' -> Axis, or UsageError naming the flag and the valid range."""
    parts = text.split(":")
    if len(parts) != 4:
        raise UsageError(f"{flag} {text!r}: expected NAME:LO:HI:N, e.g. dtheta1:0.8:1.4:50")
    name, lo_t, hi_t, n_t = (p.strip() for p in parts)
    if name not in AXES:
        raise UsageError(f"{flag} {text!r}: axis {name!r} does not exist: expected one of {', '.join(AXES)}")
    low, high = AXIS_RANGE[name]
    unit = AXIS_UNIT[name]
    valid = (
        f"LO < HI within ({low:g}, {high:g}) {unit} (a post-impact stance angle)"
        if name == "theta1"
        else f"LO < HI within [{low:g}, {high:g}] {unit}"
    )
    try:
        lo, hi = float(lo_t), float(hi_t)
    except ValueError:
        raise UsageError(f"{flag} {text!r}: LO and HI must be numbers: expected {valid}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise UsageError(f"{flag} {text!r}: LO and HI must be finite: expected {valid}")
    inside = (low < lo and hi < high) if name == "theta1" else (low <= lo and hi <= high)
    if not inside:
        raise UsageError(f"{flag} {text!r}: out of range: expected {valid}")
    if not lo < hi:
        raise UsageError(f"{flag} {text!r}: an empty grid: expected {valid}")
    try:
        n = int(n_t)
    except ValueError:
        raise UsageError(
            f"{flag} {text!r}: N={n_t!r} is not an integer: expected 2 <= N <= {MAX_POINTS}"
        ) from None
    if not 2 <= n <= MAX_POINTS:
        raise UsageError(
            f"{flag} {text!r}: N={n}: expected 2 <= N <= {MAX_POINTS} points (LO and HI included)"
        )
    return Axis(name, lo, hi, n)


def grid(x: Axis, y: Axis, fixed_point: Section) -> list[Cell]:
    """The cells, row by row (y outer, x inner); the coordinate on no axis at its fixed-point value."""
    ix_, iy_ = AXES.index(x.name), AXES.index(y.name)
    cells = []
    for iy, yv in enumerate(y.values):
        for ix, xv in enumerate(x.values):
            z = list(fixed_point)
            z[ix_], z[iy_] = xv, yv
            cells.append((ix, iy, (z[0], z[1], z[2])))
    return cells


def deviation(z: Section, fixed_point: Section) -> float:
    return max(abs(a - b) for a, b in zip(z, fixed_point, strict=True))


def walk_cell(
    model: Any, law: Callable[[float, float, float, float], tuple[float, float, bool]],
    z: Section, fixed_point: Section, steps: int, tol: float, tolerances: Tolerances | None = None,
) -> tuple[str, int, str]:  # fmt: skip
    """(outcome, heel strikes completed, reason) of one cell."""
    if deviation(z, fixed_point) < tol:
        return "converged", 0, ""
    state = WalkerState(z[0], -z[0], z[1], z[2])
    t = 0.0
    for k in range(steps):
        try:
            out = simulate_step(model, law, state, t, limits=SIMULATOR_LIMITS, tolerances=tolerances)
        except IntegrationError as exc:  # as the batch says it (its rows do not keep the time)
            return ERROR, k, str(type(exc)(exc.what, None, exc.state, f"in step {k + 1}", exc.detail, k + 1))
        if isinstance(out, Failure):
            return "fell", k, f"{out.kind.value}: {out.message}"
        state, t = out.next_start, t + out.period
        if deviation((state.theta1, state.dtheta1, state.dtheta2), fixed_point) < tol:
            return "converged", k + 1, ""
    return "undecided", steps, ""


@dataclass(frozen=True)
class BasinJob:
    """Everything a worker needs (picklable): the model flags, the fixed point, --steps, --tol,
    --rtol."""

    model_args: dict[str, Any]
    fixed_point: Section
    steps: int
    tol: float
    rtol: float = DEFAULT_TOLERANCES.rtol

    @property
    def tolerances(self) -> Tolerances:
        return Tolerances(rtol=self.rtol, atol=self.rtol)


@functools.cache
def _model_and_law(items: tuple[tuple[str, Any], ...]) -> tuple[Any, Any]:
    model, law = model_and_law(argparse.Namespace(**dict(items)))
    return model, law.torque_flagged


def run_chunk(job: BasinJob, cells: Sequence[Cell], parallel: bool = False) -> list[CellResult]:
    """Walk the cells of one chunk in one compiled batch (a module-level function: picklable for
    any executor); the same outcomes, steps and reasons as :func:`walk_cell` cell by cell."""
    model, law = _model_and_law(tuple(sorted(job.model_args.items())))
    params = engine_params(model, law, SIMULATOR_LIMITS, job.tolerances)
    # Under Dask, in sub-batches that look between them whether the run was cancelled (a
    # cancelled task keeps its worker's thread until it returns); elsewhere in one.
    size = CANCEL_CHECK_CELLS if distributed.in_dask_task() else max(1, len(cells))
    out: list[CellResult] = []
    for first in range(0, len(cells), size):
        distributed.stop_if_cancelled()
        part = cells[first : first + size]
        starts = np.array([(z[0], -z[0], z[1], z[2]) for _, _, z in part])
        res = simulate_batch(
            params, starts, job.steps, job.fixed_point, job.tol, parallel, record_errors=True
        )
        outcomes, steps = res.outcome.tolist(), res.steps.tolist()
        out.extend(
            (
                ix,
                iy,
                z,
                res.outcome_name(i),
                steps[i],
                res.reason(i, model, SIMULATOR_LIMITS) if outcomes[i] == 2 else "",
            )
            for i, (ix, iy, z) in enumerate(part)
        )
    return out


def run_chunks(
    fn: Callable[[T], R],
    chunks: Sequence[T],
    executor: cf.Executor | None,
    on_done: Callable[[int, R], None] | None = None,
    make_executor: Callable[[], cf.Executor] | None = None,
) -> list[R]:
    """fn over the chunks, on ``executor`` (None: in this process), results in the chunks' order;
    ``on_done(index, result)`` as each chunk completes; lost chunks rerun
    (:func:`walker_analysis.distributed.run_chunks`)."""
    return distributed.run_chunks(fn, chunks, executor, on_done, make_executor)


def split(cells: Sequence[Cell], workers: int, chunk_size: int | None = None) -> list[list[Cell]]:
    """Coarse chunks: about 8 per worker, at most 250 cells each."""
    size = chunk_size or max(1, min(250, math.ceil(len(cells) / (8 * workers))))
    return [list(cells[i : i + size]) for i in range(0, len(cells), size)]


class Progress:
    """A one-line progress bar on stderr, updated per finished chunk."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.done, self.enabled = total, 0, enabled
        self.t0 = time.monotonic()

    def __call__(self, index: int, result: Sequence[CellResult]) -> None:
        self.done += len(result)
        if not self.enabled:
            return
        full = int(30 * self.done / max(1, self.total))
        sys.stderr.write(
            f"\rbasin [{'#' * full}{'.' * (30 - full)}] {self.done}/{self.total} cells"
            f" ({time.monotonic() - self.t0:.1f} s)"
        )
        if self.done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


# --- the command ------------------------------------------------------------------------------
def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("basin", help="basin of attraction on the post-impact section (CSV + PNG)")
    add_model_arguments(p)
    p.add_argument(
        "--x", required=True, metavar="NAME:LO:HI:N", help=f"x axis, NAME one of {', '.join(AXES)}"
    )
    p.add_argument("--y", required=True, metavar="NAME:LO:HI:N", help="y axis (another coordinate)")
    p.add_argument(
        "--steps", default="40", help=f"heel strikes per cell at most (1..{MAX_STEPS}, default 40)"
    )
    p.add_argument(
        "--tol", default="1e-3", help="converged: max norm distance to the fixed point (0 < TOL < 1)"
    )
    p.add_argument(
        "--rtol",
        default=None,
        help=(
            "the integrator's local error tolerance (relative = absolute), "
            f"{RTOL_RANGE[0]:g}..{RTOL_RANGE[1]:g}; default {DEFAULT_TOLERANCES.rtol:g}, as every path. "
            "1e-8 takes about 1.7x less integration CPU and locates each heel strike within 1e-9 s "
            "of the default's; "
            "1e-9 keeps the heel-strike times within 1e-9 s over 20 steps"
        ),
    )
    p.add_argument("--out", default=".", metavar="DIR", help="where basin.csv and basin.png go (default .)")
    p.add_argument("--workers", default=None, help="local worker processes (default: the CPU count)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the chunks on this dask.distributed scheduler's workers instead of local processes",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def _int_flag(flag: str, text: str, low: int, high: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise UsageError(f"{flag} {text!r}: expected an integer in [{low}, {high}]") from None
    if not low <= value <= high:
        raise UsageError(f"{flag} {value}: expected an integer in [{low}, {high}]")
    return value


def parse_tol(text: str) -> float:
    try:
        tol = float(text)
    except ValueError:
        tol = math.nan
    if not (math.isfinite(tol) and 0.0 < tol < 1.0):
        raise UsageError(f"--tol {text!r}: expected a finite number with 0 < TOL < 1")
    return tol


def parse_rtol(text: str | None) -> float:
    """--rtol: the engine's default when not given."""
    if text is None:
        return DEFAULT_TOLERANCES.rtol
    try:
        rtol = float(text)
    except ValueError:
        rtol = math.nan
    lo, hi = RTOL_RANGE
    if not (math.isfinite(rtol) and lo <= rtol <= hi):
        raise UsageError(f"--rtol {text!r}: expected a number in [{lo:g}, {hi:g}]")
    return rtol


def _model_dict(args: argparse.Namespace) -> dict[str, Any]:
    skip = {"func", "x", "y", "steps", "tol", "rtol", "out", "workers", "json", "no_progress", "command"}
    return {k: v for k, v in vars(args).items() if k not in skip}


def run(args: argparse.Namespace) -> int:
    from walker_analysis.limit_cycle import find_limit_cycle, to_section

    x, y = parse_axis("--x", args.x), parse_axis("--y", args.y)
    if x.name == y.name:
        raise UsageError(f"--x and --y are both {x.name}: expected two different axes of {', '.join(AXES)}")
    if x.n * y.n > MAX_CELLS:
        raise UsageError(f"--x/--y: {x.n} x {y.n} = {x.n * y.n} cells: expected at most {MAX_CELLS}")
    steps = _int_flag("--steps", args.steps, 1, MAX_STEPS)
    if args.scheduler is not None:
        distributed.check_scheduler_address(args.scheduler)
    tol = parse_tol(args.tol)
    rtol = parse_rtol(args.rtol)
    workers = (
        _int_flag("--workers", args.workers, 1, 256) if args.workers is not None else (os.cpu_count() or 1)
    )
    model, law = model_and_law(args)
    try:
        out = outputs.out_dir(args.out)
    except outputs.OutputError as exc:
        return outputs.report("basin", exc)
    t0 = time.monotonic()
    cycle = find_limit_cycle(model, law.torque_flagged)
    if not cycle.converged or cycle.fixed_point is None:
        print(f"walker basin: no gait to map the basin of: {cycle.reason}", file=sys.stderr)
        return 1
    fp = to_section(cycle.fixed_point)
    cells = grid(x, y, fp)
    job = BasinJob(_model_dict(args), fp, steps, tol, rtol)
    chunks = split(cells, workers)
    progress = Progress(len(cells), not args.no_progress)
    fn = functools.partial(run_chunk, job)

    try:
        with distributed.open_executor(workers, args.scheduler) as ex:
            parts = run_chunks(fn, chunks, ex, progress, lambda: distributed.process_pool(workers))
    except KeyboardInterrupt:
        return distributed.interrupted("basin", progress.done, len(cells), "cells", progress.enabled)
    results = [r for part in parts for r in part]
    wall = time.monotonic() - t0
    csv_path, png_path = out / "basin.csv", out / "basin.png"
    title = ", ".join(
        [f"{args.feet} feet, R = {model.params.radius:g} m, slope {model.params.slope:g} rad"]
        + [f"{k} {v}" for k, v in law.describe().items() if k != "torque_limit"]
        + [f"{steps} steps, tol {tol:g}" + (f", rtol {rtol:g}" if rtol != DEFAULT_TOLERANCES.rtol else "")]
    )
    try:
        write_csv(results, csv_path)
        plot(results, x, y, fp, png_path, title)
    except outputs.OutputError as exc:
        return outputs.report("basin", exc)
    counts = {k: sum(1 for r in results if r[3] == k) for k in OUTCOMES}
    summary = {
        "cells": len(results),
        **counts,
        "fixed_point": dict(zip(AXES, fp, strict=True)),
        "stable": cycle.stable,
        "x": {"name": x.name, "lo": x.lo, "hi": x.hi, "n": x.n},
        "y": {"name": y.name, "lo": y.lo, "hi": y.hi, "n": y.n},
        "steps": steps,
        "tol": tol,
        "rtol": rtol,
        "workers": workers,
        "chunks": len(chunks),
        "wall_time": wall,
        "heel_strikes": sum(r[4] for r in results),
        "csv": str(csv_path),
        "png": str(png_path),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        errors = (
            f", {counts[ERROR]} whose integration failed (see the reason in the CSV)" if counts[ERROR] else ""
        )
        print(
            f"{len(results)} cells: {counts['converged']} converged, {counts['fell']} fell, "
            f"{counts['undecided']} undecided{errors} in {wall:.1f} s; wrote {csv_path} and {png_path}"
        )
    return 0


def write_csv(results: Sequence[CellResult], path: Path) -> None:
    """One row per cell, coordinates at full precision (repr); written whole, then renamed.

    The same bytes as ``csv.writer`` (QUOTE_MINIMAL; a reason with a carriage return is quoted
    too, so it reads back), built as one string: csv.writer took 0.2-0.3 s of a 200 x 200 map,
    after the workers, on the critical path. A grid has few distinct coordinates, outcomes and
    reasons: each is formatted once."""
    quoted: dict[str, str] = {}
    number: dict[float, str] = {}

    def text(s: str) -> str:
        q = quoted.get(s)
        if q is None:
            q = quoted[s] = '"' + s.replace('"', '""') + '"' if any(c in s for c in ',"\r\n') else s
        return q

    def num(v: float) -> str:
        if v == 0.0:  # 0.0 and -0.0 are one dict key
            return repr(v)
        r = number.get(v)
        if r is None:
            r = number[v] = repr(v)
        return r

    lines = [",".join(CSV_FIELDS)]
    for ix, iy, z, outcome, steps, reason in results:
        lines.append(f"{ix},{iy},{num(z[0])},{num(z[1])},{num(z[2])},{text(outcome)},{steps},{text(reason)}")
    lines.append("")
    outputs.write_text(path, "\n".join(lines))


def read_csv(path: Path) -> list[CellResult]:
    """The inverse of :func:`write_csv`."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [
        (
            int(r["ix"]),
            int(r["iy"]),
            (float(r["theta1"]), float(r["dtheta1"]), float(r["dtheta2"])),
            r["outcome"],
            int(r["steps"]),
            r["reason"],
        )
        for r in rows
    ]


def plot(results: Sequence[CellResult], x: Axis, y: Axis, fp: Section, path: Path, title: str) -> None:
    """basin.png (:mod:`walker_analysis.basin_png`): converged cells shaded by heel strikes to
    converge, fell, undecided and error cells, the fixed point."""
    from walker_analysis import basin_png

    steps = np.full((y.n, x.n), np.nan)
    kind = np.zeros((y.n, x.n), dtype=np.int64)  # 0 converged, 1 fell, 2 undecided, 3 error
    code = {name: i for i, name in enumerate(OUTCOMES)}
    for ix, iy, _, outcome, n, _ in results:
        if outcome == "converged":
            steps[iy, ix] = n
        kind[iy, ix] = code[outcome]

    def span(a: Axis) -> basin_png.AxisSpan:  # the outer cell edges of a uniform axis
        half = 0.5 * (a.hi - a.lo) / (a.n - 1)
        return basin_png.AxisSpan(f"{a.name}(0+) [{AXIS_UNIT[a.name]}]", a.lo - half, a.hi + half)

    point = (fp[AXES.index(x.name)], fp[AXES.index(y.name)])
    basin_png.draw(path, kind, steps, span(x), span(y), point, title)


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("basin", argv)


if __name__ == "__main__":
    sys.exit(main())
