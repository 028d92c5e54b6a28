"""ROS 2 message definitions (.msg) for MCAP ``ros2msg`` schemas.

rosbag2's MCAP storage stores, per type, the type's own ``.msg`` text followed by the text of
every type it depends on (recursively, each once, dependencies of a type in sorted order, depth
first), each introduced by a line of 80 ``=`` and a line ``MSG: pkg/Type``. This module builds
the same text from the ``.msg`` files installed under ``<prefix>/share/<pkg>/msg/``, searching
the ``$AMENT_PREFIX_PATH`` entries and then ``sys.prefix`` (the ROS wheels install their
interfaces into the venv's ``share/`` and do not set AMENT_PREFIX_PATH).

Two deliberate extensions over rosbag2: a bare ``Header`` field type means ``std_msgs/Header``
(the ROS 1 shorthand some .msg files still use), and ``wstring`` is a primitive.
"""

from __future__ import annotations

import json
import os
import re
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from walker_analysis.bag.errors import MessageDefinitionError

SCHEMA_ENCODING = "ros2msg"
DELIMITER_LINE = "=" * 80
MAX_DEPTH = 50

# A type name: "pkg/Type" or "pkg/msg/Type" (rosbag2's PACKAGE_TYPENAME_REGEX).
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
# The type of a field or constant at the start of a line (rosbag2's MSG_FIELD_TYPE_REGEX):
# "pkg/Type[] name", "float64[3] x", "Type[<=5] y". Comment lines start with '#' and never match;
# bounded strings ("string<=5 s") do not match either, which is fine: strings are primitive.
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")

PRIMITIVE_TYPES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
HEADER_SHORTHAND = "Header"
HEADER_TYPE = "std_msgs/Header"


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``"sensor_msgs/msg/JointState"`` -> ``("sensor_msgs", "msg", "JointState")``.

    ``"pkg/Type"`` gets the namespace ``msg``. Raises MessageDefinitionError for anything else.
    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise MessageDefinitionError(
            f"{type_name!r} is not a ROS message type name (expected 'pkg/msg/Type' or 'pkg/Type')",
            type_name,
        )
    namespace = (match.group(2) or "msg/").rstrip("/")
    return match.group(1), namespace, match.group(3)


def normalize_type_name(type_name: str) -> str:
    """``"pkg/Type"`` or ``"pkg/msg/Type"`` -> ``"pkg/msg/Type"``."""
    package, namespace, name = split_type_name(type_name)
    return f"{package}/{namespace}/{name}"


def default_search_prefixes() -> list[Path]:
    """The install prefixes searched for ``share/<pkg>/msg/*.msg``, in order, without duplicates."""
    prefixes: list[Path] = []
    for entry in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if entry:
            prefixes.append(Path(entry))
    prefixes.append(Path(sys.prefix))
    seen: set[Path] = set()
    unique: list[Path] = []
    for prefix in prefixes:
        if prefix not in seen:
            seen.add(prefix)
            unique.append(prefix)
    return unique


def parse_dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types a .msg text refers to, as written (``pkg/Type``), sorted.

    A type without a package belongs to ``package``; a bare ``Header`` is ``std_msgs/Header``.
    """
    dependencies: set[str] = set()
    for match in _FIELD_TYPE.finditer(text):
        field_type = match.group(1)
        if field_type in PRIMITIVE_TYPES:
            continue
        if "/" in field_type:
            dependencies.add(field_type)
        elif field_type == HEADER_SHORTHAND:
            dependencies.add(HEADER_TYPE)
        else:
            dependencies.add(f"{package}/{field_type}")
    return sorted(dependencies)


class MessageDefinitions:
    """Finds .msg files and builds full ``ros2msg`` schema texts, caching what it read."""

    def __init__(self, prefixes: Sequence[Path | str] | None = None) -> None:
        self.prefixes: list[Path] = (
            [Path(p) for p in prefixes] if prefixes is not None else default_search_prefixes()
        )
        self._texts: dict[str, str] = {}
        self._full: dict[str, str] = {}

    def find_file(self, type_name: str, suffix: str = ".msg") -> Path:
        """The installed file of ``type_name`` (``.msg`` by default, ``.json`` for type hashes)."""
        package, namespace, name = split_type_name(type_name)
        for prefix in self.prefixes:
            candidate = prefix / "share" / package / namespace / f"{name}{suffix}"
            if candidate.is_file():
                return candidate
        searched = ", ".join(str(p / "share" / package / namespace) for p in self.prefixes)
        raise MessageDefinitionError(
            f"no {suffix} file for {type_name} (searched {searched}; is the package installed and "
            "AMENT_PREFIX_PATH set?)",
            type_name,
        )

    def msg_text(self, type_name: str) -> str:
        """The verbatim text of the .msg file of ``type_name``."""
        cached = self._texts.get(type_name)
        if cached is not None:
            return cached
        path = self.find_file(type_name)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as error:
            raise MessageDefinitionError(
                f"{path}: cannot read message definition: {error}", type_name, path
            ) from None
        self._texts[type_name] = text
        return text

    def full_text(self, type_name: str) -> str:
        """The ``ros2msg`` schema of ``type_name``: its .msg text, then each dependency once.

        Raises MessageDefinitionError when the type or one of its dependencies is not installed.
        """
        cached = self._full.get(type_name)
        if cached is not None:
            return cached
        seen: set[str] = set()

        def append_recursive(name: str, depth: int) -> str:
            if depth <= 0:
                raise MessageDefinitionError(
                    f"reached the maximum recursion depth ({MAX_DEPTH}) resolving {type_name}", type_name
                )
            text = self.msg_text(name)
            package = split_type_name(name)[0]
            parts = [text]
            for dependency in parse_dependencies(text, package):
                if dependency in seen:
                    continue
                seen.add(dependency)
                parts.append(f"\n{DELIMITER_LINE}\nMSG: {dependency}\n")
                parts.append(append_recursive(dependency, depth - 1))
            return "".join(parts)

        full = append_recursive(type_name, MAX_DEPTH)
        self._full[type_name] = full
        return full

    def type_hash(self, type_name: str) -> str:
        """The RIHS01 type description hash of ``type_name`` from its installed ``.json``, or ''."""
        normalized = normalize_type_name(type_name)
        try:
            path = self.find_file(type_name, ".json")
            document = json.loads(path.read_text(encoding="utf-8"))
        except (MessageDefinitionError, OSError, ValueError):
            return ""
        hashes = document.get("type_hashes", []) if isinstance(document, dict) else []
        for entry in hashes:
            if isinstance(entry, dict) and entry.get("type_name") == normalized:
                value = entry.get("hash_string", "")
                return value if isinstance(value, str) else ""
        return ""


def full_definition(type_name: str, prefixes: Iterable[Path | str] | None = None) -> str:
    """Shortcut for ``MessageDefinitions(prefixes).full_text(type_name)``."""
    return MessageDefinitions(list(prefixes) if prefixes is not None else None).full_text(type_name)
