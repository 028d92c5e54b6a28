"""Errors of the control layer (defined in walker_sim.errors, the bottom layer, where the laws are)."""

from __future__ import annotations

from walker_sim.errors import ControlError

__all__ = ["ControlError"]
