"""A paced replay into an analysis node that stops for seconds loses no joint state.

The loss this guards against (README, Known limits): the bag records joint_states as
transient_local with an unknown depth, and the player offered it with depth 1, so any subscriber
lagging by two samples lost one (beside two CPU hogs, 4 of 8 replays lost joint states). Here the
analysis node is stopped (SIGSTOP) for 3 s while the player plays at rate 1; afterwards it must
have every joint state of the bag, none missing on the tick grid, and the player must say it fell
behind the bag's timing (it waits for the acknowledgements instead of dropping).
ROS_DOMAIN_ID 188 (bringup) and 189 (replay); localhost discovery only.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped

from walker_analysis.bag.reader import BagReader
from walker_sim.ros_contract import keep_all_qos

REPO = Path(__file__).resolve().parents[2]
NS = "/walker"
FREEZE_S = 3.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, record_bringup: Callable[..., Path]) -> Path:
    return record_bringup(tmp_path_factory.mktemp("rec") / "run", 188)


def test_a_stopped_analysis_node_gets_every_joint_state_of_a_paced_replay(
    recorded: Path, make_stack: Any
) -> None:
    counts = {t.name: t.count for t in BagReader(recorded).topics()}
    n_states = counts[f"{NS}/joint_states"]
    stack = make_stack(189)
    diagnostics: dict[str, dict[str, str]] = {}
    player_said: list[str] = []  # the player's /diagnostics messages

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            diagnostics[status.name] = {kv.key: kv.value for kv in status.values}
            if status.name == f"{NS}/player":
                player_said.append(status.message)

    stack.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, keep_all_qos())
    # com_pose, played beside the analysis node's topics, has this test as its only subscriber:
    # the player waits for it, so its first message tells the replay has begun
    seen: list[int] = []
    stack.node.create_subscription(PoseStamped, "com_pose", lambda m: seen.append(1), keep_all_qos())
    analysis = stack.start("analysis", params={"simulator": "player"})
    topics = [f"{NS}/{t}" for t in ("model_description", "joint_states", "heel_strike", "com_pose")]
    player = stack.start(
        "player",
        params={"bag": str(recorded), "rate": 1.0, "topics": topics, "wait_for_subscribers": 20.0},
        log_level="info",
    )
    # stop the analysis node once the replay is under way, for longer than a one-sample history
    # (or a 1000-sample one at the bag's pace) holds
    assert stack.spin_until(lambda: len(seen) >= 1, 60.0), stack.log_text("player")
    stack.frozen_for(analysis.pid, FREEZE_S)
    assert stack.spin_until(lambda: player.poll() is not None, 120.0), stack.log_text("player")
    assert player.returncode == 0, stack.log_text("player")

    def analysed() -> dict[str, str]:
        return diagnostics.get(f"{NS}/analysis", {})

    stack.spin_until(lambda: int(analysed().get("samples", 0)) >= n_states, 30.0)
    report = analysed()
    context = (report, stack.log_text("analysis")[-2000:], stack.log_text("player")[-2000:])
    assert report.get("missing_ticks") == "0", context
    assert int(report["samples"]) == n_states, context
    # held at an acknowledgement point (or, had the replay been over, at its final wait) while the
    # node was stopped, the player said so on /diagnostics, rather than drop messages to keep time
    held = f"a subscriber of {NS}/joint_states is behind"
    assert any(held in said for said in player_said), (player_said, context)
    assert float(diagnostics[f"{NS}/player"]["ack_wait_s"]) > 0.0, context
