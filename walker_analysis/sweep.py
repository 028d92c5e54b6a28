"""``walker sweep``: the limit cycle along a parameter (mu, phi or the foot radius).

At each value the period-1 fixed point of the heel-strike Poincare map is found by Newton's
method (:func:`walker_analysis.limit_cycle.find_limit_cycle`), continued from the previous value's
fixed point (a secant predictor once two are known); where continuation fails, a fresh grid
search is tried. A value whose integration fails (the parameters make the dynamics too stiff or
singular) gets its row with the reason; the sweep goes on. The values are split into contiguous
chunks of CHUNK_VALUES, each continuing along itself, run on local worker processes
(``--workers``) or a Dask cluster (``--scheduler``) through :mod:`walker_analysis.distributed`:
the chunking does not depend on where they run, so the rows are the same either way. Every
value gets a CSV row -- unconverged ones with the reason -- and a PNG plots speed, period,
specific resistance (Eq. 24) and the largest Floquet multiplier.

Two parameters (``--param2 NAME --values2 ...``): one chunk per value of the second parameter,
continued along the first; one CSV and heat maps of speed, specific resistance and the largest
Floquet multiplier (and the max forward push with ``--metrics robustness``).
"""

from __future__ import annotations

import argparse
import copy
import csv
import functools
import io
import math
import os
import re
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from walker_analysis import distributed, outputs
from walker_analysis.model_args import UsageError, add_model_arguments, controller_name, model_and_law
from walker_analysis.sweep_plots import plot, plot_map, plot_robustness
from walker_sim.errors import IntegrationError, WalkerSimError
from walker_sim.parameters import Feet

MAX_POINTS = 1000
MAX_CELLS = 10_000  # of a two-parameter map
CHUNK_VALUES = 16  # values per chunk of a one-parameter sweep
PARAMS = ("mu", "phi", "radius")
CSV_FIELDS = (
    "index",
    "param",
    "value",
    "param2",
    "value2",
    "converged",
    "stable",
    "period",
    "step_length",
    "speed",
    "specific_resistance",
    "input_work",
    "impact_loss",
    "max_multiplier",
    "theta1",
    "dtheta1",
    "dtheta2",
    "iterations",
    "residual",
    "start",
    "reason",
)
ROBUSTNESS_FIELDS = (  # --metrics robustness (walker_analysis.robustness, --after 20)
    "max_push_forward",
    "max_push_backward",
    "max_step_down",
    "max_step_up",
    "gait_sensitivity_norm",
    "recovery_steps",
)


def _negated(number: str) -> str:
    """A number as written, with the other sign (for a suggestion that keeps the user's digits)."""
    number = number.strip()
    return number[1:] if number.startswith("-") else "-" + number.removeprefix("+")


def parse_values(text: str, flag: str = "--values") -> list[float]:
    """START:STOP:STEP (inclusive of STOP) -> the values; UsageError with one clear line otherwise."""
    parts = text.split(":")
    if len(parts) != 3:
        raise UsageError(f"{flag} {text!r}: expected START:STOP:STEP, e.g. 2.5:8:0.5")
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError:
        raise UsageError(f"{flag} {text!r}: START, STOP and STEP must be numbers") from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise UsageError(f"{flag} {text!r}: START, STOP and STEP must be finite (no NaN or inf)")
    if step == 0.0:
        raise UsageError(f"{flag} {text!r}: STEP must not be 0")
    if (stop - start) * step < 0.0:
        raise UsageError(
            f"{flag} {text!r}: STEP {step:g} goes away from STOP {stop:g} (START {start:g}); flip its "
            f"sign: {flag} {parts[0]}:{parts[1]}:{_negated(parts[2])}"
        )
    span = (stop - start) / step
    if not span <= MAX_POINTS:  # also inf: a STEP so small the count overflows
        raise UsageError(
            f"{flag} {text!r}: more than {MAX_POINTS} points ({_count_text(span)}): "
            f"expected at most {MAX_POINTS}; use a larger STEP"
        )
    count = math.floor(span + 1e-9) + 1
    if count > MAX_POINTS:
        raise UsageError(f"{flag} {text!r}: {count} points: expected at most {MAX_POINTS}; use a larger STEP")
    return [round(start + i * step, 12) for i in range(count)]  # 0.3, not 0.30000000000000004


