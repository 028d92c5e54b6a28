"""Model parameters: one typed record with units, defaults (Table I) and bounds.

This is the single source of truth for the biped's physical description. The simulator node
publishes it latched (as JSON from :meth:`WalkerParameters.to_dict`); controllers and analysis
rebuild the very same record with :meth:`WalkerParameters.from_dict`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from walker_sim.errors import ParameterError

FEET_EXPECTED = "one of flat, semicircular, virtual_flat"


class Feet(enum.Enum):
    """The three foot models of the paper."""

    FLAT = "flat"  # Eq. (1): point contact with an actuated ankle, S = [[1, 1], [0, -1]]
    SEMICIRCULAR = "semicircular"  # Eq. (21): rolling contact X = R*theta1, hip torque only
    VIRTUAL_FLAT = "virtual_flat"  # Sec. V-B: Eq. (1) plus the virtual ankle torque -M R g sin(theta1)

    @classmethod
    def parse(cls, text: str) -> Feet:
        """Accept 'flat', 'semicircular', 'virtual_flat' or 'virtual-flat' (the older spelling).

        Output (``value``, error messages, ``to_dict``) always spells it ``virtual_flat``, as the
        ROS parameter and the docs do.
        """
        key = text.strip().lower().replace("-", "_")
        for feet in cls:
            if feet.value == key:
                return feet
        raise ParameterError("feet", text, FEET_EXPECTED)

    @property
    def has_ankle_actuator(self) -> bool:
        return self is Feet.FLAT


@dataclass(frozen=True)
class ParameterSpec:
    """Unit, default and closed/open bounds of one scalar parameter."""

    name: str
    unit: str
    default: float
    low: float
    high: float
    low_inclusive: bool
    description: str

    def check(self, value: float) -> None:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ParameterError(self.name, value, f"a finite number in {self.range_text()}")
        below = value < self.low if self.low_inclusive else value <= self.low
        if below or value > self.high:
            raise ParameterError(self.name, value, f"{self.range_text()} {self.unit}".rstrip())

    def range_text(self) -> str:
        return f"{'[' if self.low_inclusive else '('}{self.low:g}, {self.high:g}]"


# The smallest point mass [kg]. The mass matrix M(theta) has eigenvalues of order m_H l^2 and
# m b^2, and M^-1 (torque limit) sets the joint accelerations: with a leg of 1e-20 kg the swing
# leg's acceleration under the default 20 N m is ~1e22 rad/s^2 and the integrator's step underflows
# (1e-300 kg divides by zero). From 1 g up, with the 1e4 kg maximum, the mass ratio stays <= 1e7, so
# M is well-conditioned in double precision (round-off ~1e-16 * 1e7 = 1e-9) and the default
# gaits' accelerations stay in the integrator's range.
MIN_MASS = 1e-3

# Table I of the paper: m_H = 10 kg, m = 5 kg, a = b = 0.5 m (l = a + b = 1 m).
SPECS: dict[str, ParameterSpec] = {
    s.name: s
    for s in (
        ParameterSpec("mass_hip", "kg", 10.0, MIN_MASS, 1e4, True, "hip point mass m_H"),
        ParameterSpec("mass_leg", "kg", 5.0, MIN_MASS, 1e4, True, "leg point mass m"),
        ParameterSpec("a", "m", 0.5, 0.0, 100.0, False, "foot (tip) to leg mass distance"),
        ParameterSpec("b", "m", 0.5, 0.0, 100.0, False, "leg mass to hip distance"),
        ParameterSpec("radius", "m", 0.5, 0.0, 100.0, True, "foot radius R (0 = point feet)"),
        ParameterSpec("slope", "rad", 0.0, -0.5, 0.5, True, "ground slope, positive downhill"),
        ParameterSpec("gravity", "m/s^2", 9.81, 0.0, 100.0, False, "gravitational acceleration g"),
    )
}

# The saturation of every applied torque [N m] (the controllers' and the simulator's torque_limit;
# not part of the model record, but bounded here so every CLI and node share the bound). Above
# 1e6 N m a saturated law accelerates the default legs by > 1e6 rad/s^2: the integrator's step
# underflows (1e10 N m fails at t = 0). The paper's gaits need |u| < 2 N m.
TORQUE_LIMIT = ParameterSpec("torque_limit", "N m", 20.0, 0.0, 1e6, False, "saturation of every torque")


@dataclass(frozen=True)
class WalkerParameters:
    """The compass-like biped's physical parameters (SI units).

    The defaults are the robot of the paper's Fig. 8: Table I with semicircular feet, R = 0.5 m.
    """

    feet: Feet = Feet.SEMICIRCULAR
    radius: float = 0.5
    slope: float = 0.0
    mass_hip: float = 10.0
    mass_leg: float = 5.0
    a: float = 0.5
    b: float = 0.5
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if not isinstance(self.feet, Feet):
            raise ParameterError("feet", self.feet, FEET_EXPECTED)
        for spec in SPECS.values():
            spec.check(getattr(self, spec.name))
        if self.radius >= self.l:
            raise ParameterError("radius", self.radius, f"0 <= radius < l = a + b = {self.l:g} m")
        if self.feet is Feet.FLAT and self.radius != 0.0:
            raise ParameterError(
                "radius", self.radius, "0 for flat feet (use semicircular or virtual_flat feet for R > 0)"
            )

    @property
    def l(self) -> float:
        """Leg length l = a + b [m]."""
        return self.a + self.b

    @property
    def total_mass(self) -> float:
        """M = m_H + 2 m [kg] (Eq. 5)."""
        return self.mass_hip + 2.0 * self.mass_leg

    @property
    def dynamics_radius(self) -> float:
        """Radius of the rolling contact in the equations of motion (0 for the virtual-flat model)."""
        return self.radius if self.feet is Feet.SEMICIRCULAR else 0.0

    @property
    def impact_radius(self) -> float:
        """Radius used by the heel-strike model; Sec. V-B keeps the semicircular impact for virtual-flat."""
        return self.radius

    def replace(self, **changes: Any) -> WalkerParameters:
        data = asdict(self)
        data.update(changes)
        return WalkerParameters(**data)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (feet as its name); the inverse of :meth:`from_dict`."""
        data: dict[str, Any] = {f.name: getattr(self, f.name) for f in fields(self)}
        data["feet"] = self.feet.value
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> WalkerParameters:
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ParameterError(unknown[0], data[unknown[0]], f"one of the parameters {sorted(known)}")
        values = dict(data)
        if "feet" in values:
            feet = values["feet"]
            values["feet"] = feet if isinstance(feet, Feet) else Feet.parse(str(feet))
        return cls(**values)
