"""An analysis node killed mid-run and started again (issue 8's "kill and restart a node"):
the new node takes the simulator's state history and heel strikes from where it joins and numbers
its steps as the simulator does (step k ends with heel strike k: walker_analysis.step_numbering),
its first step partial; before, it counted from 1 again, so its analysis/steps disagreed with the
simulator's heel_strike events and with a bag of the same run.

A simulator killed and started again without a reset (its clock from 0 again) starts the
analysis node's steps afresh, none spanning the two runs.

ROS_DOMAIN_IDs 69 and 70, localhost discovery only.
"""

from __future__ import annotations

import json
from typing import Any

from std_msgs.msg import String

from walker_sim.ros_contract import stream_qos


def _analysed(stack: Any, **params: Any) -> list[dict[str, Any]]:
    """An analysis node, a uvpdw_controller and a simulator with ``params`` on ``stack``, started;
    the analysis/steps records as they come."""
    steps: list[dict[str, Any]] = []
    stack.node.create_subscription(
        String, "analysis/steps", lambda m: steps.append(json.loads(m.data)), stream_qos(100)
    )
    stack.start("analysis")
    stack.start("uvpdw_controller")
    _simulator(stack, **params)
    stack.wait_event("started", 60.0)
    return steps


def _simulator(stack: Any, **params: Any) -> None:
    wait = ["tester", "analysis", "uvpdw_controller"]
    stack.start("simulator", params={"controller": "uvpdw_controller", "wait_for_nodes": wait, **params})


def test_a_restarted_analysis_node_numbers_steps_as_the_simulator(make_stack: Any) -> None:
    stack = make_stack(69)
    steps = _analysed(stack, mode="realtime", stats_period=0.5)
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


def test_a_simulator_restarted_without_a_reset_starts_the_analysis_afresh(make_stack: Any) -> None:
    """The simulator SIGKILLed mid-run and started again while the analysis node runs on: its
    clock starts at 0 again with no reset event. The node's steps of the new run are numbered from
    1 (partial) as the new simulator's heel strikes, and none spans the two runs (before, one ran
    from the old run's last heel strike across the jump back in time: a negative period)."""
    stack = make_stack(70)
    steps = _analysed(stack, mode="lockstep")
    assert stack.spin_until(lambda: len(steps) >= 3, 60.0)
    old = stack.procs.pop("simulator")
    old.kill()
    old.wait()
    before, n_strikes = len(steps), len(stack.strikes)
    _simulator(stack, mode="lockstep")
    assert stack.spin_until(lambda: len(steps) >= before + 3, 60.0), stack.log_text("analysis")[-2000:]
    later = steps[before:]
    # the old run's steps up to its kill may still arrive: the new run's begin at its step 1
    first_new = next(i for i, s in enumerate(later) if s["step"] == 1)
    new = later[first_new:]
    assert all(s["period"] > 0.0 for s in steps), [s for s in steps if s["period"] <= 0.0]
    assert new[0]["partial"] and new[0]["t_start"] == 0.0
    assert [s["step"] for s in new] == list(range(1, len(new) + 1))
    strikes = {int(e["step"]): float(e["time"]) for e in stack.strikes[n_strikes:]}
    for s in new:  # each ends at the new simulator's heel strike of its number
        assert abs(s["t_start"] + s["period"] - strikes[s["step"]]) < 1e-9, (s, strikes)
    assert "time went back" in stack.log_text("analysis")
    for name in ("simulator", "uvpdw_controller"):
        proc = stack.procs.pop(name)
        proc.kill()
        proc.wait()
