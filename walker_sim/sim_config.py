"""The simulator's configuration: which parameters exist, which may change at runtime, their ranges.

Pure (no rclpy): the simulator node declares the ROS parameters and hands their values here, so
the same checks serve the node's start-up and its on-set-parameters callback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from walker_sim.disturbances import MAX_PUSH, DisturbanceError, Terrain, random_terrain, terrain_from_steps
from walker_sim.parameters import TORQUE_LIMIT, WalkerParameters
from walker_sim.state import WalkerState


class ConfigError(ValueError):
    """An invalid parameter; the message is the one line shown to the user."""


MODES = ("lockstep", "realtime")
MODEL_PARAMS = ("feet", "radius", "slope", "mass_hip", "mass_leg", "a", "b", "gravity")
# Parameters that may change while the node runs (validated in the on-set callback).
DYNAMIC_PARAMS = (
    "command_timeout",
    "torque_limit",
    "stale_ticks",
    "fall_height",
    "max_leg_angle",
    "max_step_time",
    "duration",
    "stats_period",
    "hold_at_end",
    "max_push",
)


@dataclass
class SimConfig:
    params: WalkerParameters
    rate: float
    mode: str
    initial_state: WalkerState
    initial_state_source: str  # "parameter" or a description of the limit cycle used
    controller: str
    controllers: list[str]
    command_timeout: float
    torque_limit: float
    stale_ticks: int
    fall_height: float
    max_leg_angle: float
    max_step_time: float
    duration: float
    wait_for_nodes: list[str]
    startup_timeout: float
    queue_depth: int
    stats_period: float
    hold_at_end: bool = False
    # nodes that record every controller's effort_command (volatile): tick 0 waits for their
    # subscription to each controller that publishes (a recorder late there lost every command)
    wait_for_recorders: list[str] = field(default_factory=list)
    gait: dict[str, Any] = field(default_factory=dict)
    max_push: float = 50.0  # largest accepted push impulse [N s] (issue 11)
    terrain: Terrain | None = None  # ground steps at the heel strikes


def check_range(name: str, value: float, low: float, high: float, unit: str, low_open: bool = False) -> None:
    bad = (value <= low if low_open else value < low) or value > high or not math.isfinite(value)
    if bad:
        bracket = "(" if low_open else "["
        raise ConfigError(
            f"{name}={value!r} is invalid: expected {bracket}{low:g}, {high:g}] {unit}".rstrip()
        )


# Tick rate [Hz]: a tick is the controller's zero-order-hold period, 1/rate s of sim time. Below
# 1 Hz a tick is longer than a whole step (~0.8 s) and 1/rate overflows to inf for tiny rates
# (rate:=1e-300 ended in "cannot convert float infinity to integer").
RATE_MIN, RATE_MAX = 1.0, 10_000.0
STARTUP_TIMEOUT_MAX = 3600.0  # s


def check_rate(value: Any) -> None:
    """Validate the simulator's ``rate`` (ConfigError with the reason); bringup's --rate too."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"rate={value!r} is invalid: expected a double")
    check_range("rate", value, RATE_MIN, RATE_MAX, "Hz")


def check_startup_timeout(value: Any) -> None:
    """Validate the simulator's ``startup_timeout`` (ConfigError); bringup's --startup-timeout too."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"startup_timeout={value!r} is invalid: expected a double")
    check_range("startup_timeout", value, 0.0, STARTUP_TIMEOUT_MAX, "s")


def check_dynamic(name: str, value: Any) -> None:
    """Validate one of DYNAMIC_PARAMS (raises ConfigError with the reason)."""
    if name == "hold_at_end":
        if not isinstance(value, bool):
            raise ConfigError(f"hold_at_end={value!r} is invalid: expected a bool (true or false)")
        return
    if name == "stale_ticks":
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= 10_000:
            raise ConfigError(f"stale_ticks={value!r} is invalid: expected an integer in [0, 10000] ticks")
        return
    if isinstance(value, bool) or not isinstance(value, float):
        raise ConfigError(f"{name}={value!r} is invalid: expected a double")
    if name == "command_timeout":
        check_range(name, value, 0.0, 3600.0, "s (0 disables the watchdog)")
    elif name == "torque_limit":
        # the bound every CLI's --torque-limit has (walker_sim.parameters.TORQUE_LIMIT)
        check_range(name, value, TORQUE_LIMIT.low, TORQUE_LIMIT.high, "N m", low_open=True)
    elif name == "fall_height":
        check_range(name, value, 0.0, 1.0, "(fraction of the leg length l)")
    elif name == "max_leg_angle":
        check_range(name, value, 0.0, math.pi / 2, "rad", low_open=True)
    elif name == "max_step_time":
        check_range(name, value, 0.0, 3600.0, "s of sim time", low_open=True)
    elif name == "duration":
        check_range(name, value, 0.0, 1e9, "s of sim time (0 = no limit)")
    elif name == "stats_period":
        check_range(name, value, 0.0, 3600.0, "s", low_open=True)
    elif name == "max_push":
        check_range(name, value, 0.0, MAX_PUSH, "N s")


def read_terrain(steps: list[Any], sigma: Any, seed: Any, count: Any, leg_length: float) -> Terrain | None:
    """The terrain parameters: ``terrain`` (a list of step heights, m) or ``terrain_sigma`` [m] with
    ``terrain_seed`` and ``terrain_steps`` (how many random steps); not both."""
    if isinstance(sigma, bool) or not isinstance(sigma, float):
        raise ConfigError(f"terrain_sigma={sigma!r} is invalid: expected a double")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise ConfigError(f"terrain_seed={seed!r} is invalid: expected an integer in [0, 2**63)")
    if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= 1_000_000:
        raise ConfigError(f"terrain_steps={count!r} is invalid: expected an integer in [1, 1000000]")
    if steps and sigma != 0.0:
        raise ConfigError("terrain and terrain_sigma are both set: expected one of them (a list, or random)")
    try:
        if steps:
            return terrain_from_steps([float(h) for h in steps], leg_length)
        if sigma != 0.0:
            return random_terrain(sigma, seed, count, leg_length)
    except DisturbanceError as exc:
        raise ConfigError(f"terrain: {exc}") from None
    return None


def type_error_text(name: str, default: Any, exc: Exception) -> str:
    kinds = {
        bool: "a bool",
        int: "an integer",
        float: "a double (write 1.0, not 1)",
        str: "a string",
        list: "a list",
    }
    return (
        f"{name}: wrong parameter type: expected {kinds.get(type(default), type(default).__name__)} ({exc})"
    )