def _count_text(span: float) -> str:
    """About how many points, readably: 1001, or 1.5e+297 rather than 298 digits."""
    return f"about {span + 1:.3g}" if math.isfinite(span) else "too many to count"


def check_values(args: argparse.Namespace, param: str, flag: str, text: str, values: Sequence[float]) -> None:
    """Every value must make a valid model and law (as `walker gait` checks them), else UsageError
    naming the first bad one and the valid range (from the model's own check)."""
    for value in values:
        try:
            model_and_law(argparse.Namespace(**{**vars(args), param: value}))
        except (UsageError, WalkerSimError, ValueError) as exc:
            raise UsageError(
                f"{flag} {text!r}: {param}={value:g} is outside the valid range ({exc}); "
                "expected START and STOP within it"
            ) from None


def _args_for(args: argparse.Namespace, value: float, value2: float | None = None) -> argparse.Namespace:
    a = copy.copy(args)
    setattr(a, args.param, value)
    if value2 is not None:
        setattr(a, args.param2, value2)
    return a


def check_args(args: argparse.Namespace) -> None:
    """Flag combinations that cannot sweep; UsageError naming the flag."""
    feet = Feet.parse(args.feet)
    ctrl = controller_name(args, feet)
    if args.param == "mu" and ctrl != "ctr":
        raise UsageError(f"--param mu needs --controller ctr (mu is the CTR torque ratio), not {ctrl}")
    if args.param == "phi" and ctrl == "passive":
        raise UsageError("--param phi needs a virtual-slope controller (uvpdw, ctr or vpdw), not passive")
    if args.param == "radius" and feet is Feet.FLAT:
        raise UsageError("--param radius needs --feet semicircular or virtual_flat (flat feet have R = 0)")
    model_and_law(args)  # the base model and law must be valid


def _row(
    index: int, param: str, value: float, param2: str | None = None, value2: float | None = None
) -> dict[str, Any]:
    row: dict[str, Any] = {
        "index": index,
        "param": param,
        "value": value,
        "converged": False,
        "stable": False,
    }
    if param2 is not None:
        row.update(param2=param2, value2=value2)
    return row


def solve_point(
    args: argparse.Namespace,
    index: int,
    value: float,
    guesses: Sequence[Sequence[float]],
    value2: float | None = None,
) -> dict[str, Any]:
    """The limit cycle at one value: Newton from each guess in turn, then a grid search."""
    from walker_analysis.limit_cycle import find_limit_cycle

    param2 = getattr(args, "param2", None)
    row = _row(index, args.param, value, param2, value2)
    try:
        model, law = model_and_law(_args_for(args, value, value2))
    except (UsageError, WalkerSimError, ValueError) as exc:
        at = f"{args.param}={value:g}" + (f", {param2}={value2:g}" if param2 is not None else "")
        row["reason"] = f"invalid model at {at}: {exc}"
        return row
    reasons = []
    cycle = None
    for label, guess in [*(("continued", g) for g in guesses), ("grid", None)]:
        try:
            cycle = find_limit_cycle(model, law.torque_flagged, guess=guess)
        except IntegrationError as exc:  # this value's row says so; the sweep goes on
            reasons.append(f"{label}: the integration failed: {exc}")
            continue
        if cycle.converged:
            row["start"] = label
            break
        reasons.append(f"{label}: {cycle.reason}")
    if cycle is None or not cycle.converged or cycle.step is None or cycle.fixed_point is None:
        row["reason"] = "; ".join(reasons)
        if cycle is not None:
            row["iterations"] = cycle.iterations
            row["residual"] = cycle.residual
        return row
    st, fp = cycle.step, cycle.fixed_point
    row.update(
        converged=True,
        stable=cycle.stable,
        period=st.period,
        step_length=st.step_length,
        speed=st.speed,
        specific_resistance=st.specific_resistance(model.M, model.g),
        input_work=st.input_work,
        impact_loss=st.impact_loss,
        max_multiplier=cycle.max_multiplier,
        theta1=fp.theta1,
        dtheta1=fp.dtheta1,
        dtheta2=fp.dtheta2,
        iterations=cycle.iterations,
        residual=cycle.residual,
        reason="" if cycle.stable else "converged to an unstable cycle",
    )
    if getattr(args, "metrics", None) == "robustness":
        from walker_analysis.robustness import Gait, robustness

        rob = robustness(Gait(model, law.torque_flagged, cycle), 20)
        row.update({k: rob[k] for k in ROBUSTNESS_FIELDS})
    return row


