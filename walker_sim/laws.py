"""The paper's torque laws as pure functions of the state.

Every law maps (theta1, theta2, theta1', theta2') to the commanded torques [u1 (ankle), u2 (hip)]
of Eq. (1). The energy-based laws divide by a velocity that can vanish (theta_H' for UVPDW,
(mu + 1) theta1' - theta2' for CTR); there the torque is clipped to ``torque_limit`` and the
sample is flagged as saturated, so the output is never inf or NaN.

The arithmetic is the compiled engine's (walker_sim.engine.laws.law_torque, one implementation
for the simulator's integration and the controller node); these classes hold a law's gains,
validate them and name the law to the engine (:meth:`ControlLaw.engine_law`).

They live in walker_sim (the bottom layer) because the simulator starts on a law's limit cycle
(:mod:`walker_sim.limit_cycle`); ``walker_control.laws`` re-exports them for the controllers.
"""

from __future__ import annotations

import math
from abc import ABC
from typing import ClassVar

from walker_sim.engine.laws import law_torque
from walker_sim.engine.layout import LAW_CODES, set_law
from walker_sim.errors import ControlError, ParameterError
from walker_sim.model import WalkerModel
from walker_sim.parameters import TORQUE_LIMIT, Feet

DEFAULT_TORQUE_LIMIT = 20.0  # N m; far above the paper's gaits (|u| < 2 N m), far below a blow-up


def check_gain(name: str, value: float) -> None:
    """A law's rule for ``phi``, ``mu`` or ``torque_limit``: ControlError naming the valid range.

    The laws, the controller nodes' parameters (before any model is known) and their set-parameter
    callbacks apply it; torque_limit's range is walker_sim.parameters.TORQUE_LIMIT, the one every
    CLI's --torque-limit and the simulator's parameter have."""
    if name == "torque_limit":
        try:
            TORQUE_LIMIT.check(value)
        except ParameterError as exc:
            raise ControlError(str(exc)) from None
    elif name == "phi":
        if not (math.isfinite(value) and abs(value) < 0.5):
            raise ControlError(f"phi={value!r}: expected a virtual slope in (-0.5, 0.5) rad")
    elif name == "mu":
        if not (math.isfinite(value) and 0.0 <= value <= 1e3):
            raise ControlError(f"mu={value!r}: expected a torque ratio u1/u2 in [0, 1000]")
    else:
        raise ControlError(f"{name}: expected one of the gains phi, mu, torque_limit")


class ControlLaw(ABC):
    """A state-feedback torque law for one model."""

    name: ClassVar[str]
    needs_ankle: ClassVar[bool] = False

    def __init__(self, model: WalkerModel, torque_limit: float = DEFAULT_TORQUE_LIMIT) -> None:
        check_gain("torque_limit", torque_limit)
        if self.needs_ankle and not model.feet.has_ankle_actuator:
            raise ControlError(
                f"controller {self.name} needs an ankle actuator, which only flat feet have "
                f"({model.feet.value} feet are driven at the hip only: use uvpdw or passive)"
            )
        self.model = model
        self.torque_limit = torque_limit
        self._p = model.engine_array.copy()

    def _bind(self) -> None:
        """Write the law's code and gains into its engine array (after the gains are set)."""
        set_law(self._p, *self.engine_law())

    def engine_law(self) -> tuple[float, float, float, float]:
        """(law code, M g tan(phi), mu, torque limit): the law as the compiled engine runs it."""
        return (LAW_CODES[self.name], 0.0, 0.0, self.torque_limit)

    def torque_flagged(self, t1: float, t2: float, d1: float, d2: float) -> tuple[float, float, bool]:
        """[u1, u2] and whether the torque limit was hit (a control singularity)."""
        u1, u2, saturated = law_torque(self._p, float(t1), float(t2), float(d1), float(d2))
        return (u1, u2, bool(saturated))

    def torque(self, t1: float, t2: float, d1: float, d2: float) -> tuple[float, float]:
        u1, u2, _ = self.torque_flagged(t1, t2, d1, d2)
        return (u1, u2)

    def describe(self) -> dict[str, float | str]:
        return {"controller": self.name, "torque_limit": self.torque_limit}


class PassiveLaw(ControlLaw):
    """Zero torque: passive dynamic walking (on a slope)."""

    name = "passive"

    def __init__(self, model: WalkerModel, torque_limit: float = DEFAULT_TORQUE_LIMIT) -> None:
        super().__init__(model, torque_limit)
        self._bind()


class _VirtualSlopeLaw(ControlLaw):
    """A law parameterised by the virtual slope phi (rad)."""

    def __init__(self, model: WalkerModel, phi: float, torque_limit: float = DEFAULT_TORQUE_LIMIT) -> None:
        super().__init__(model, torque_limit)
        check_gain("phi", phi)
        self.phi = phi
        # M g tan(phi): the uniform virtual gravity force along X (Eq. 9-11).
        self.force = model.M * model.g * math.tan(phi)
        self.mu = 0.0
        self._bind()

    def engine_law(self) -> tuple[float, float, float, float]:
        return (LAW_CODES[self.name], self.force, self.mu, self.torque_limit)

    def describe(self) -> dict[str, float | str]:
        return {**super().describe(), "phi": self.phi}


class UniformVirtualGravityLaw(_VirtualSlopeLaw):
    """VPDW by uniform virtual gravity g tan(phi) along X, Eq. (8): S u = sum m_i g tan(phi) J_Xi^T."""

    name = "vpdw"
    needs_ankle = True


class CTRLaw(_VirtualSlopeLaw):
    """VPDW by the constant torque ratio u1 = mu u2: the CTR formula, Eq. (12)."""

    name = "ctr"
    needs_ankle = True

    def __init__(
        self, model: WalkerModel, phi: float, mu: float, torque_limit: float = DEFAULT_TORQUE_LIMIT
    ) -> None:
        super().__init__(model, phi, torque_limit)
        check_gain("mu", mu)
        self.mu = mu
        self._bind()

    def describe(self) -> dict[str, float | str]:
        return {**super().describe(), "mu": self.mu}


class UVPDWLaw(_VirtualSlopeLaw):
    """Underactuated VPDW, hip torque only: u_H = M g tan(phi) X_g' / theta_H', Eq. (23)."""

    name = "uvpdw"


LAWS: dict[str, type[ControlLaw]] = {
    law.name: law for law in (PassiveLaw, UniformVirtualGravityLaw, CTRLaw, UVPDWLaw)
}


def make_law(
    name: str,
    model: WalkerModel,
    phi: float = 0.01,
    mu: float = 2.5,
    torque_limit: float = DEFAULT_TORQUE_LIMIT,
) -> ControlLaw:
    """Build a law by its name (passive, vpdw, ctr, uvpdw) with the given gains."""
    if name == "passive":
        return PassiveLaw(model, torque_limit)
    if name == "vpdw":
        return UniformVirtualGravityLaw(model, phi, torque_limit)
    if name == "ctr":
        return CTRLaw(model, phi, mu, torque_limit)
    if name == "uvpdw":
        return UVPDWLaw(model, phi, torque_limit)
    raise ControlError(f"controller={name!r}: expected one of {', '.join(LAWS)}")


def feet_support(feet: Feet) -> list[str]:
    """Which laws a foot model admits."""
    return [n for n, law in LAWS.items() if feet.has_ankle_actuator or not law.needs_ankle]
