"""walker_analysis.executables.ros_value: parameter values as `-p NAME:=VALUE` must write them
(rcl parses the value as YAML, so the type must survive the round trip)."""

from __future__ import annotations

import yaml

from walker_analysis.executables import ros_value


def test_values_keep_their_ros_parameter_type_through_yaml() -> None:
    cases = [True, False, 3, 0.1, 1.0, -2.5e-7, "uvpdw", ["a", "b"], [0.5, 1.0], (1, 2)]
    for v in cases:
        text = ros_value(v)
        parsed = yaml.safe_load(text)
        expected = list(v) if isinstance(v, tuple) else v
        assert parsed == expected and type(parsed) is type(expected), (v, text, parsed)
    assert ros_value(1.0) == "1.0"  # a double, not the integer 1
    assert ros_value(["a", "b"]) == "[a, b]"