Point = tuple[int, float, float | None]  # (index, value, value2 or None)


def sweep_chunk(
    args: argparse.Namespace, chunk: Sequence[Point] | Sequence[tuple[int, float]], out: Any | None = None
) -> list[dict[str, Any]]:
    """Continue along one contiguous chunk; each row is also put on ``out`` (a queue) when given."""
    rows = []
    known: list[tuple[float, tuple[float, float, float]]] = []  # (value, fixed point) of the last successes
    for point in chunk:
        distributed.stop_if_cancelled()  # on Dask, after Ctrl-C in the client: free the worker
        index, value = point[0], point[1]
        value2 = point[2] if len(point) > 2 else None
        guesses: list[tuple[float, ...]] = []
        if len(known) >= 2:
            (v0, z0), (v1, z1) = known[-2], known[-1]
            if v1 != v0:
                f = (value - v1) / (v1 - v0)
                guesses.append(tuple(b + f * (b - a) for a, b in zip(z0, z1, strict=True)))  # secant
        if known:
            guesses.append(known[-1][1])
        row = solve_point(args, index, value, guesses, value2)
        if row["converged"]:
            known = [*known[-1:], (value, (row["theta1"], row["dtheta1"], row["dtheta2"]))]
        rows.append(row)
        if out is not None:
            out.put(row)
    return rows


def safe_sweep_chunk(args: argparse.Namespace, chunk: Sequence[Point]) -> list[dict[str, Any]]:
    """sweep_chunk that reports an exception in every row of its chunk instead of raising."""
    try:
        return sweep_chunk(args, chunk)
    except distributed.ChunkCancelledError:
        raise
    except Exception as exc:
        param2 = getattr(args, "param2", None)
        rows = []
        for index, value, value2 in chunk:
            row = _row(index, args.param, value, param2, value2)
            row["reason"] = f"worker failed: {exc!r}"
            rows.append(row)
        return rows


def make_chunks(values: Sequence[float], values2: Sequence[float] | None = None) -> list[list[Point]]:
    """Contiguous chunks of CHUNK_VALUES values; with a second parameter one chunk per value2
    (index = i2 * len(values) + i). The same chunks wherever they run."""
    if values2 is None:
        pts: list[Point] = [(i, v, None) for i, v in enumerate(values)]
        return [pts[i : i + CHUNK_VALUES] for i in range(0, len(pts), CHUNK_VALUES)]
    n = len(values)
    return [[(j * n + i, v, v2) for i, v in enumerate(values)] for j, v2 in enumerate(values2)]


def split_chunks(values: Sequence[float], jobs: int) -> list[list[tuple[int, float]]]:
    """Contiguous chunks, as equal as possible."""
    n = len(values)
    jobs = max(1, min(jobs, n))
    bounds = [round(i * n / jobs) for i in range(jobs + 1)]
    return [[(i, values[i]) for i in range(bounds[j], bounds[j + 1])] for j in range(jobs)]


