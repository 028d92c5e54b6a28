"""JSON payloads from the graph and from bags (std_msgs/String events, descriptions): untrusted
input, read without raising.

One place for what every reader of such a payload needs: ``json.loads`` raises ValueError for
text that is no JSON, TypeError for no text, and RecursionError for nesting deeper than the
interpreter's stack (``"[" * 100000`` from anyone on the topic); a JSON integer may be too large
for a float (OverflowError), and ``NaN``/``Infinity`` are accepted by ``json.loads``.
"""

from __future__ import annotations

import json
import math
from typing import Any

JSON_ERRORS = (ValueError, TypeError, RecursionError)  # what json.loads raises on bad input


def json_value(text: str) -> Any:
    """The JSON value in ``text``, or None when it is not JSON (or is null)."""
    try:
        return json.loads(text)
    except JSON_ERRORS:
        return None


def json_object(text: str) -> dict[str, Any] | None:
    """The JSON object in ``text``, or None (not JSON, or not an object)."""
    value = json_value(text)
    return value if isinstance(value, dict) else None


def finite_number(value: object) -> float | None:
    """A JSON number as a finite float, else None (bools, strings, nan, inf, integers too large)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        v = float(value)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None
