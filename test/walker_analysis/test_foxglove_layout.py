"""config/foxglove_layout.json: parses as the Foxglove app's layout export, every panel of the tree is
configured, and every topic and field it plots exists in the stack (the names in ros_contract, the
analysis node's publications, the bridge's ``<topic>/json`` twins of the JSON topics). The live
check (every layout topic advertised by a running bridge) is in test/integration/test_foxglove_stack.py.

The app's export ("Layouts" -> "Export...", read back by "Import from file...") is the object
``{configById, globalVariables, userNodes, playbackConfig, layout}``: ``layout`` a tree of
``{first, second, direction, splitPercentage}`` whose leaves are panel ids ``<PanelType>!<id>``, and
``configById[id]`` that panel's config, its title as ``foxglovePanelTitle`` (the format of the
layouts in foxglove-sdk's own examples, e.g. python/foxglove-sdk-examples/so101-visualization). The
config keys and enumerated values are checked against foxglove-sdk's ``foxglove.layouts`` (the
pinned runtime dependency): its config classes are generated from the app's panel schemas, and
each of our configs must rebuild from them key for key.
"""

from __future__ import annotations

import dataclasses
import json
import re
import typing
from pathlib import Path
from typing import Any

import foxglove.layouts as fl
import pytest

from walker_analysis.foxglove_server import JSON_SUFFIX
from walker_analysis.steps import STEP_FIELDS
from walker_sim import ros_contract as rc

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "config" / "foxglove_layout.json"
NS = "/walker"
PANEL_TYPES = {"3D", "Plot", "DiagnosticSummary", "RawMessages"}
JSON_TOPICS = {f"{NS}/{t}" for t in (rc.TOPIC_HEEL_STRIKE, rc.TOPIC_STATUS, "analysis/steps", rc.TOPIC_MODEL)}


def layout_topics(layout: dict[str, Any]) -> dict[str, set[str]]:
    """topic -> the message paths (after the topic) the layout uses."""
    found: dict[str, set[str]] = {}

    def add(path: str) -> None:
        topic, _, field = path.partition(".")
        found.setdefault(topic, set()).add(field)

    for config in layout["configById"].values():
        for p in config.get("paths", []):
            add(p["value"])
        for key in ("topicToRender", "topicPath"):
            if key in config:
                add(config[key])
        for topic in config.get("topics", {}):
            add(topic)
    return found


def stack_topics() -> set[str]:
    analysis_src = (REPO / "walker_analysis" / "nodes" / "analysis_node.py").read_text()
    analysis = set(re.findall(r'create_publisher\(\w+, "(analysis/[a-z_]+)"', analysis_src))
    assert "analysis/markers" in analysis and "analysis/virtual_gravity" in analysis
    names = {getattr(rc, n) for n in dir(rc) if n.startswith("TOPIC_")} | analysis
    full = {n if n.startswith("/") else f"{NS}/{n}" for n in names}
    return full | {t + JSON_SUFFIX for t in JSON_TOPICS}


