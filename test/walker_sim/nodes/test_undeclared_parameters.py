"""Setting an undeclared parameter, through the parameter service, on every node of the stack:
the reason names the parameter and lists the declared ones (rclpy's own says "...: []").

ROS_DOMAIN_ID 153.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from walker_analysis.bag.qos import QosProfile
from walker_analysis.bag.writer import BagWriter
from walker_sim.ros_runtime import UndeclaredParameterError

NODES = {  # node -> (executable, parameters, two of its declared parameters)
    "simulator": ("simulator", {"mode": "lockstep"}, ("torque_limit", "feet")),
    "uvpdw_controller": ("uvpdw_controller", {}, ("phi", "torque_limit")),
    "analysis": ("analysis", {}, ("publish_every", "marker_period")),
    "recorder": ("recorder", {}, ("output", "discovery_period")),
}
# The player never spins its node while it plays (its parameter services do not answer): its
# message is checked in-process below.


def _bag(path: Path) -> Path:
    with BagWriter(path) as writer:
        writer.add_topic("/walker/joint_states", "sensor_msgs/msg/JointState", [QosProfile(depth=10)])
        for k in range(20):
            writer.write(
                "/walker/joint_states", serialize_message(JointState()), 1_000_000_000 + k * 10_000_000
            )
    return path


def _call(stack: Any, srv: Any, name: str, request: Any) -> Any:
    client = stack.node.create_client(srv, name)
    # the nodes start at once: on a loaded 2-core machine each start can take several seconds
    assert client.wait_for_service(timeout_sec=60.0), f"no {name} service"
    future = client.call_async(request)
    assert stack.spin_until(future.done, 10.0)
    return future.result()


def test_undeclared_parameter_is_named_with_the_declared_ones(make_stack: Any, tmp_path: Path) -> None:
    stack = make_stack(153)
    for name, (exe, params, _) in NODES.items():
        extra = dict(params)
        if name == "recorder":
            extra["output"] = str(tmp_path / "recorded")
        stack.start(exe, params=extra)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0)
    for name, (_, _, declared) in NODES.items():
        request = SetParameters.Request()
        request.parameters = [ParameterMsg(name="no_such_parameter", value=value)]
        result = _call(stack, SetParameters, f"{name}/set_parameters", request).results[0]
        assert not result.successful
        reason = result.reason
        assert f"/walker/{name} has no parameter 'no_such_parameter'" in reason, reason
        assert "declared parameters:" in reason and all(d in reason for d in declared), reason
        assert "[]" not in reason
        atomic = SetParametersAtomically.Request()
        atomic.parameters = [
            ParameterMsg(name=declared[0], value=value),
            ParameterMsg(name="other_missing", value=value),
        ]
        result = _call(stack, SetParametersAtomically, f"{name}/set_parameters_atomically", atomic).result
        assert not result.successful and "'other_missing'" in result.reason, result.reason
        assert stack.procs[name].poll() is None, f"{name} died"


def test_player_names_the_undeclared_parameter(tmp_path: Path) -> None:
    from walker_analysis.nodes.player_node import PlayerNode

    context = Context()
    rclpy.init(context=context, domain_id=153)
    try:
        node = PlayerNode(
            context=context, parameter_overrides=[Parameter("bag", value=str(_bag(tmp_path / "b")))]
        )
        try:
            with pytest.raises(UndeclaredParameterError) as caught:
                node.set_parameters([Parameter("no_such_parameter", value=1.0)])
            text = str(caught.value)
            assert "/player has no parameter 'no_such_parameter'" in text and "bag, clock" in text, text
        finally:
            node.close()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
