"""walker_analysis.disturbed: labels of disturbed steps, recovered_after, online and offline."""

from __future__ import annotations

import json

from walker_analysis.disturbed import (
    RecoveryTracker,
    annotate,
    disturbance_label,
    parse_disturbance,
    recovered_after,
)


def test_labels_from_heel_strike_events() -> None:
    push = {"event": "push", "impulse": [2.0, -0.5]}
    assert disturbance_label({"pushes": [push], "ground_step": 0.0}) == "push +2,-0.5 N s"
    assert disturbance_label({"pushes": [], "ground_step": 0.01}) == "step down 0.01 m"
    assert disturbance_label({"pushes": [push], "ground_step": -0.02}) == "push +2,-0.5 N s; step up 0.02 m"
    assert disturbance_label({"time": 1.0}) == ""  # an event of an older simulator: undisturbed
    assert disturbance_label({"pushes": ["junk", {"impulse": "x"}], "ground_step": True}) == ""
    assert parse_disturbance(json.dumps({"time": 2.5, "pushes": [push]})) == (2.5, "push +2,-0.5 N s")
    assert parse_disturbance(json.dumps({"time": 2.5, "pushes": []})) is None
    assert parse_disturbance("not json") is None
    assert parse_disturbance(json.dumps({"time": "x", "ground_step": 0.1})) is None


def test_recovered_after_counts_to_three_in_a_row_within_one_percent() -> None:
    base = [1.0, 1.0, 1.0]
    # disturbed at index 3; back within 1 % from index 5 (j = 2), three in a row
    speeds = [*base, 1.2, 1.05, 1.009, 0.995, 1.0, 1.0]
    assert recovered_after(speeds, 3) == 2
    # a single step inside, then out again: not yet
    assert recovered_after([*base, 1.2, 1.0, 1.03, 1.0, 1.0, 1.001], 3) == 3
    assert recovered_after([*base, 1.2, 1.1, 1.05], 3) is None  # not within the record
    assert recovered_after([1.2, 1.0, 1.0, 1.0], 0) is None  # no steps before: no baseline
    assert recovered_after([*base, 1.0, 1.0, 1.0], 3) == 0  # never left the band
    assert recovered_after([*base, None, 1.0, 1.0, 1.0], 3) == 1


def test_annotate_and_the_online_tracker_agree() -> None:
    speeds = [0.72, 0.72, 0.8, 0.76, 0.73, 0.7225, 0.721, 0.72, 0.72, 0.9, 0.72, 0.72, 0.72]
    records = [{"t_start": float(i), "period": 1.0, "speed": v} for i, v in enumerate(speeds)]
    marks = [(3.0, "push +2,+0 N s"), (10.0, "step down 0.01 m")]  # steps 2 and 9 end at t = 3, 10
    out = annotate([dict(r) for r in records], marks)
    assert [r["disturbance"] for r in out].count("") == len(speeds) - 2
    assert out[2]["disturbance"] == "push +2,+0 N s" and out[2]["recovered_after"] == 3
    assert out[9]["disturbance"] == "step down 0.01 m" and out[9]["recovered_after"] == 1
    assert "recovered_after" not in out[0]
    tracker = RecoveryTracker()
    found = []
    for r in out:
        found += tracker.add_step(r["speed"], r["disturbance"])
    assert found == [
        {"disturbed_step": 2, "disturbance": "push +2,+0 N s", "recovered_after": 3},
        {"disturbed_step": 9, "disturbance": "step down 0.01 m", "recovered_after": 1},
    ]
