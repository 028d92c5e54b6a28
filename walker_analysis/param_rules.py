"""Rules shared by the walker_analysis nodes' parameter validators, without ROS.

The recorder (walker_analysis.recorder_params, which walker bringup also applies to its flags),
the player and the foxglove_bridge judge a number and a topic list the same way; the bounds and
the messages around them stay with each node's own validator.
"""

from __future__ import annotations

import re
from typing import Any

TOPICS_EXAMPLE = "/joint_states"
NAMESPACE_MAX_LENGTH = 245  # characters, what rmw's validate_namespace accepts (Jazzy)
TOPIC_MAX_LENGTH = 247  # characters of a full topic name, what validate_full_topic_name accepts
_NAME_CHARS = re.compile(r"[A-Za-z0-9_/]*")  # ASCII only, as rmw's rule (fullmatch: no '\n' slips by)


def _name_problem(name: str, what: str, max_length: int) -> str | None:
    """rmw's rules for an absolute ROS name (a namespace or a full topic name), written out so that
    pure modules need no rclpy; test_flag_bounds and test_param_rules check they agree with rclpy."""
    if not name:
        return f"{what} must not be empty"
    if not name.startswith("/"):
        return f"{what} must be absolute, leading with a '/'"
    if not _NAME_CHARS.fullmatch(name):
        return f"{what} must not contain characters other than letters, digits, '_' and '/'"
    if "//" in name:
        return f"{what} must not contain repeated '/'"
    if name != "/" and name.endswith("/"):
        return f"{what} must not end with a '/'"
    if any(token[:1].isdigit() for token in name.split("/")):
        return "no token may start with a digit"
    if len(name) > max_length:
        return f"{what} must be at most {max_length} characters"
    return None


def namespace_problem(ns: str) -> str | None:
    """Why ``ns`` is not a valid ROS namespace (rclpy.validate_namespace's rules), or None."""
    return _name_problem(ns, "it", NAMESPACE_MAX_LENGTH)


def topic_problem(name: str) -> str | None:
    """Why ``name`` is not a topic the nodes can match, or None. A relative name (``joint_states``)
    is resolved from the root, as the nodes do; then rclpy.validate_full_topic_name's rules ('/' is
    a namespace, not a topic; '~' and '{...}' substitutions are not expanded here)."""
    full = name if name.startswith("/") else "/" + name
    if full == "/":
        return f"{name!r} names no topic"
    if "~" in name or "{" in name:  # rclpy expands them for a node's own names, not in a value
        return (
            f"{name!r}: '~' and '{{...}}' substitutions are not expanded in a topic list: "
            "give the full name, e.g. '/walker/joint_states'"
        )
    why = _name_problem(full, "a topic name", TOPIC_MAX_LENGTH)
    return None if why is None else f"{name!r}: {why}"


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
    each a valid topic name (:func:`topic_problem`): relative names (``joint_states``) are
    accepted, as the nodes resolve them from the root; '' and '/' name no topic, and a name rmw
    would refuse ('a b', '/9x') could never be matched, so it is refused instead of recording nothing.
    """
    if value is None:
        return None
    usage = f"topics must be a list of topic names, e.g. -p topics:=\"['{example}']\""
    if not isinstance(value, list | tuple) or not all(isinstance(t, str) for t in value):
        return usage
    for name in value:
        why = "'' names no topic" if not name else topic_problem(name)
        if why is not None:
            return f"{usage}: {why}"
    return None
