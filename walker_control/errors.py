"""Errors of the control layer."""

from __future__ import annotations


class ControlError(ValueError):
    """A control law cannot be used as asked (wrong feet, bad gain); the message says why."""
