"""walker_sim.payloads: JSON from the graph or a bag never raises, whatever anyone sends."""

from __future__ import annotations

import math

import pytest

from walker_analysis.disturbed import parse_disturbance
from walker_analysis.live_ground import parse_strike_ground
from walker_analysis.samples import params_from_description, parse_heel_strike, parse_reset
from walker_sim.payloads import finite_number, json_object, json_value

DEEP = "[" * 100_000  # deeper than the interpreter's stack: json.loads raises RecursionError
HUGE = "9" * 400  # a JSON integer too large for a float


def test_json_value_and_object() -> None:
    assert json_value('{"a": 1}') == {"a": 1} and json_object('{"a": 1}') == {"a": 1}
    assert json_value("[1, 2]") == [1, 2] and json_object("[1, 2]") is None
    for bad in (DEEP, "{", "", "\udcff"):
        assert json_value(bad) is None and json_object(bad) is None
    assert json_value(None) is None  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("value", "want"),
    [(1, 1.0), (2.5, 2.5), (True, None), ("1", None), (None, None), (math.nan, None), (math.inf, None),
     (10**400, None), ([1], None)],
)  # fmt: skip
def test_finite_number(value: object, want: float | None) -> None:
    assert finite_number(value) == want


@pytest.mark.parametrize(
    "parse",
    [parse_heel_strike, parse_reset, parse_disturbance, parse_strike_ground],
    ids=lambda f: f.__name__,
)
def test_event_parsers_refuse_deep_nesting_and_huge_numbers(parse: object) -> None:
    assert callable(parse)
    assert parse(DEEP) is None
    assert parse('{"event": "reset", "time": ' + HUGE + ', "x_offset": 0.1}') is None
    assert parse(HUGE) is None


def test_event_parsers_still_read_good_payloads() -> None:
    assert parse_heel_strike("1.5") == 1.5
    assert parse_heel_strike('{"t": 2.0}') == 2.0
    assert parse_reset('{"event": "reset", "time": 3.0}') == 3.0
    assert parse_reset('{"event": "reset", "time": NaN}') is None


def test_a_model_description_nested_too_deep_is_a_value_error() -> None:
    # params_from_description promises ValueError / TypeError; json raises RecursionError here
    with pytest.raises(ValueError, match="nests deeper"):
        params_from_description(DEEP)
    with pytest.raises(ValueError, match="not a JSON object"):
        params_from_description("[1, 2]")
