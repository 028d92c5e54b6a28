"""config/foxglove_layout.json: parses as the Foxglove app's layout export, every panel of the tree is
configured, and every topic and field it plots exists in the stack (the names in ros_contract, the
analysis node's publications, the bridge's ``<topic>/json`` twins of the JSON topics). The live
check (every layout topic advertised by a running bridge) is in test/integration/test_foxglove_stack.py.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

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
