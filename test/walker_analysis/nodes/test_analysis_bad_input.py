"""The analysis node given what no simulator sends (in-process, callbacks called directly): model
descriptions that are not complete ones, joint states with 1e308, NaN or the wrong lengths, heel
strikes that are not JSON. Nothing raises; the bad inputs are counted and warned about, the model
stays, and the next real samples are analysed.

ROS_DOMAIN_ID 157.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from walker_analysis.nodes.analysis_node import AnalysisNode
from walker_sim.parameters import WalkerParameters


@pytest.fixture
def node(monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=157)
    made = AnalysisNode(context=context)
    try:
        yield made
    finally:
        made.destroy_node()
        rclpy.try_shutdown(context=context)


def _state(k: int, values: tuple[float, ...]) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
    msg.position, msg.velocity, msg.effort = list(values[0:2]), list(values[2:4]), list(values[4:6])
    return msg


def test_analysis_node_survives_what_no_simulator_sends(node: Any) -> None:
    params = WalkerParameters()
    node._on_model(String(data=json.dumps({**params.to_dict(), "rate": 500.0})))
    model = node.model
    assert model is not None
    for text in ("not json", "[]", "{}", '{"radius": 0.3}', json.dumps({**params.to_dict(), "radius": "x"})):
        node._on_model(String(data=text))
    assert node.model is model, "an incomplete description replaced the model"
    for text in ("garbage", '{"time": ' + "9" * 400 + "}", '{"time": {"sec": 1e999}}', "[1, 2]"):
        node._on_heel_strike(String(data=text))
    huge = (1e308, -1e308, 1e308, 1e308, 1e308, -1e308)
    for k in range(200):
        node._on_joint_state(_state(k, huge))
    node._on_joint_state(_state(200, (math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)))
    bad_length = _state(201, (0.1, 0.2, 0.3, 0.4, 0.0, 0.0))
    bad_length.position = [0.1]
    node._on_joint_state(bad_length)
    assert node.samples == 0 and node.dropped == 202
    # Real samples are analysed as before.
    for k in range(300, 320):
        node._on_joint_state(_state(k, (-0.2, -0.4, 1.0, 0.3, 0.0, 0.5)))
    assert node.samples == 20
