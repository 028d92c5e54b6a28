"""The simulator node's catch of a numerical failure that is not an IntegrationError: any
ArithmeticError out of the engine's tick (a ZeroDivisionError, an OverflowError) halts the run as
a fall that names it, and the node keeps the state it had and publishes nothing of that tick.

Through the graph this path cannot be reached (commands are clipped to torque_limit <= 1e6 N m
first; test_simulator_node.py drives the IntegrationError one over ROS), so the engine's tick is
replaced here, in process, and the node's tick called as its command thread calls it.
ROS_DOMAIN_ID 177, localhost discovery only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from rclpy.parameter import Parameter

from walker_sim.nodes.simulator_node import SimulatorNode
from walker_sim.state import WalkerState

INITIAL = [-0.2, 0.2, 1.1, 0.9]


@pytest.fixture
def node(ros_domain: Callable[[int], Any]) -> Iterator[SimulatorNode]:
    ctx = ros_domain(177)
    made = SimulatorNode(context=ctx, parameter_overrides=[Parameter("initial_state", value=INITIAL)])
    try:
        yield made
    finally:
        made.port.close()
        made.destroy_node()  # type: ignore[no-untyped-call]


@pytest.mark.parametrize(
    "error", [ZeroDivisionError("float division by zero"), OverflowError("math range error")]
)
def test_an_arithmetic_error_of_the_engine_is_a_fall_that_keeps_the_state(
    node: SimulatorNode, monkeypatch: pytest.MonkeyPatch, error: ArithmeticError
) -> None:
    events: list[tuple[str, dict[str, Any]]] = []
    monkeypatch.setattr(node, "event", lambda kind, **info: events.append((kind, info)))
    published: list[int] = []
    monkeypatch.setattr(node, "_publish_state", lambda: published.append(node.k))

    def failing(dt: float, u: tuple[float, float]) -> Any:
        raise error

    before = node.sim.state
    monkeypatch.setattr(node.sim, "advance", failing)
    with node.lock:
        node._tick((0.0, 1.0))
    assert node.halted and node.k == 0 and node.stats["ticks"] == 0 and node.stats["falls"] == 1
    assert node.sim.state == before == WalkerState(*INITIAL)
    assert published == []
    assert events == [
        (
            "fall",
            {"reason": f"numerical failure: {error}", "state": INITIAL, "steps": 0, "episode": node.episode},
        )
    ]
