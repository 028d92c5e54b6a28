"""``walker bringup``'s plan (walker_analysis.bringup_plan): what the simulator is told to wait for."""

from __future__ import annotations

from walker_analysis import bringup


def _sim_params(*flags: str) -> dict[str, object]:
    plan = bringup.make_plan(bringup.build_parser().parse_args(list(flags)), available=lambda exe: True)
    return plan.simulator().params


def test_recording_makes_tick_0_wait_for_the_recorder_on_the_commands_too() -> None:
    sim = _sim_params("--record", "/tmp/bag")
    assert "recorder" in sim["wait_for_nodes"]  # type: ignore[operator]
    assert sim["wait_for_recorders"] == ["recorder"]


def test_without_a_recorder_nothing_waits_for_one() -> None:
    sim = _sim_params()
    assert "recorder" not in sim["wait_for_nodes"]  # type: ignore[operator]
    assert "wait_for_recorders" not in sim
