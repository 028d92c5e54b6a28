"""``walker bringup``'s output: the live lines' fields and the per-step table (step k ends with
heel strike k, walker_analysis.steps), from the simulator's heel_strike events or the analysis
node's ``analysis/steps`` records.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from walker_sim.payloads import finite_number


def is_number(value: Any) -> bool:
    return finite_number(value) is not None


def brief(ev: dict[str, Any]) -> str:
    keys = ("from", "to", "controller", "reason", "time")
    return ", ".join(
        f"{k}={ev[k]:.3f}" if isinstance(ev[k], float) else f"{k}={ev[k]}" for k in keys if k in ev
    )


def step_label(ev: dict[str, Any]) -> str:
    """The heel_strike event's step number (step k ends with heel strike k since the start or a
    reset, walker_analysis.steps), ``*`` marking the partial step 1."""
    step = ev.get("step")
    mark = "*" if ev.get("partial", ev.get("first_step")) else " "
    return f"{step:4d}{mark}" if isinstance(step, int) else "   ? "


def step_rows(strikes: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per step (the partial step 1 included), from the simulator's heel_strike events."""
    rows = []
    for ev in strikes:
        if not isinstance(ev.get("step"), int) or "time" not in ev:
            continue
        rows.append(
            {
                "step": ev["step"],
                "partial": bool(ev.get("partial", ev.get("first_step", False))),
                "t_end": ev["time"],
                "period": ev.get("period"),
                "step_length": ev.get("step_length"),
                "speed": ev.get("speed"),
                "specific_resistance": ev.get("specific_resistance"),
                "controller": ev.get("controller", ""),
            }
        )
    return rows


def analysis_rows(
    records: Sequence[dict[str, Any]], strikes: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Rows from the analysis node's ``analysis/steps`` records (walker_analysis.steps: their own
    step number and partial flag), with the controller of the heel strike that ended each step."""
    ends = [(float(ev["time"]), str(ev.get("controller", ""))) for ev in strikes if "time" in ev]
    rows = []
    for rec in records:
        try:
            t_end = float(rec["t_start"]) + float(rec["period"])
            step = int(rec["step"])
        except (KeyError, TypeError, ValueError):
            continue
        ctl = next((c for t, c in ends if abs(t - t_end) < 1e-3), "")
        rows.append(
            {
                "step": step,
                "partial": bool(rec.get("partial", False)),
                "t_end": t_end,
                "period": rec.get("period"),
                "step_length": rec.get("step_length"),
                "speed": rec.get("speed"),
                "specific_resistance": rec.get("specific_resistance"),
                "controller": ctl,
            }
        )
    return rows


def steps_not_delivered(rows: Sequence[dict[str, Any]], strikes: Sequence[dict[str, Any]]) -> list[str]:
    """The steps (as ``step@t_end``) that a heel strike ended before the last row's end but that no
    row has: analysis/steps records that never reached bringup, to be reported, never silent."""
    ends = [float(r["t_end"]) for r in rows]
    if not ends:
        return []
    last = max(ends)
    return [
        f"{ev['step']}@{float(ev['time']):.3f}"
        for ev in strikes
        if isinstance(ev.get("step"), int)
        and is_number(ev.get("time"))
        and float(ev["time"]) < last - 1e-3
        and not any(abs(float(ev["time"]) - t) < 1e-3 for t in ends)
    ]


def mark_disturbed(rows: list[dict[str, Any]], strikes: Sequence[dict[str, Any]]) -> list[str]:
    """Label the rows of disturbed steps (from the heel_strike events) and say when each recovered."""
    from walker_analysis.disturbed import disturbance_label, label_for, recovered_after

    marks = [
        (float(ev["time"]), disturbance_label(ev)) for ev in strikes if isinstance(ev.get("time"), float)
    ]
    marks = [m for m in marks if m[1]]
    speeds = [r.get("speed") for r in rows]
    lines, start = [], 0
    for i, row in enumerate(rows):
        row["disturbance"] = label_for(float(row["t_end"]), marks) if marks else ""
        if row["disturbance"]:
            j = recovered_after(speeds, i, start)
            row["recovered_after"] = j
            start = i + j if j is not None else i + 1  # the next baseline (walker_analysis.disturbed)
            after = f"{j} steps" if j is not None else "not within the run"
            lines.append(f"step {row['step']} ({row['disturbance']}): recovered_after {after}")
    return lines


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    def num(v: Any, fmt: str) -> str:
        return format(v, fmt) if isinstance(v, float) else "-"

    lines = [
        f"{'step':>5} {'t_end [s]':>10} {'T [s]':>8} {'L [m]':>8} {'v [m/s]':>8} {'SR':>8}  controller",
    ]
    for r in rows:
        lines.append(
            f"{r['step']:4d}{'*' if r.get('partial') else ' '} "
            f"{num(r['t_end'], '10.3f')} {num(r['period'], '8.4f')} "
            f"{num(r['step_length'], '8.4f')} {num(r['speed'], '8.4f')} "
            f"{num(r['specific_resistance'], '8.5f')}  {r['controller']}"
            + (f"  <- {r['disturbance']}" if r.get("disturbance") else "")
        )
    return "\n".join(lines)
