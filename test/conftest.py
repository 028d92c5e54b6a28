"""Fixtures shared by every rclpy test: a Stack per test (integration/_stack.py), always torn down."""

from __future__ import annotations

import importlib.util
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest


def pytest_configure(config: pytest.Config) -> None:
    """The test process and every process it starts (the test nodes, strangers' scripts) load the
    nodes' Fast DDS profile, as the nodes do (ros_runtime.use_fastdds_profile). Without it the
    test's reader, matched with the controller before tick 0, once got none of its commands while
    the simulator's states still came (test_controller_gate beside two CPU hogs): what a reader on
    Fast DDS's shared-memory port does after a writer's process marks the port broken (see
    walker_sim/data/fastdds_profile.xml); not seen again in 20 runs since.
    """
    from walker_sim.ros_runtime import use_fastdds_profile

    use_fastdds_profile()
    # A suite started in the background of a shell without job control (`cmd &` in a script, some
    # CI runners) inherits SIGINT ignored, and an ignored signal stays ignored across exec: every
    # `walker` the tests start would then ignore the Ctrl-C the tests send it (Python installs its
    # KeyboardInterrupt handler only where SIGINT is at its default), and six Ctrl-C tests failed
    # that way in a clean clone. A handled signal is reset to the default at exec, so children
    # start as from a terminal.
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def load_stack_helpers() -> ModuleType:
    name = "compass_walker_test_stack"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, Path(__file__).parent / "integration" / "_stack.py"
        )
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.fixture(scope="session")
def record_bringup() -> Callable[..., Path]:
    """record_bringup(bag, domain_id, seconds=6.0) -> bag: a lockstep run recorded by bringup."""
    fn: Callable[..., Path] = load_stack_helpers().record_bringup
    return fn


@pytest.fixture(scope="session")
def bag_stamps() -> Callable[..., list[int]]:
    """bag_stamps(reader, topic, msg_type) -> the stamps [ns] of a topic's messages in a bag."""
    fn: Callable[..., list[int]] = load_stack_helpers().Stack.bag_stamps
    return fn


@pytest.fixture
def make_stack() -> Iterator[Callable[[int], Any]]:
    """make_stack(domain_id) -> Stack; every stack made is closed (children killed) afterwards."""
    helpers = load_stack_helpers()
    made: list[Any] = []

    def make(domain_id: int) -> Any:
        stack = helpers.Stack(domain_id)
        made.append(stack)
        return stack

    try:
        yield make
    finally:
        for stack in made:
            stack.close()


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[int], Any]]:
    """ros_domain(domain_id) -> an rclpy Context on that ROS domain with localhost discovery only
    (in this process's environment too, for the nodes it starts); shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    made: list[Any] = []

    def make(domain_id: int) -> Any:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        made.append(ctx)
        return ctx

    try:
        yield make
    finally:
        for ctx in made:
            rclpy.try_shutdown(context=ctx)  # type: ignore[attr-defined]
