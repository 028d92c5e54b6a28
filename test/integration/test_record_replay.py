"""Record a lockstep run with bringup, then check the bag against itself, offline and on replay.

Issue 5's end-to-end claims: the bag of a lockstep run holds every tick with no gap; `walker
analyze` of the bag's raw joint states gives the steps the analysis node published live; and
replaying the bag's simulator topics into a fresh analysis node reproduces those live records.
ROS_DOMAIN_ID 47 (bringup) and 48 (replay); localhost discovery only.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from geometry_msgs.msg import Vector3Stamped
from std_msgs.msg import String

from walker_analysis.bag.reader import BagReader
from walker_analysis.codec import decode_joint_state, decode_string, decode_vector3_stamped
from walker_sim.ros_contract import stream_qos

REPO = Path(__file__).resolve().parents[2]
NS = "/walker"
RATE = 500.0
# Fields the live node and the offline analysis both compute from the same samples.
COMPARED = ("t_start", "period", "step_length", "speed", "input_work", "impact_loss", "specific_resistance")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, record_bringup: Callable[..., Path]) -> Path:
    return record_bringup(tmp_path_factory.mktemp("rec") / "run", 47)


def _live_steps(bag: Path) -> list[dict[str, Any]]:
    reader = BagReader(bag)
    return [json.loads(decode_string(m.data)) for m in reader.messages(topics=[f"{NS}/analysis/steps"])]


def _same_steps(a: list[dict[str, Any]], b: list[dict[str, Any]], rel: float) -> None:
    assert len(a) == len(b) and a, (len(a), len(b))
    for x, y in zip(a, b, strict=True):
        assert (x["step"], x["partial"]) == (y["step"], y["partial"]), (x, y)
        for key in COMPARED:
            assert x[key] == pytest.approx(y[key], rel=rel, abs=1e-12), (key, x, y)


def test_lockstep_bag_holds_every_tick_without_gaps(recorded: Path) -> None:
    reader = BagReader(recorded)
    stamps = [decode_joint_state(m.data).stamp_ns for m in reader.messages(topics=[f"{NS}/joint_states"])]
    # Tick k is stamped k / rate exactly (integer ns): the recorded stamps must be 0, 1, 2, ... ticks.
    ticks = [round(s * RATE / 1e9) for s in stamps]
    assert ticks == list(range(len(ticks)))
    assert len(ticks) == int(6 * RATE) + 1
    counts = {t.name: t.count for t in reader.topics()}
    assert counts[f"{NS}/com_pose"] == len(ticks)
    assert counts["/clock"] == len(ticks)
    # the answer to every tick the simulator ran; the one to its final state (tick 3000, after
    # which it stops) may come too late for the composed controller's own stop
    commands = [
        round(decode_joint_state(m.data).stamp_ns * RATE / 1e9)
        for m in reader.messages(topics=[f"{NS}/uvpdw_controller/effort_command"])
    ]
    assert commands[: len(ticks) - 1] == ticks[:-1] and len(commands) in (len(ticks) - 1, len(ticks))
    # the analysis node's scalars too (every publish_every = 10th sample, the 10th the first), all
    # of them: a recorder that subscribed late would lose the first ones silently (no hole between
    # the stamps it did get). (Its vectors skip the singular samples: not countable so.)
    assert counts[f"{NS}/analysis/scalars"] == len(range(9, len(ticks), 10))


def test_walker_analyze_of_the_bag_equals_the_live_analysis(recorded: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "walker_analysis.cli", "analyze", str(recorded), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )
    assert out.returncode == 0, out.stderr
    offline = json.loads(out.stdout)["steps"]
    live = _live_steps(recorded)
    # Same functions on the same samples: equal to rounding (JSON round trip of floats is exact),
    # every step of both, the partial step 1 included, under the same numbers (issue 8, 5).
    _same_steps(offline, live, rel=1e-12)
    assert [s["step"] for s in live] == list(range(1, len(live) + 1))
    assert [s["partial"] for s in live] == [True] + [False] * (len(live) - 1)
    assert live[0]["t_start"] == 0.0
    # ... and the simulator's heel_strike events: step k ends with heel strike k
    events = [
        json.loads(decode_string(m.data)) for m in BagReader(recorded).messages(topics=[f"{NS}/heel_strike"])
    ]
    by_step = {ev["step"]: ev for ev in events}
    assert sorted(by_step) == list(range(1, len(events) + 1))
    for s in live:
        ev = by_step[s["step"]]
        assert ev["partial"] == s["partial"]
        assert ev["time"] == pytest.approx(s["t_start"] + s["period"], abs=1e-9)


def test_replay_into_a_fresh_analysis_node_reproduces_the_live_analysis(
    recorded: Path, make_stack: Any
) -> None:
    stack = make_stack(48)
    replayed: list[dict[str, Any]] = []
    steps_sub = stack.node.create_subscription(
        String, "analysis/steps", lambda m: replayed.append(json.loads(m.data)), stream_qos(100)
    )
    vectors: dict[int, tuple[float, float, float]] = {}

    def on_vector(m: Vector3Stamped) -> None:
        vectors[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = (
            m.vector.x,
            m.vector.y,
            m.vector.z,
        )

    fg_sub = stack.node.create_subscription(
        Vector3Stamped, "analysis/virtual_gravity", on_vector, stream_qos(1000)
    )
    stack.start("analysis", params={"simulator": "player"})  # the replay's source, not a simulator
    # the partial step 1 comes 0.8 s into the replay: the node's analysis/steps must reach this
    # test's subscription by then (volatile, the player waits for its own subscribers only), so
    # wait for the DDS match itself, not for the graph (which may know the publisher sooner)
    assert stack.spin_until(
        lambda: steps_sub.get_publisher_count() >= 1 and fg_sub.get_publisher_count() >= 1, 60.0
    )
    topics = [f"{NS}/{t}" for t in ("model_description", "joint_states", "heel_strike")]
    stack.start(
        "player",
        params={"bag": str(recorded), "rate": 1.0, "topics": topics, "wait_for_subscribers": 20.0},
    )
    live = _live_steps(recorded)
    assert stack.spin_until(lambda: len(replayed) >= len(live), timeout=90.0), (
        " ".join(f"{s['step']}:{s['t_start']:.2f}" for s in replayed),
        " ".join(f"{s['step']}:{s['t_start']:.2f}" for s in live),
        stack.log_text("analysis")[-2000:],  # its warnings name joint states missing on the way
        stack.log_text("player")[-2000:],
    )
    # Replayed at the recorded timing. A heel_strike event that reaches the node more than
    # strike_wait samples late is timed from the samples instead (to ~1e-9 s,
    # steps.guard_strike_time): 1e-6 relative.
    try:
        _same_steps(replayed[: len(live)], live, rel=1e-6)
    except AssertionError as exc:  # with the node's word on missing joint states, if any
        raise AssertionError(f"{exc}; analysis log: {stack.log_text('analysis')[-2000:]}") from None
    # f_g as published live, sample by sample: the same samples give the very same numbers.
    recorded_fg = {
        stamp: vec
        for stamp, _, vec in (
            decode_vector3_stamped(m.data)
            for m in BagReader(recorded).messages(topics=[f"{NS}/analysis/virtual_gravity"])
        )
    }
    stack.spin_until(lambda: len(vectors) >= len(recorded_fg), timeout=30.0)
    common = set(vectors) & set(recorded_fg)
    assert len(common) >= 0.95 * len(recorded_fg) > 0
    assert all(vectors[k] == pytest.approx(recorded_fg[k], rel=1e-12, abs=1e-12) for k in common)
