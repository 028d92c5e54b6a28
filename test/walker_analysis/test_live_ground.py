"""walker_analysis.live_ground: the stance ground's z over sim time and the ground line, from the
heel_strike events' ground_step and x_offset."""

from __future__ import annotations

import json

import pytest

from walker_analysis.live_ground import LiveGround, Riser, parse_strike_ground


def test_steps_down_and_up() -> None:
    # binary fractions, so that the expected points are exact
    g = LiveGround()
    g.add_strike(0.7, 0.25, 0.0)  # level: no riser
    g.add_strike(1.4, 0.5, 0.03125)  # down, between the stance origins 0.25 and 0.5
    g.add_strike(2.1, 0.75, -0.015625)  # up
    assert g.risers == [Riser(1.4, 0.375, 0.0, -0.03125), Riser(2.1, 0.625, -0.03125, -0.015625)]
    assert g.z_at(0.0) == 0.0 and g.z_at(1.39) == 0.0
    assert g.z_at(1.4) == -0.03125 and g.z_at(2.0) == -0.03125
    assert g.z_at(5.0) == -0.015625
    down, up = -0.03125, -0.015625
    # at t = 1.5 only the first riser is in the past: level at `down` beyond it
    line = g.polyline(0.0, 1.0, 1.5)
    assert line == [(0.0, 0.0), (0.375, 0.0), (0.375, 0.0), (0.375, down), (0.375, down), (1.0, down)]
    line = g.polyline(0.5, 1.0, 3.0)  # the first riser left of the window: starts at its level
    assert line == [(0.5, down), (0.625, down), (0.625, down), (0.625, up), (0.625, up), (1.0, up)]
    assert g.polyline(0.0, 0.25, 3.0) == [(0.0, 0.0), (0.25, 0.0)]
    g.reset()
    assert g.risers == [] and g.z_at(3.0) == 0.0 and g.polyline(-1.0, 1.0, 3.0) == [(-1.0, 0.0), (1.0, 0.0)]
    g.add_strike(0.7, 0.25, 0.0625)
    assert g.risers == [Riser(0.7, 0.125, 0.0, -0.0625)]  # from x = 0 again


def test_bad_and_repeated_strikes_change_nothing() -> None:
    g = LiveGround(max_risers=3)
    g.add_strike(1.0, 0.3, 0.01)
    g.add_strike(1.0, 0.6, 0.01)  # the same strike time again: no second riser
    g.add_strike(0.5, 0.6, 0.01)  # earlier than the last: ignored
    g.add_strike(float("nan"), 0.9, 0.01)
    g.add_strike(2.0, float("inf"), 0.01)
    g.add_strike(2.0, 0.9, float("nan"))  # no height: the origin moves, no riser
    assert [r.time for r in g.risers] == [1.0]
    for k in range(5):
        g.add_strike(3.0 + k, 1.0 + k, 0.01)
    assert [r.time for r in g.risers] == [5.0, 6.0, 7.0]  # the oldest dropped
    assert g.z_at(100.0) == pytest.approx(-0.06)


@pytest.mark.parametrize(
    ("payload", "want"),
    [
        ({"event": "heel_strike", "time": 1.5, "x_offset": 0.4, "ground_step": 0.02}, (1.5, 0.4, 0.02)),
        ({"time": 1.5, "x_offset": 0.4}, (1.5, 0.4, 0.0)),
        ({"time": 1.5}, None),
        ({"time": "1.5", "x_offset": 0.4}, None),
        ({"time": 1.5, "x_offset": True}, None),
        ({"time": 1.5, "x_offset": 0.4, "ground_step": None}, None),
        ({"time": 10**400, "x_offset": 0.4}, None),
        ([1, 2], None),
    ],
)
def test_parse_strike_ground(payload: object, want: tuple[float, float, float] | None) -> None:
    assert parse_strike_ground(json.dumps(payload)) == want


def test_parse_strike_ground_rejects_non_json() -> None:
    assert parse_strike_ground("{") is None
    assert parse_strike_ground('{"time": NaN, "x_offset": 0}') is None