def panel_ids(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"} and node["direction"] in ("row", "column")
    return panel_ids(node["first"]) + panel_ids(node["second"])


def test_layout_parses_and_every_panel_is_configured() -> None:
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    ids = panel_ids(layout["layout"])
    assert sorted(ids) == sorted(layout["configById"]) and len(set(ids)) == len(ids)
    kinds = {i.split("!", 1)[0] for i in ids}
    assert kinds <= PANEL_TYPES and {"3D", "Plot", "DiagnosticSummary"} <= kinds


def test_layout_names_topics_and_fields_that_exist() -> None:
    used = layout_topics(json.loads(LAYOUT.read_text()))
    unknown = set(used) - stack_topics()
    assert not unknown, f"the layout names topics the stack does not publish: {sorted(unknown)}"
    assert {f"{NS}/analysis/markers", "/diagnostics", f"{NS}/joint_states"} <= set(used)
    # the fields: per-step speed (heel_strike JSON), specific resistance (analysis/steps records),
    # u_H = effort of the hip joint, f_g components (Vector3Stamped), the two joint angles
    assert used[f"{NS}/heel_strike/json"] == {"speed"}
    assert (
        used[f"{NS}/analysis/steps/json"] == {"specific_resistance"} and "specific_resistance" in STEP_FIELDS
    )
    hip = rc.JOINT_NAMES.index("hip")
    assert used[f"{NS}/joint_states"] == {f"effort[{hip}]", "position[0]", "position[1]"}
    assert used[f"{NS}/analysis/virtual_gravity"] == {"vector.x", "vector.z"}


def test_layout_is_installed() -> None:
    setup = (REPO / "setup.py").read_text()
    assert 'glob("config/*.json")' in setup  # share/compass_walker/config/foxglove_layout.json


# classic panel type -> the SDK's config class; keys the app writes beside the schema's (the panel
# title of the classic format, and the 3D panel's empty image mode, as in the SDK's example layouts)
PANEL_CONFIGS: dict[str, type] = {
    "3D": fl.ThreeDeeConfig,
    "Plot": fl.PlotConfig,
    "DiagnosticSummary": fl.DiagnosticsSummaryConfig,
    "RawMessages": fl.RawMessagesConfig,
}
APP_KEYS = {"3D": {"foxglovePanelTitle", "imageMode"}}
NESTED: dict[tuple[type, str], type] = {
    (fl.ThreeDeeConfig, "cameraState"): fl.ThreeDeeCameraState,
    (fl.ThreeDeeConfig, "publish"): fl.ThreeDeePublishSettings,
    (fl.ThreeDeeConfig, "scene"): fl.BaseRendererSceneSettings,
    (fl.PlotConfig, "paths"): fl.PlotSeries,
}
ENTRIES: dict[tuple[type, str], type] = {  # dicts of settings: layers by instanceId, topics by name
    (fl.ThreeDeeConfig, "layers"): fl.BaseRendererGridLayerSettings,
    (fl.ThreeDeeConfig, "topics"): fl.BaseRendererRosMarkerTopicSettings,
}


def _snake(key: str) -> str:
    return re.sub(r"(?<!^)([A-Z])", r"_\1", key).lower()


def _allowed(hint: Any) -> set[Any] | None:
    """The string values a field may take when its type is Literal strings (alone or in a union
    with non-string types, e.g. ``Literal["all", "none"] | dict[...] | None``); None otherwise."""
    members = typing.get_args(hint) if typing.get_origin(hint) is not typing.Literal else (hint,)
    literals = {v for m in members if typing.get_origin(m) is typing.Literal for v in typing.get_args(m)}
    return literals if literals and str not in members else None


def rebuild(
    cls: type, config: dict[str, Any], where: str, extra: frozenset[str] | set[str] = frozenset()
) -> Any:
    """The SDK object for ``config``; fails naming a key the app's schema lacks or a bad value."""
    fields = {f.name for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in config.items():
        if key in extra:
            continue
        name = _snake(key)
        assert name in fields, f"{where}: {key!r} is not a key of {cls.__name__} (the app's schema)"
        allowed = _allowed(hints[name])
        if allowed is not None and isinstance(value, str):
            assert value in allowed, f"{where}.{key} = {value!r}: expected one of {sorted(allowed)}"
        if (cls, key) in NESTED:
            sub = NESTED[cls, key]
            if isinstance(value, list):
                value = [rebuild(sub, v, f"{where}.{key}[{i}]") for i, v in enumerate(value)]
            else:
                value = rebuild(sub, value, f"{where}.{key}")
        elif (cls, key) in ENTRIES:
            value = {k: rebuild(ENTRIES[cls, key], v, f"{where}.{key}[{k!r}]") for k, v in value.items()}
        kwargs[name] = value
    return cls(**kwargs)


def test_every_panel_config_is_the_apps_schema() -> None:
    layout = json.loads(LAYOUT.read_text())
    for panel_id, config in layout["configById"].items():
        kind = panel_id.split("!", 1)[0]
        extra = APP_KEYS.get(kind, {"foxglovePanelTitle"})
        built = rebuild(PANEL_CONFIGS[kind], config, panel_id, extra)
        # and back: the SDK writes exactly our keys and values (nothing dropped or renamed)
        again = json.loads(built.to_json())
        assert again == {k: v for k, v in config.items() if k not in extra}, panel_id
        if kind == "Plot":
            assert config["foxglovePanelTitle"] and "title" not in config  # the app's title key


def test_panel_titles_and_the_markers_topic() -> None:
    layout = json.loads(LAYOUT.read_text())
    configs = layout["configById"]
    three_d = configs["3D!walker"]
    assert three_d["topics"] == {f"{NS}/analysis/markers": {"visible": True}}
    assert three_d["followTf"] == "world" and three_d["layers"]["grid"]["frameId"] == "world"
    assert configs["DiagnosticSummary!diagnostics"]["topicToRender"] == "/diagnostics"
    titles = [c.get("foxglovePanelTitle") for i, c in configs.items() if i.startswith("Plot!")]
    assert all(titles) and len(set(titles)) == len(titles)


@pytest.mark.parametrize(
    ("panel", "key", "value", "needle"),
    [
        ("Plot!speed", "title", "x", "'title' is not a key of PlotConfig"),
        ("Plot!speed", "xAxisVal", "time", "expected one of"),
        ("RawMessages!status", "expansion", "some", "expected one of"),
        ("3D!walker", "followMode", "follow", "expected one of"),
    ],
)
def test_the_schema_check_catches_a_wrong_key_or_value(panel: str, key: str, value: Any, needle: str) -> None:
    config = dict(json.loads(LAYOUT.read_text())["configById"][panel])
    config[key] = value
    kind = panel.split("!", 1)[0]
    with pytest.raises(AssertionError, match=re.escape(needle)):
        rebuild(PANEL_CONFIGS[kind], config, panel, APP_KEYS.get(kind, {"foxglovePanelTitle"}))
