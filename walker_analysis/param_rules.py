"""Rules shared by the walker_analysis nodes' parameter validators, without ROS.

The recorder (walker_analysis.recorder_params, which walker bringup also applies to its flags),
the player and the foxglove_bridge judge a number and a topic list the same way; the bounds and
the messages around them stay with each node's own validator.
"""

from __future__ import annotations

from typing import Any

TOPICS_EXAMPLE = "/joint_states"


def number(value: Any) -> float | None:
    """``value`` as a float if it is an int or a float, else None.

    A bool is not a number here although Python's True is an int (rclpy gives ``-p rate:=true`` as
    True). NaN and inf come back as they are: each caller's bound decides whether they fit. An int
    too large for a float is None (rclpy's are int64, but a validator may be called directly).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:
        return None


def topics_error(value: Any, example: str = TOPICS_EXAMPLE) -> str | None:
    """Why ``value`` is not an acceptable ``topics`` parameter, or None.

    Unset (None) and an empty list are fine (every topic). Otherwise a list or tuple of strings,
    each with something other than '/' in it: relative names (``joint_states``) are accepted, as
    the nodes resolve them from the root; '' and '/' name no topic.
    """
    if value is None:
        return None
    if not isinstance(value, list | tuple) or not all(isinstance(t, str) and t.strip("/") for t in value):
        return f"topics must be a list of topic names, e.g. -p topics:=\"['{example}']\""
    return None
