"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``), without rclpy.

rosbag2 Jazzy (metadata version 9) writes each policy by name (``keep_last``, ``reliable``,
``transient_local``, ``automatic``); version 8 and older wrote the rmw enum integers. Both are
read. Durations are ``{sec, nsec}``; "infinite" is rmw's RMW_DURATION_INFINITE
(2**63 - 1 ns = 9223372036 s + 854775807 ns).

In the MCAP channel metadata the profiles are one YAML string; in metadata.yaml version 9 they
are a YAML sequence (version 8 and older: the same YAML string).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from walker_analysis.bag._yaml import dump_yaml, load_yaml
from walker_analysis.bag.errors import BagFormatError

DURATION_INFINITE_NS = (1 << 63) - 1
NS_PER_S = 1_000_000_000

# rmw enum values (rmw/types.h, Jazzy) by position; names as rmw_qos_*_policy_to_str() spells them.
HISTORY_NAMES = ("system_default", "keep_last", "keep_all", "unknown")
RELIABILITY_NAMES = ("system_default", "reliable", "best_effort", "unknown", "best_available")
DURABILITY_NAMES = ("system_default", "transient_local", "volatile", "unknown", "best_available")
LIVELINESS_NAMES = (
    "system_default",
    "automatic",
    "manual_by_node",
    "manual_by_topic",
    "unknown",
    "best_available",
)

_POLICIES: dict[str, tuple[str, ...]] = {
    "history": HISTORY_NAMES,
    "reliability": RELIABILITY_NAMES,
    "durability": DURABILITY_NAMES,
    "liveliness": LIVELINESS_NAMES,
}


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile. Policies by rmw name; durations in nanoseconds."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = "automatic"
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for field, names in _POLICIES.items():
            value = getattr(self, field)
            if value not in names:
                raise ValueError(f"QoS {field} {value!r} is not one of {', '.join(names)}")
        if self.depth < 0:
            raise ValueError(f"QoS depth must be >= 0, got {self.depth}")

    def to_dict(self) -> dict[str, Any]:
        """The version-9 mapping, keys in rosbag2's order."""
        return {
            "history": self.history,
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": _duration_to_dict(self.deadline_ns),
            "lifespan": _duration_to_dict(self.lifespan_ns),
            "liveliness": self.liveliness,
            "liveliness_lease_duration": _duration_to_dict(self.liveliness_lease_duration_ns),
            "avoid_ros_namespace_conventions": self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> QosProfile:
        """Parse a version-9 (names) or version-8 (integers) mapping. Raises ValueError."""
        try:
            return cls(
                history=_policy(data["history"], HISTORY_NAMES, "history"),
                depth=int(data["depth"]),
                reliability=_policy(data["reliability"], RELIABILITY_NAMES, "reliability"),
                durability=_policy(data["durability"], DURABILITY_NAMES, "durability"),
                deadline_ns=_duration_from_dict(data["deadline"]),
                lifespan_ns=_duration_from_dict(data["lifespan"]),
                liveliness=_policy(data["liveliness"], LIVELINESS_NAMES, "liveliness"),
                liveliness_lease_duration_ns=_duration_from_dict(data["liveliness_lease_duration"]),
                avoid_ros_namespace_conventions=bool(data["avoid_ros_namespace_conventions"]),
            )
        except KeyError as error:
            raise ValueError(f"QoS profile lacks {error.args[0]!r}") from None
        except (TypeError, AttributeError) as error:
            raise ValueError(f"malformed QoS profile: {error}") from None


def _duration_to_dict(ns: int) -> dict[str, int]:
    return {"sec": ns // NS_PER_S, "nsec": ns % NS_PER_S}


# Infinity as the RMWs reported it before RMW_DURATION_INFINITE existed (Foxy bags); rosbag2
# reads each of them as infinite.
_LEGACY_INFINITE = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), (9223372036, 854775807)}


def _duration_from_dict(data: Any) -> int:
    sec, nsec = int(data["sec"]), int(data["nsec"])
    if (sec, nsec) in _LEGACY_INFINITE or sec * NS_PER_S + nsec >= DURATION_INFINITE_NS:
        return DURATION_INFINITE_NS
    return sec * NS_PER_S + nsec


def _policy(value: Any, names: tuple[str, ...], field: str) -> str:
    if isinstance(value, bool):
        raise ValueError(f"QoS {field} {value!r} is not a policy")
    if isinstance(value, int):
        if 0 <= value < len(names):
            return names[value]
        raise ValueError(f"QoS {field} {value} is not an rmw enum value (0..{len(names) - 1})")
    text = str(value).lower()
    if text not in names:
        raise ValueError(f"QoS {field} {value!r} is not one of {', '.join(names)}")
    return text


def profiles_to_list(profiles: Sequence[QosProfile]) -> list[dict[str, Any]]:
    """The version-9 metadata.yaml value of ``offered_qos_profiles``."""
    return [profile.to_dict() for profile in profiles]


def dump_qos_profiles(profiles: Sequence[QosProfile]) -> str:
    """The YAML string rosbag2 stores in the MCAP channel metadata (``[]`` when empty)."""
    if not profiles:
        return "[]"
    return dump_yaml(profiles_to_list(profiles)).rstrip("\n")


def parse_qos_profiles(value: str | Sequence[Mapping[str, Any]] | None) -> list[QosProfile]:
    """Parse ``offered_qos_profiles`` from a YAML string or an already-parsed sequence.

    Raises BagFormatError when it is not a sequence of profiles.
    """
    if value is None:
        return []
    data: Any = value
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            data = load_yaml(value)
        except yaml.YAMLError as error:
            raise BagFormatError(f"offered_qos_profiles is not YAML: {error}") from None
    if data is None:
        return []
    if not isinstance(data, list):
        raise BagFormatError(f"offered_qos_profiles must be a sequence, got {type(data).__name__}")
    profiles: list[QosProfile] = []
    for index, item in enumerate(data):
        if not isinstance(item, dict):
            raise BagFormatError(f"offered_qos_profiles[{index}] is not a mapping")
        try:
            profiles.append(QosProfile.from_dict(item))
        except ValueError as error:
            raise BagFormatError(f"offered_qos_profiles[{index}]: {error}") from None
    return profiles
