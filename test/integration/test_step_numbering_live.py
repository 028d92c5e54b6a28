"""One step numbering on the running stack, across a reset (issue 8, section 5).

Simulator (lockstep) + UVPDW controller + analysis node; after two heel strikes the tester calls
``reset``: the simulator's heel_strike events and the analysis node's analysis/steps both count
again from 1, the first step of each episode flagged partial, and the records agree step by step.
ROS_DOMAIN_ID 77, localhost discovery.
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from std_msgs.msg import String
from std_srvs.srv import Trigger

from walker_sim.ros_contract import stream_qos


def test_reset_restarts_the_numbering_in_events_and_analysis(make_stack: Any) -> None:
    stack = make_stack(77)
    steps: list[dict[str, Any]] = []
    sub = stack.node.create_subscription(
        String, "analysis/steps", lambda m: steps.append(json.loads(m.data)), stream_qos(100)
    )
    stack.start("uvpdw_controller")
    stack.start("analysis")
    # the simulator waits for the analysis node, not for its steps topic to reach this test node
    # (volatile: a record sent before the match is gone; under load the first 13 were)
    assert stack.spin_until(lambda: sub.get_publisher_count() > 0, 60.0)
    stack.start(
        "simulator",
        params={
            "mode": "lockstep",
            "controller": "uvpdw_controller",
            "duration": 0.0,
            "wait_for_nodes": ["tester", "analysis"],
            "command_timeout": 5.0,
        },
    )
    stack.wait_event("started", 60.0)
    assert stack.spin_until(lambda: len(steps) >= 2, 60.0), steps
    client = stack.node.create_client(Trigger, "reset")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(Trigger.Request())
    assert stack.spin_until(future.done, 10.0)
    result = future.result()
    assert result is not None and result.success
    reset = stack.wait_event("reset", 10.0)
    # The reset event (status) may overtake the last heel_strike before it (another topic): count
    # the strikes before the reset once one after it has arrived (heel_strike is in order).
    assert stack.spin_until(lambda: any(s["time"] >= reset["time"] for s in stack.strikes), 60.0)
    n_before = len([s for s in stack.strikes if s["time"] < reset["time"]])
    assert stack.spin_until(lambda: len(steps) >= n_before + 2, 60.0), steps
    # the analysis node's records and the simulator's events come on different topics
    assert stack.spin_until(lambda: len(stack.strikes) >= n_before + 2, 60.0), stack.strikes
    stack.stop("simulator")

    events = [(s["step"], s["partial"]) for s in stack.strikes]
    expect = [(k, k == 1) for k in range(1, n_before + 1)]
    assert events[:n_before] == expect
    assert events[n_before : n_before + 2] == [(1, True), (2, False)]  # counted again from the reset
    live = [(s["step"], s["partial"]) for s in steps]
    assert live[: n_before + 2] == events[: n_before + 2]
    after = [s for s in steps if s["t_start"] >= reset["time"] - 1e-9]
    assert after[0]["t_start"] == pytest.approx(reset["time"], abs=1e-9)  # step 1 from the reset
    # each record ends at its heel strike
    for rec, ev in zip(steps, stack.strikes, strict=False):
        assert rec["t_start"] + rec["period"] == pytest.approx(ev["time"], abs=1e-9)
