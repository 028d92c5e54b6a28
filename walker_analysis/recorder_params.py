"""The recorder node's parameters and their rules, without ROS: the node validates with them and
walker bringup checks the flags it hands to the recorder with the same rules before starting it."""

from __future__ import annotations

import math
from typing import Any

from walker_analysis import param_rules
from walker_analysis.bag.writer import MIN_BAG_SIZE

EXECUTORS = ("events", "single")


def validate_parameter(name: str, value: Any) -> str | None:
    """The reason ``value`` is not acceptable for parameter ``name``, or None."""
    if name == "output":
        if not isinstance(value, str) or not value.strip():
            return "output must be the path of the bag directory to create (e.g. -p output:=bags/run1)"
    elif name == "topics":
        return param_rules.topics_error(value)
    elif name in ("discovery_period", "flush_period"):
        number = param_rules.number(value)
        if number is None or not math.isfinite(number):
            return f"{name}={value!r}: {name} must be a finite number of seconds"
        if name == "discovery_period" and number <= 0.0:
            return "discovery_period must be > 0 s"
        if number < 0.0:
            return f"{name} must be >= 0 s"
    elif name == "chunk_size":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1024:
            return "chunk_size must be an integer >= 1024 bytes"
    elif name == "max_bag_size":
        if isinstance(value, bool) or not isinstance(value, int) or (value != 0 and value < MIN_BAG_SIZE):
            return f"max_bag_size must be 0 (no split) or an integer >= {MIN_BAG_SIZE} bytes"
    elif name == "max_bag_duration":
        number = param_rules.number(value)
        if number is None or not (number >= 0.0 and number != float("inf")):
            return "max_bag_duration must be a finite number of seconds >= 0 (0 = no split)"
    elif name == "fsync" and not isinstance(value, bool):
        return "fsync must be true or false"
    elif name == "executor" and value not in EXECUTORS:
        return f"executor must be one of {', '.join(EXECUTORS)}"
    return None