class Progress:
    """A one-line progress bar on stderr."""

    def __init__(self, total: int, enabled: bool, stream: Any = None) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.monotonic()

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += 0 if row["converged"] else 1
        if not self.enabled:
            return
        width = 30
        full = int(width * self.done / max(1, self.total))
        bar = "#" * full + "." * (width - full)
        self.stream.write(
            f"\rsweep [{bar}] {self.done}/{self.total} {row['param']}={row['value']:.4g}"
            f" ({self.failed} unconverged, {time.monotonic() - self.t0:.1f} s)"
        )
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_sweep(
    args: argparse.Namespace,
    values: Sequence[float],
    jobs: int,
    progress: Progress,
    values2: Sequence[float] | None = None,
) -> list[dict[str, Any]]:
    """Every point's row, in index order; chunks on local processes or --scheduler's cluster."""
    chunks = make_chunks(values, values2)
    fn = functools.partial(safe_sweep_chunk, args)
    workers = min(jobs, len(chunks))

    def done(_i: int, rows: list[dict[str, Any]]) -> None:
        for row in rows:
            progress.update(row)

    with distributed.open_executor(workers, getattr(args, "scheduler", None)) as ex:
        parts = distributed.run_chunks(fn, chunks, ex, done, lambda: distributed.process_pool(workers))
    return sorted((r for part in parts for r in part), key=lambda r: r["index"])


def write_csv(rows: Sequence[dict[str, Any]], path: Path, fields: Sequence[str] = CSV_FIELDS) -> None:
    """The rows as CSV, written whole to a temporary file, then renamed over ``path``
    (:mod:`walker_analysis.outputs`: an earlier file stays intact on any failure)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k, "") for k in fields})
    outputs.write_text(path, buf.getvalue())


def sweep_title(args: argparse.Namespace, ctrl: str) -> str:
    """The PNG's title: law, feet, the gains held fixed (none for uvpdw along phi), the swept one."""
    fixed = {
        "mu": f"phi={args.phi:g}",
        "phi": f"mu={args.mu:g}" if ctrl == "ctr" else "",
        "radius": f"phi={args.phi:g}",
    }[args.param]
    fields = [f"{ctrl} on {args.feet} feet", *([fixed] if fixed else [])]
    return f"{', '.join(fields)}: limit cycles vs {args.param}"


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sweep", help="limit cycles along a parameter (CSV + PNG)")
    _configure(p)


# a negative START (``--values -1:1:0.5``) is a value, not a flag; argparse's own test takes only
# plain negative numbers as values
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)[0-9.eE:+-]*$")


