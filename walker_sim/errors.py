"""Errors raised by the physics layer."""

from __future__ import annotations


class WalkerSimError(Exception):
    """Base class of every error walker_sim raises."""


class ParameterError(WalkerSimError, ValueError):
    """A model parameter is missing, of the wrong type, or outside its valid range.

    The message names the parameter, the offending value and the valid range, so that a CLI
    or a ROS parameter callback can show it to the user as it is.
    """

    def __init__(self, name: str, value: object, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        super().__init__(f"{name}={value!r} is invalid: expected {expected}")


class StateError(WalkerSimError, ValueError):
    """A state vector is malformed (wrong length, NaN/inf) or physically impossible."""


class ControlError(ValueError):
    """A control law cannot be used as asked (wrong feet, bad gain); the message says why.

    Raised by :mod:`walker_sim.laws` (re-exported as ``walker_control.errors.ControlError``). Not a
    WalkerSimError: the control layer's errors are told apart from the physics layer's.
    """
