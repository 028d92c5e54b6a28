"""YAML in the layout yaml-cpp (and so rosbag2) writes: indented block sequences, ``""``, ``~``."""

from __future__ import annotations

from typing import Any

import yaml


class _RosbagDumper(yaml.SafeDumper):
    """SafeDumper that indents sequences inside mappings, as yaml-cpp does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _represent_str(dumper: yaml.SafeDumper, value: str) -> yaml.Node:
    if value == "":
        return dumper.represent_scalar("tag:yaml.org,2002:str", value, style='"')
    return dumper.represent_str(value)


def _represent_none(dumper: yaml.SafeDumper, _value: None) -> yaml.Node:
    return dumper.represent_scalar("tag:yaml.org,2002:null", "~")


_RosbagDumper.add_representer(str, _represent_str)
_RosbagDumper.add_representer(type(None), _represent_none)


def dump_yaml(document: Any) -> str:
    """``document`` as block YAML, keys in insertion order, ending with a newline."""
    return yaml.dump(document, Dumper=_RosbagDumper, sort_keys=False, default_flow_style=False, width=1 << 16)


def load_yaml(text: str) -> Any:
    """Parse YAML safely; raises ``yaml.YAMLError`` on malformed text."""
    return yaml.safe_load(text)
