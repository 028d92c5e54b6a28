"""Errors of :mod:`walker_analysis.animate`: one line naming what was wrong (a file, a value)."""

from __future__ import annotations


class AnimateError(Exception):
    """The animation cannot be made: bad input data, or a writer failed (the message says which)."""
