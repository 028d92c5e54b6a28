"""A stand-in simulator node for walker_sim.nodes.controller_sources, on a replayed clock (no ROS
graph): the rate limits of its refusals are tested on it."""

from __future__ import annotations

import json
import threading
from types import SimpleNamespace
from typing import Any

import pytest

from walker_sim.ros_contract import REJECT_REASONS


class ReplayedClock:
    """The perf_counter controller_sources reads, moved by hand (as test_simulator_pacing.py's)."""

    def __init__(self, now: float) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def controller_sources_on_a_replayed_clock(
    monkeypatch: pytest.MonkeyPatch, t0: float
) -> tuple[Any, Any, ReplayedClock]:
    """(ControllerSources of a stand-in simulator node, the node, its clock). The node records its
    status events as the topic carries them (JSON) in ``events``, its warnings in ``warnings``."""
    from walker_sim.nodes import controller_sources
    from walker_sim.nodes.controller_sources import ControllerSources

    clock = ReplayedClock(t0)
    monkeypatch.setattr(controller_sources, "time", SimpleNamespace(perf_counter=clock))
    events: list[dict[str, Any]] = []
    warnings: list[str] = []
    node = SimpleNamespace(
        lock=threading.RLock(),
        create_subscription=lambda *args: None,
        counters=dict.fromkeys(REJECT_REASONS, 0),
        stats={"swaps_refused": 0},
        log=SimpleNamespace(warning=warnings.append),
        status=SimpleNamespace(emit=lambda event: events.append(json.loads(json.dumps(event)))),
        events=events,
        warnings=warnings,
        active=None,
        k=0,
        get_namespace=lambda: "/walker",
        resolve_topic_name=lambda topic: f"/walker/{topic}",
        count_publishers=lambda topic: 0,
    )
    return ControllerSources(node), node, clock  # type: ignore[arg-type]
