"""WalkerParameters: Table I defaults, every bound, the error messages, the dict round trip.

The parameter record is the single source of truth for the model (the simulator publishes it,
everyone else rebuilds it), so a bad value must be refused at construction with a message that
names the parameter and its valid range: the CLI and the ROS parameter callbacks print it as is.
No tolerances here: every comparison is exact.
"""

from __future__ import annotations

import json
import math

import pytest

from walker_sim.errors import ParameterError
from walker_sim.parameters import SPECS, Feet, WalkerParameters


def _raises(name: str, range_text: str, **kw: object) -> ParameterError:
    """Construct with ``kw`` and check the error names ``name`` and contains ``range_text``."""
    with pytest.raises(ParameterError) as info:
        WalkerParameters(**kw)  # type: ignore[arg-type]
    err = info.value
    assert err.name == name
    msg = str(err)
    assert msg.startswith(f"{name}="), msg
    assert range_text in msg, msg
    return err


def test_defaults_are_table_one_with_semicircular_feet() -> None:
    # Table I: m_H = 10 kg, m = 5 kg, a = b = 0.5 m, l = 1 m; g = 9.81; Fig. 8: R = 0.5 m.
    p = WalkerParameters()
    assert (p.mass_hip, p.mass_leg, p.a, p.b, p.gravity) == (10.0, 5.0, 0.5, 0.5, 9.81)
    assert p.l == 1.0
    assert p.total_mass == 20.0  # M = m_H + 2 m
    assert p.feet is Feet.SEMICIRCULAR
    assert p.radius == 0.5
    assert p.slope == 0.0
    for name, spec in SPECS.items():
        assert getattr(p, name) == spec.default, name


def test_dynamics_and_impact_radius() -> None:
    # Sec. V-B: the virtual-flat model has flat-feet dynamics (R = 0 in Eq. 1) but keeps the
    # semicircular feet's heel strike (radius R).
    vf = WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5)
    assert vf.dynamics_radius == 0.0
    assert vf.impact_radius == 0.5
    sc = WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.5)
    assert sc.dynamics_radius == sc.impact_radius == 0.5
    flat = WalkerParameters(feet=Feet.FLAT, radius=0.0)
    assert flat.dynamics_radius == flat.impact_radius == 0.0


@pytest.mark.parametrize("name", ["a", "b", "gravity"])
@pytest.mark.parametrize("value", [-1.0, 0.0, -1e-12])
def test_positive_quantities_reject_zero_and_negative(name: str, value: float) -> None:
    # Lengths and g must be > 0: the open lower bound is printed as "(0, ...".
    _raises(name, "(0, ", **{name: value})


@pytest.mark.parametrize("name", ["mass_hip", "mass_leg"])
@pytest.mark.parametrize("value", [-1.0, 0.0, -1e-12, 1e-20, 1e-300, 0.000999])
def test_masses_reject_values_below_one_gram(name: str, value: float) -> None:
    # A near-massless leg or hip makes the mass matrix ill-conditioned (the integrator's step
    # underflowed at 1e-20 kg, 1e-300 kg divided by zero): the closed bound is "[0.001, ...".
    _raises(name, "[0.001, 10000] kg", **{name: value})


@pytest.mark.parametrize("name", ["mass_hip", "mass_leg", "a", "b", "gravity", "radius", "slope"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, False, "1.0", None])
def test_non_finite_and_non_numbers_rejected(name: str, value: object) -> None:
    # NaN/inf would poison the integrator silently; bool is an int in Python but never a length.
    kw: dict[str, object] = {name: value}
    if name == "radius":
        kw["feet"] = Feet.SEMICIRCULAR
    err = _raises(name, "a finite number in", **kw)
    assert SPECS[name].range_text() in str(err)


@pytest.mark.parametrize(
    ("name", "value", "range_text"),
    [
        ("mass_hip", 1e4 * (1 + 1e-12), "[0.001, 10000] kg"),
        ("mass_leg", 2e4, "[0.001, 10000] kg"),
        ("gravity", 100.5, "(0, 100] m/s^2"),
        ("slope", 0.5 + 1e-12, "[-0.5, 0.5] rad"),
        ("slope", -0.5 - 1e-12, "[-0.5, 0.5] rad"),
        ("slope", 1.0, "[-0.5, 0.5] rad"),
        ("radius", -1e-9, "[0, 100] m"),
    ],
)
def test_out_of_range_names_parameter_and_range(name: str, value: float, range_text: str) -> None:
    _raises(name, range_text, **{name: value})


def test_bounds_are_inclusive_where_documented() -> None:
    # The slope range is closed, R = 0 (point feet) is valid, the upper mass bound is closed.
    WalkerParameters(slope=0.5)
    WalkerParameters(slope=-0.5)
    WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0)
    WalkerParameters(mass_hip=1e4)


