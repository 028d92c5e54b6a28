"""Model bounds, inapplicable gains and bringup/demo flags: refused up front, exit 2, one line."""

from __future__ import annotations

import argparse

import pytest

from walker_analysis import bringup
from walker_analysis.bringup_plan import check_node_flags
from walker_analysis.cli import main as walker_main
from walker_analysis.gait_cli import _gait_text
from walker_analysis.recorder_params import validate_parameter as recorder_rule
from walker_sim.errors import ParameterError
from walker_sim.model import WalkerModel
from walker_sim.parameters import WalkerParameters
from walker_sim.sim_config import ConfigError, check_dynamic, check_rate, check_startup_timeout


def _usage(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        code = walker_main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    return err[-1]


@pytest.mark.parametrize("command", [["gait"], ["simulate", "--steps", "2"], ["robustness"]])
@pytest.mark.parametrize(
    ("flag", "value", "expected"),
    [
        ("--mass-leg", "1e-20", "[0.001, 10000] kg"),
        ("--mass-leg", "1e-300", "[0.001, 10000] kg"),
        ("--mass-hip", "1e-20", "[0.001, 10000] kg"),
        ("--torque-limit", "1e10", "(0, 1e+06] N m"),
    ],
)
def test_model_bounds_through_the_cli(
    command: list[str], flag: str, value: str, expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    line = _usage([*command, flag, value], capsys)
    assert flag in line and expected in line


@pytest.mark.parametrize("value", [1e-20, 1e-300])
def test_masses_bounded_in_the_record(value: float) -> None:
    for name in ("mass_leg", "mass_hip"):
        with pytest.raises(ParameterError, match=r"expected \[0\.001, 10000\] kg"):
            WalkerParameters.from_dict({name: value})
    WalkerParameters(mass_leg=1e-3, mass_hip=1e-3)  # the bound itself is a model


def test_simulator_parameter_validation() -> None:
    with pytest.raises(
        ConfigError, match=r"torque_limit=10000000000.0 is invalid: expected \(0, 1e\+06\] N m"
    ):
        check_dynamic("torque_limit", 1e10)
    check_dynamic("torque_limit", 1e6)
    with pytest.raises(ConfigError, match=r"rate=1e-300 is invalid: expected \[1, 10000\] Hz"):
        check_rate(1e-300)
    with pytest.raises(ConfigError, match=r"startup_timeout=-1.0 is invalid"):
        check_startup_timeout(-1.0)


def test_inapplicable_gain_refused(capsys: pytest.CaptureFixture[str]) -> None:
    line = _usage(["gait", "--controller", "passive", "--phi", "0.49"], capsys)
    assert "--phi does not apply to --controller passive" in line
    line = _usage(["simulate", "--steps", "2", "--mu", "3"], capsys)
    assert "--mu does not apply to --controller uvpdw" in line and "ctr" in line


def test_no_gait_prefix_not_doubled() -> None:
    model = WalkerModel(WalkerParameters())
    summary = {"converged": False, "reason": "no gait: every trial walk failed"}
    text = _gait_text(model, {"controller": "uvpdw"}, summary)
    assert "no gait: no gait" not in text
    assert text.endswith("no gait: every trial walk failed")


def _bringup_args(argv: list[str]) -> argparse.Namespace:
    return bringup.build_parser().parse_args(argv)


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--namespace", ""], "--namespace '' is invalid"),
        (["--namespace", "bad name"], "--namespace 'bad name' is invalid"),
        (["--duration", "1e308", "--record", "bx"], "--duration=1e+308 is invalid: expected [0, 1e+09]"),
        (["--rate", "1e-300"], "--rate=1e-300 is invalid: expected [1, 10000] Hz"),
        (["--startup-timeout", "-1"], "--startup-timeout=-1.0 is invalid: expected [0, 3600] s"),
        (["--record", ""], "--record '': output must be the path"),
    ],
)
def test_bringup_checks_node_flags_before_starting(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(bringup.UsageError) as exc:
        check_node_flags(_bringup_args(argv))
    assert expected in str(exc.value)
    assert bringup.main(argv) == 2  # nothing started: make_plan refuses before run_plan
    assert expected in capsys.readouterr().err


def test_bringup_uses_the_recorders_rule() -> None:
    assert recorder_rule("output", "") is not None


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["demo", "--record", ""], "--record ''"),
        (["demo", "--duration", "1e308", "--record", "bx"], "--duration=1e+308 is invalid"),
    ],
)
def test_demo_checks_before_running(
    argv: list[str], expected: str, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import walker_analysis.demo as demo

    def no_gaits(*_: object) -> None:
        raise AssertionError("the offline part ran before the flags were checked")

    monkeypatch.setattr(demo, "offline_gaits", no_gaits)
    assert expected in _usage(argv, capsys)


@pytest.mark.parametrize("name", ["flush_period", "discovery_period"])
def test_recorder_refuses_nan_periods(name: str) -> None:
    reason = recorder_rule(name, float("nan"))
    assert reason is not None and "finite" in reason


NAMESPACES = ["/walker", "", "walker", "/a//b", "/a/", "/", "/9a", "/a/9b", "/a b", "/a-b", "/ä", "/~"]
NAMESPACES += ["/a_1/b_2", "/_a", "/" + "a" * 244, "/" + "a" * 245, "/x/" + "b" * 300, "/a\n", "/\n"]


@pytest.mark.parametrize("ns", NAMESPACES, ids=lambda n: repr(n[:12]) + f"[{len(n)}]")
def test_the_namespace_rule_is_rclpys(ns: str) -> None:
    # bringup_plan is pure (no rclpy): its written-out rule must accept exactly what rmw accepts
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    from walker_analysis.param_rules import namespace_problem

    try:
        validate_namespace(ns)
        valid = True
    except InvalidNamespaceException:
        valid = False
    assert (namespace_problem(ns) is None) == valid, (ns[:20], len(ns), namespace_problem(ns))
