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


class IntegrationError(WalkerSimError, FloatingPointError):
    """The stance-phase integration cannot go on: the adaptive step fell below the engine's
    smallest (1e-14 s) without meeting its tolerance, one integration took more steps than the
    engine allows (walker_sim.integration_errors.attempt_cap), or the state became non-finite.

    ``what`` says which, ``time`` (None: unknown) and ``state`` where; ``where`` names the walking
    step (or batch row) when the caller knows it, ``step`` its number when it is a walk's (from 1,
    as :func:`walker_sim.hybrid.simulate` counts), ``detail`` why the dynamics are stiff or
    singular there for these parameters and what to try (walker_sim.integration_errors),
    ``completed`` the walk's steps before it (:func:`walker_sim.hybrid.simulate`). Still a
    FloatingPointError, as before this class existed, so callers that caught that go on working.
    """

    def __init__(
        self,
        what: str,
        time: float | None,
        state: tuple[float, float, float, float],
        where: str = "",
        detail: str = "",
        step: int | None = None,
    ) -> None:
        self.what, self.time, self.state, self.where, self.detail = what, time, state, where, detail
        self.step = step
        # a walk's steps completed before the failure (walker_sim.hybrid.simulate sets its
        # StepRecords), so that a caller can still report them; not pickled
        self.completed: tuple[object, ...] = ()
        t1, t2, d1, d2 = state
        at = what + (f" at t = {time:.6f} s" if time is not None else "") + (f" {where}" if where else "")
        text = f"{at} (there theta1 {t1:.4g}, theta2 {t2:.4g} rad, dtheta1 {d1:.3g}, dtheta2 {d2:.3g} rad/s)"
        super().__init__(f"{text}: {detail}" if detail else text)

    def __reduce__(self) -> tuple[type[IntegrationError], tuple[object, ...]]:
        # picklable across worker processes and Dask (the arguments are not the message)
        return (type(self), (self.what, self.time, self.state, self.where, self.detail, self.step))

    def located(self, where: str) -> IntegrationError:
        """The same error with ``where`` (the step or batch row) said otherwise."""
        return type(self)(self.what, self.time, self.state, where, self.detail, self.step)


class SingularImpactError(IntegrationError, ZeroDivisionError):
    """The heel-strike impulse equations are singular at the impact (a ZeroDivisionError, as before)."""