@pytest.mark.parametrize("feet", [Feet.SEMICIRCULAR, Feet.VIRTUAL_FLAT])
def test_radius_must_be_below_leg_length(feet: Feet) -> None:
    # The hip would sit on (or below) the foot's arc centre for R >= l = a + b.
    _raises("radius", "0 <= radius < l = a + b = 1 m", feet=feet, radius=1.0)
    _raises("radius", "0 <= radius < l = a + b = 1 m", feet=feet, radius=1.5)
    # l follows a and b: with a = b = 1, R = 1.5 < l = 2 is fine, R = 2 is not.
    WalkerParameters(feet=feet, radius=1.5, a=1.0, b=1.0)
    _raises("radius", "l = a + b = 2 m", feet=feet, radius=2.0, a=1.0, b=1.0)
    WalkerParameters(feet=feet, radius=1.0 - 1e-9)


def test_flat_feet_need_zero_radius() -> None:
    _raises("radius", "0 for flat feet", feet=Feet.FLAT, radius=0.2)
    _raises("radius", "0 for flat feet", feet=Feet.FLAT, radius=1e-12)
    assert WalkerParameters(feet=Feet.FLAT, radius=0.0).radius == 0.0


def test_feet_must_be_a_feet_member() -> None:
    _raises("feet", "one of flat, semicircular, virtual_flat", feet="flat")


def test_feet_parse() -> None:
    assert Feet.parse("virtual_flat") is Feet.VIRTUAL_FLAT  # ROS parameter style
    assert Feet.parse(" Virtual-Flat ") is Feet.VIRTUAL_FLAT
    assert Feet.parse("flat") is Feet.FLAT
    assert Feet.parse("semicircular") is Feet.SEMICIRCULAR
    with pytest.raises(ParameterError) as info:
        Feet.parse("round")
    assert info.value.name == "feet"
    assert "one of flat, semicircular, virtual_flat" in str(info.value)
    assert Feet.FLAT.has_ankle_actuator
    assert not Feet.SEMICIRCULAR.has_ankle_actuator
    assert not Feet.VIRTUAL_FLAT.has_ankle_actuator


@pytest.mark.parametrize(
    "params",
    [
        WalkerParameters(),
        WalkerParameters(feet=Feet.FLAT, radius=0.0, slope=0.0525),
        WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.3, slope=-0.1, mass_hip=7.5, a=0.4, b=0.6),
        WalkerParameters(feet=Feet.SEMICIRCULAR, radius=0.0, gravity=1.62, mass_leg=0.1),
    ],
)
def test_dict_round_trip_through_json(params: WalkerParameters) -> None:
    data = params.to_dict()
    assert data["feet"] == params.feet.value  # JSON-ready: feet as its name
    wire = json.loads(json.dumps(data))
    assert wire == data
    back = WalkerParameters.from_dict(wire)
    assert back == params
    assert WalkerParameters.from_dict(data) == params
    # from_dict also takes a Feet member and the ROS spelling.
    assert WalkerParameters.from_dict({**data, "feet": params.feet}) == params
    assert WalkerParameters.from_dict({**data, "feet": params.feet.value.replace("-", "_")}) == params


def test_from_dict_partial_uses_defaults() -> None:
    assert WalkerParameters.from_dict({}) == WalkerParameters()
    assert WalkerParameters.from_dict({"radius": 0.3}) == WalkerParameters(radius=0.3)


def test_from_dict_rejects_unknown_keys() -> None:
    with pytest.raises(ParameterError) as info:
        WalkerParameters.from_dict({**WalkerParameters().to_dict(), "mass_knee": 1.0})
    assert info.value.name == "mass_knee"
    assert "one of the parameters" in str(info.value)
    assert "mass_hip" in str(info.value)  # the message lists the valid names


def test_from_dict_validates_values() -> None:
    with pytest.raises(ParameterError) as info:
        WalkerParameters.from_dict({"feet": "flat", "radius": 0.5})
    assert info.value.name == "radius"
    with pytest.raises(ParameterError) as info:
        WalkerParameters.from_dict({"feet": "wheel"})
    assert info.value.name == "feet"
    with pytest.raises(ParameterError) as info:
        WalkerParameters.from_dict({"mass_leg": -5.0})
    assert info.value.name == "mass_leg"


def test_replace_validates() -> None:
    p = WalkerParameters()
    assert p.replace(radius=0.2).radius == 0.2
    assert p.replace(radius=0.2).mass_hip == p.mass_hip
    with pytest.raises(ParameterError):
        p.replace(radius=1.0)
    with pytest.raises(ParameterError):
        p.replace(feet=Feet.FLAT)  # R = 0.5 stays: flat feet need R = 0


def test_parameter_error_is_a_value_error() -> None:
    # CLI code catches ValueError to print one line and exit 2.
    with pytest.raises(ValueError, match="mass_hip"):
        WalkerParameters(mass_hip=-1.0)