def _configure(p: argparse.ArgumentParser) -> None:
    p._negative_number_matcher = _NEGATIVE_VALUE
    p.add_argument("--param", choices=PARAMS, required=True, help="the swept parameter")
    p.add_argument(
        "--values", required=True, metavar="START:STOP:STEP", help="inclusive range, e.g. 2.5:8:0.5"
    )
    p.add_argument("--out", required=True, help="output directory (sweep_<param>.csv, sweep_<param>.png)")
    p.add_argument(
        "--param2", choices=PARAMS, default=None, help="a second swept parameter: a two-parameter map"
    )
    p.add_argument("--values2", default=None, metavar="START:STOP:STEP", help="the second parameter's range")
    p.add_argument(
        "--jobs",
        "--workers",
        dest="jobs",
        type=int,
        default=None,
        help="local worker processes (default: the CPU count)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run the chunks on this dask.distributed scheduler's workers instead of local processes",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument(
        "--metrics",
        choices=("gait", "robustness"),
        default="gait",
        help="robustness: also the columns of `walker robustness` (max pushes and steps, GSN, recovery)",
    )
    add_model_arguments(p)
    p.set_defaults(func=run)


def _check_param2(args: argparse.Namespace, n_values: int) -> list[float] | None:
    if args.param2 is None:
        if args.values2 is not None:
            raise UsageError("--values2 needs --param2 NAME (the second swept parameter)")
        return None
    if args.values2 is None:
        raise UsageError(f"--param2 {args.param2} needs --values2 START:STOP:STEP")
    if args.param2 == args.param:
        raise UsageError(f"--param2 {args.param2}: expected a parameter other than --param {args.param}")
    values2 = parse_values(args.values2, "--values2")
    check_args(argparse.Namespace(**{**vars(args), "param": args.param2}))
    if n_values * len(values2) > MAX_CELLS:
        raise UsageError(
            f"--values/--values2: {n_values} x {len(values2)} = {n_values * len(values2)} cells: "
            f"expected at most {MAX_CELLS}"
        )
    return values2


def run(args: argparse.Namespace) -> int:
    values = parse_values(args.values)
    check_args(args)
    check_values(args, args.param, "--values", args.values, values)
    values2 = _check_param2(args, len(values))
    if values2 is not None:
        check_values(args, args.param2, "--values2", args.values2, values2)
    jobs = args.jobs if args.jobs is not None else (os.cpu_count() or 1)
    if jobs < 1:
        raise UsageError(f"--jobs {jobs}: expected at least 1")
    if args.scheduler is not None:
        distributed.check_scheduler_address(args.scheduler)
    try:
        out = outputs.out_dir(args.out)
        if values2 is not None:
            return _run_map(args, out, values, values2, jobs)
        return _run_line(args, out, values, jobs)
    except outputs.OutputError as exc:
        return outputs.report("sweep", exc)


def _interruptible(
    args: argparse.Namespace, values: Sequence[float], jobs: int, values2: Sequence[float] | None = None
) -> list[dict[str, Any]] | int:
    """run_sweep's rows, or 130 after Ctrl-C (one line, nothing written)."""
    total = len(values) * (len(values2) if values2 is not None else 1)
    progress = Progress(total, not args.no_progress)
    try:
        return run_sweep(args, values, jobs, progress, values2)
    except KeyboardInterrupt:
        return distributed.interrupted("sweep", progress.done, total, "points", progress.enabled)


def _run_line(args: argparse.Namespace, out: Path, values: list[float], jobs: int) -> int:
    rows = _interruptible(args, values, jobs)
    if isinstance(rows, int):
        return rows
    csv_path, png_path = out / f"sweep_{args.param}.csv", out / f"sweep_{args.param}.png"
    robust = args.metrics == "robustness"
    write_csv(rows, csv_path, (*CSV_FIELDS, *ROBUSTNESS_FIELDS) if robust else CSV_FIELDS)
    title = sweep_title(args, controller_name(args, Feet.parse(args.feet)))
    plot(rows, args.param, png_path, title)
    written = f"{csv_path} and {png_path}"
    if robust:
        robustness_path = out / f"sweep_{args.param}_robustness.png"
        plot_robustness(rows, args.param, robustness_path, title.replace("limit cycles", "robustness"))
        written = f"{csv_path}, {png_path} and {robustness_path}"
    n_ok = sum(1 for r in rows if r["converged"])
    print(f"{n_ok}/{len(rows)} limit cycles found; wrote {written}")
    return 0 if n_ok else 1


def _run_map(
    args: argparse.Namespace, out: Path, values: list[float], values2: list[float], jobs: int
) -> int:
    rows = _interruptible(args, values, jobs, values2)
    if isinstance(rows, int):
        return rows
    stem = f"sweep_{args.param}_{args.param2}"
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    robust = args.metrics == "robustness"
    write_csv(rows, csv_path, (*CSV_FIELDS, *ROBUSTNESS_FIELDS) if robust else CSV_FIELDS)
    ctrl = controller_name(args, Feet.parse(args.feet))
    title = f"{ctrl} on {args.feet} feet: limit cycles over {args.param} and {args.param2}"
    plot_map(rows, args.param, values, args.param2, values2, png_path, title, robust)
    n_ok = sum(1 for r in rows if r["converged"])
    print(f"{n_ok}/{len(rows)} limit cycles found; wrote {csv_path} and {png_path}")
    return 0 if n_ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("sweep", argv)


if __name__ == "__main__":
    sys.exit(main())
