"""An analysis node killed mid-run and started again (issue 8's "kill and restart a node"):
the new node takes the simulator's state history and heel strikes from where it joins and numbers
its steps as the simulator does (step k ends with heel strike k: walker_analysis.step_numbering),
its first step partial; before, it counted from 1 again, so its analysis/steps disagreed with the
simulator's heel_strike events and with a bag of the same run.

ROS_DOMAIN_ID 69, localhost discovery only.
"""

from __future__ import annotations

import json
from typing import Any

from std_msgs.msg import String

from walker_sim.ros_contract import stream_qos


def test_a_restarted_analysis_node_numbers_steps_as_the_simulator(make_stack: Any) -> None:
    stack = make_stack(69)
    steps: list[dict[str, Any]] = []
    stack.node.create_subscription(
        String, "analysis/steps", lambda m: steps.append(json.loads(m.data)), stream_qos(100)
    )
    stack.start("analysis")
    stack.start("uvpdw_controller")
    params = {
        "mode": "realtime",
        "controller": "uvpdw_controller",
        "wait_for_nodes": ["tester", "analysis", "uvpdw_controller"],
        "stats_period": 0.5,
    }
    stack.start("simulator", params=params)
    stack.wait_event("started", 60.0)
    assert stack.spin_until(lambda: len(steps) >= 2, 60.0)
    first = stack.procs.pop("analysis")
    first.kill()
    first.wait()
    before = len(steps)
    stack.start("analysis")
    assert stack.spin_until(lambda: len(steps) >= before + 3, 60.0), stack.log_text("analysis")[-2000:]
    strikes = {int(e["step"]): float(e["time"]) for e in stack.strikes}
    assert [s["step"] for s in steps[:before]] == list(range(1, before + 1))
    later = steps[before:]
    numbers = [s["step"] for s in later]
    assert numbers == list(range(numbers[0], numbers[0] + len(later))) and numbers[0] > before, numbers
    for s in later:  # each step ends at the simulator's heel strike of its number
        assert abs(s["t_start"] + s["period"] - strikes[s["step"]]) < 1e-9, (s, strikes)
        if not s["partial"]:
            assert abs(s["t_start"] - strikes[s["step"] - 1]) < 1e-9, (s, strikes)
    assert [s["partial"] for s in later[1:]] == [False] * (len(later) - 1)
    for name in ("simulator", "uvpdw_controller"):
        proc = stack.procs.pop(name)
        proc.kill()
        proc.wait()
