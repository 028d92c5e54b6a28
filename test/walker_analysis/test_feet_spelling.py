"""One spelling of the virtual-flat foot model in every output: ``virtual_flat`` (issue 9).

Input accepts ``virtual-flat`` too (older scripts), output never shows it.
"""

from __future__ import annotations

import json

import pytest

from walker_analysis.cli import main
from walker_sim.errors import ParameterError
from walker_sim.parameters import Feet, WalkerParameters


def test_value_and_description_say_virtual_flat() -> None:
    assert Feet.VIRTUAL_FLAT.value == "virtual_flat"
    params = WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.5)
    assert params.to_dict()["feet"] == "virtual_flat"
    for spelling in ("virtual_flat", "virtual-flat", "VIRTUAL-FLAT"):
        assert WalkerParameters.from_dict({**params.to_dict(), "feet": spelling}) == params


def test_error_message_names_virtual_flat() -> None:
    with pytest.raises(ParameterError) as info:
        Feet.parse("round")
    assert "virtual_flat" in str(info.value) and "virtual-flat" not in str(info.value)


@pytest.mark.parametrize("spelling", ["virtual_flat", "virtual-flat"])
def test_cli_accepts_both_prints_one(spelling: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gait", "--feet", spelling, "--radius", "0.5", "--phi", "0.01"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("virtual_flat feet") and "virtual-flat" not in out


def test_cli_bad_feet_lists_virtual_flat(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["gait", "--feet", "round"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "virtual_flat" in err and "virtual-flat" not in err


def test_json_model_description_round_trip() -> None:
    text = json.dumps(WalkerParameters(feet=Feet.VIRTUAL_FLAT, radius=0.3).to_dict())
    assert '"virtual_flat"' in text and "virtual-flat" not in text
