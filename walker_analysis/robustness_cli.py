"""`walker robustness [model flags] [--after 20] [--json] [--out DIR]`.

Finds the limit cycle (as `walker gait`), then the indicators of
:mod:`walker_analysis.robustness`. Exit codes as `walker gait`: 0 with a gait, 1 without one,
2 for bad flags. ``--out DIR`` writes ``recovery.png`` (after pushes of 25, 50 and 90 % of
``max_push_forward``) and ``push_phase.png`` (the largest survivable push against the phase of
the step at which it acts, forward and backward). Ctrl-C: one line saying how many of the
measures were done, exit 130.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from walker_analysis.distributed import interrupted
from walker_analysis.gait_cli import gait_summary
from walker_analysis.model_args import UsageError, add_model_arguments, model_and_law
from walker_analysis.outputs import OutputError, out_dir, report, write_figure
from walker_analysis.robustness import (
    INDICATORS,
    INTEGRATION_FAILED,
    MAX_AFTER,
    PHASE_TOLERANCE,
    RECOVERY_FRACTIONS,
    Gait,
    deviation,
    push_phase_curve,
    robustness,
    walk,
)
from walker_sim.disturbances import Push
from walker_sim.errors import IntegrationError


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("robustness", help="largest survivable pushes and steps, gait sensitivity norm")
    add_model_arguments(p)
    p.add_argument(
        "--after",
        default="20",
        metavar="N",
        help=f"heel strikes after the disturbance that count as survived (1..{MAX_AFTER}, default 20)",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (with the `walker gait --json` one)"
    )
    p.add_argument("--out", default=None, metavar="DIR", help="write recovery.png and push_phase.png there")
    p.set_defaults(func=run)


def parse_after(text: str) -> int:
    try:
        after = int(text)
    except ValueError:
        raise UsageError(f"--after {text!r}: expected an integer in [1, {MAX_AFTER}]") from None
    if not 1 <= after <= MAX_AFTER:
        raise UsageError(f"--after {after}: expected an integer in [1, {MAX_AFTER}]")
    return after


def _num(x: Any) -> Any:
    return x if not isinstance(x, float) or math.isfinite(x) else None


def run(args: argparse.Namespace) -> int:
    from walker_analysis.limit_cycle import find_limit_cycle

    after = parse_after(args.after)
    model, law = model_and_law(args)
    try:
        out = out_dir(args.out) if args.out is not None else None
    except OutputError as exc:
        return report("robustness", exc)
    t0 = time.monotonic()
    done: list[Path | None] = []  # one entry per measure done (the figure's path for a figure)
    total = INDICATORS + (len(FIGURE_NAMES) if out is not None else 0)
    try:
        cycle = find_limit_cycle(model, law.torque_flagged)
        summary = gait_summary(model, cycle)
        if not cycle.converged:
            if args.json:
                print(json.dumps({"gait": summary, "reason": cycle.reason}))
            else:
                print(f"walker robustness: no gait: {cycle.reason}", file=sys.stderr)
            return 1
        gait = Gait(model, law.torque_flagged, cycle)
        result: dict[str, Any] = {"gait": summary, **robustness(gait, after, lambda: done.append(None))}
        if out is not None:
            write_figures(gait, after, result, out, done.append)
    except OutputError as exc:
        return report("robustness", exc)
    except KeyboardInterrupt:
        written = [str(p) for p in done if p is not None]
        return interrupted("robustness", len(done), total, "measures", False, written)
    result["figures"] = [str(p) for p in done if p is not None]
    result["wall_time"] = time.monotonic() - t0
    if args.json:
        print(json.dumps(result, default=_num))
    else:
        print(text_report(result))
    return 0


def text_report(r: dict[str, Any]) -> str:
    d = r["definitions"]
    gsn = r["gait_sensitivity_norm"]
    g = d["gait_sensitivity"]

    def line(label: str, key: str, unit: str) -> str:
        b = r["boundaries"][key]
        verb = "failed" if b["reason"].startswith(INTEGRATION_FAILED) else "fell"
        fell = f"{verb} at {b['fell']:.6g}: {b['reason']}" if b["fell"] is not None else b["reason"]
        return f"  {label:<20}{r[key]:.6g} {unit}  ({fell})"

    lines = [
        f"gait: period {r['gait']['period']:.6f} s, speed {r['gait']['speed']:.6f} m/s, "
        f"{'stable' if r['gait']['stable'] else 'UNSTABLE'}",
        f"survived = {d['survived']}; bisection to {100 * d['bisection_tolerance']:g} %",
        line("max push forward", "max_push_forward", "N s (at midstance)"),
        line("max push backward", "max_push_backward", "N s (at midstance)"),
        line("max step down", "max_step_down", "m"),
        line("max step up", "max_step_up", "m"),
        f"  gait sensitivity norm {gsn:.6g} per m ({', '.join(g['indicators'])}; steps {g['steps']}; "
        f"step {g['step_height']:g} m)"
        if gsn is not None
        else "  gait sensitivity norm: undefined (the walker failed after the small step)",
        f"  recovery steps      {r['recovery_steps']} (after a push of half the max forward push)",
    ]
    lines.extend(f"wrote {p}" for p in r.get("figures", []))
    return "\n".join(lines)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


FIGURE_NAMES = ("recovery.png", "push_phase.png")


def write_figures(
    gait: Gait, after: int, result: dict[str, Any], out: Path, wrote: Callable[[Path], None] = lambda p: None
) -> list[Path]:
    """recovery.png and push_phase.png; ``wrote(path)`` as each is written. The push-phase curve
    (most of the work) is computed first, so that Ctrl-C during it leaves neither."""
    plt = _plt()
    paths = []
    curve = push_phase_curve(gait, after)
    # recovery after pushes of 25, 50, 90 % of the largest survivable forward push
    fig, (ax_d, ax_v) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    top = result["max_push_forward"]
    for frac in RECOVERY_FRACTIONS:
        try:
            records, failure = walk(gait, after, push=Push(frac * top), steps=max(40, after + 1))
        except IntegrationError:  # drawn as far as it is known: nowhere; the label says why
            records, failure = [], None
            frac_label = " (the integration failed)"
        else:
            frac_label = " fell" if failure else ""
        ks = list(range(1, len(records) + 1))
        ax_d.semilogy(
            ks,
            [max(deviation(gait, r.next_start), 1e-16) for r in records],
            "o-",
            ms=3,
            label=f"{100 * frac:g} % ({frac * top:.3g} N s)" + frac_label,
        )
        ax_v.plot(range(len(records)), [r.speed for r in records], "o-", ms=3)
    ax_d.axhline(1e-3, color="k", ls="--", lw=0.8, label="recovered (1e-3)")
    ax_d.set_ylabel("|post-impact state - fixed point|_max")
    ax_d.legend(fontsize=8)
    ax_v.axhline(gait.step.speed, color="k", ls="--", lw=0.8)
    ax_v.set_ylabel("step speed [m/s]")
    ax_v.set_xlabel("heel strike / step after the push (push at midstance of step 0)")
    for ax in (ax_d, ax_v):
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"recovery after forward pushes (max {top:.4g} N s)")
    paths.append(out / FIGURE_NAMES[0])
    write_figure(fig, paths[-1], dpi=110)
    wrote(paths[-1])
    # largest survivable push against the phase of the step
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.plot([c[0] for c in curve], [c[1] for c in curve], "o-", label="forward")
    ax.plot([c[0] for c in curve], [c[2] for c in curve], "s-", label="backward")
    ax.set_xlabel("phase of the step at the push (0 = just after heel strike, 1 = just before the next)")
    ax.set_ylabel("largest survivable |P_x| [N s]")
    ax.set_title(
        f"max hip push vs phase (survived {after} heel strikes; bisection {100 * PHASE_TOLERANCE:g} %)"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    paths.append(out / FIGURE_NAMES[1])
    write_figure(fig, paths[-1], dpi=110)
    wrote(paths[-1])
    result["push_phase"] = [{"phase": s, "forward": f, "backward": b} for s, f, b in curve]
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    from walker_analysis.cli import run_subcommand

    return run_subcommand("robustness", argv)


if __name__ == "__main__":
    sys.exit(main())
