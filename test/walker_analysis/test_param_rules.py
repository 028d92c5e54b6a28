"""walker_analysis.param_rules: the number and topics rules the recorder, player and foxglove_bridge
validators share (one copy, tested here and through each node's validator)."""

from __future__ import annotations

import math
from typing import Any

import pytest

from walker_analysis.nodes.foxglove_bridge_node import validate_parameter as bridge_rule
from walker_analysis.nodes.player_node import validate_parameter as player_rule
from walker_analysis.param_rules import number, topic_problem, topics_error
from walker_analysis.recorder_params import validate_parameter as recorder_rule


@pytest.mark.parametrize(("value", "expected"), [(0, 0.0), (3, 3.0), (-2, -2.0), (1.5, 1.5), (-0.0, 0.0)])
def test_ints_and_floats_are_numbers(value: Any, expected: float) -> None:
    got = number(value)
    assert got == expected and type(got) is float


@pytest.mark.parametrize("value", [True, False, "1.0", "", None, [1.0], b"1", 1j, 10**400])
def test_bools_strings_and_the_rest_are_not(value: Any) -> None:
    # True is an int to Python; 10**400 has no float (OverflowError, not a crash)
    assert number(value) is None


def test_nan_and_inf_are_left_to_the_callers_bound() -> None:
    assert math.isnan(number(math.nan) or 0.0)
    assert number(math.inf) == math.inf and number(-math.inf) == -math.inf


TOPICS_OK: list[Any] = [
    None,
    [],
    (),
    ["/joint_states"],
    ["joint_states"],
    ["/walker/joint_states", "/clock"],
    ("/a",),
]
TOPICS_BAD: list[Any] = [
    [""],
    ["/"],
    ["//"],
    ["/joint_states", ""],
    [1],
    ["/a", None],
    "/joint_states",
    {"/joint_states": 1},
    42,
    ["/a b"],  # names rmw refuses could never be matched: recording nothing, silently
    ["joint states"],
    ["/walker/9x"],
    ["/a\n"],
    ["/walker/"],
    ["~/x"],
    ["/" + "a" * 247],
]


@pytest.mark.parametrize("value", TOPICS_OK)
def test_topics_accepted(value: Any) -> None:
    assert topics_error(value) is None


@pytest.mark.parametrize("value", TOPICS_BAD)
def test_topics_refused(value: Any) -> None:
    reason = "topics must be a list of topic names, e.g. -p topics:="
    assert (topics_error(value) or "").startswith(reason + "\"['/joint_states']\"")
    assert (topics_error(value, "/walker/x") or "").startswith(reason + "\"['/walker/x']\"")


def test_a_refused_name_is_named_with_its_reason() -> None:
    assert topics_error(["/clock", "/a b"]) == (
        "topics must be a list of topic names, e.g. -p topics:=\"['/joint_states']\": '/a b': a topic "
        "name must not contain characters other than letters, digits, '_' and '/'"
    )
    assert (topics_error(["/walker/9x"]) or "").endswith("'/walker/9x': no token may start with a digit")
    for name in ("~/joint_states", "/{node}/x", "/a~"):  # what a ROS user may expect to be expanded
        assert (topics_error([name]) or "").endswith(
            f"{name!r}: '~' and '{{...}}' substitutions are not expanded in a topic list: "
            "give the full name, e.g. '/walker/joint_states'"
        )


TOPIC_NAMES = ["/a", "a", "/walker/joint_states", "/_a", "/a__b", "/a/b_/c", "/", "", "//a", "/a/"]
TOPIC_NAMES += ["/a b", "/1a", "/a/1b", "/a~", "~/a", "/{x}", "/ä", "/a\n", "/a-b", "a/b"]
TOPIC_NAMES += ["/" + "a" * 246, "/" + "a" * 247, "a" * 246, "a" * 247]


@pytest.mark.parametrize("name", TOPIC_NAMES, ids=lambda n: repr(n[:12]) + f"[{len(n)}]")
def test_the_topic_rule_is_rclpys(name: str) -> None:
    # param_rules is pure (no rclpy): its written-out rule must accept exactly what rmw accepts of
    # the name resolved from the root
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    full = name if name.startswith("/") else "/" + name
    try:
        validate_full_topic_name(full)
        valid = True
    except InvalidTopicNameException:
        valid = False
    assert (topic_problem(name) is None) == valid, (name[:20], len(name), topic_problem(name))


@pytest.mark.parametrize(
    "rule", [recorder_rule, player_rule, bridge_rule], ids=["recorder", "player", "bridge"]
)
def test_every_node_applies_the_one_topics_rule(rule: Any) -> None:
    for value in TOPICS_OK:
        assert rule("topics", value) is None, value
    for value in TOPICS_BAD:
        reason = rule("topics", value)
        assert reason is not None and reason.startswith("topics must be a list of topic names"), value


def test_the_nodes_number_rules_refuse_bools_and_nan() -> None:
    assert player_rule("rate", True) == "rate must be a number"
    assert player_rule("rate", "1.0") == "rate must be a number"
    assert player_rule("rate", 2) is None
    assert player_rule("wait_for_subscribers", math.nan) == "wait_for_subscribers must be >= 0"
    finite = "flush_period=True: flush_period must be a finite number of seconds"
    assert recorder_rule("flush_period", True) == finite
    assert recorder_rule("flush_period", math.inf) is not None
    assert recorder_rule("flush_period", 1) is None
    assert recorder_rule("max_bag_duration", False) is not None
    assert bridge_rule("discovery_period", True) is not None
    assert bridge_rule("discovery_period", 1) is None
