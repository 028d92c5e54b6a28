"""bringup's live lines and per-step table number steps as everywhere (walker_analysis.steps):
step k ends with heel strike k since the start or a reset; step 1 is shown, marked partial."""

from __future__ import annotations

from typing import Any

from walker_analysis.bringup_tables import (
    analysis_rows,
    format_table,
    step_label,
    step_rows,
    steps_not_delivered,
)


def _strike(step: int, t: float, partial: bool, controller: str = "uvpdw_controller") -> dict[str, Any]:
    return {
        "event": "heel_strike",
        "step": step,
        "time": t,
        "period": 0.82,
        "step_length": 0.59,
        "speed": 0.72,
        "specific_resistance": 0.01,
        "partial": partial,
        "first_step": partial,
        "controller": controller,
    }


# two strikes, a reset, one strike: the simulator's numbering restarts after the reset
STRIKES = [_strike(1, 0.824, True), _strike(2, 1.648, False), _strike(1, 2.9, True, "b")]


def test_live_line_label_is_the_events_step() -> None:
    assert [step_label(ev) for ev in STRIKES] == ["   1*", "   2 ", "   1*"]
    assert step_label({"time": 1.0}) == "   ? "


def test_table_from_heel_strike_events_keeps_the_partial_step() -> None:
    rows = step_rows(STRIKES)
    assert [(r["step"], r["partial"]) for r in rows] == [(1, True), (2, False), (1, True)]
    table = format_table(rows).splitlines()
    assert table[1].split()[0] == "1*" and table[2].split()[0] == "2" and table[3].split()[0] == "1*"


def test_table_from_analysis_records_uses_their_numbers() -> None:
    records = [
        {"step": 1, "partial": True, "t_start": 0.0, "period": 0.824, "speed": 0.7},
        {"step": 2, "partial": False, "t_start": 0.824, "period": 0.824, "speed": 0.72},
    ]
    rows = analysis_rows(records, STRIKES)
    assert [(r["step"], r["partial"], r["controller"]) for r in rows] == [
        (1, True, "uvpdw_controller"),
        (2, False, "uvpdw_controller"),
    ]
    assert analysis_rows([{"t_start": 0.0, "period": 1.0}], STRIKES) == []  # no step number: no row


def test_steps_the_analysis_never_delivered_are_named() -> None:
    records = [  # step 1 (ended by the strike at 0.824) never arrived
        {"step": 2, "partial": False, "t_start": 0.824, "period": 0.824, "speed": 0.72},
        {"step": 1, "partial": True, "t_start": 1.648, "period": 1.252, "speed": 0.7},
    ]
    rows = analysis_rows(records, STRIKES)
    assert steps_not_delivered(rows, STRIKES) == ["1@0.824"]
    assert steps_not_delivered(analysis_rows(records[:1], STRIKES), STRIKES) == ["1@0.824"]
    full = [{"step": 1, "partial": True, "t_start": 0.0, "period": 0.824}, *records]
    assert steps_not_delivered(analysis_rows(full, STRIKES), STRIKES) == []  # the last may still come
    assert steps_not_delivered([], STRIKES) == []  # no rows: the table comes from the strikes
