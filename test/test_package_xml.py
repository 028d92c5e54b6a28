"""package.xml lists every pinned PyPI dependency under the rosdep key a ROS user resolves: a
rosdistro key (python3-numpy, ...) where rosdistro has one, else a *-pip key that
rosdep/compass_walker.yaml defines for exactly that PyPI package. (Resolved with rosdep 0.27 against
ros/rosdistro 8468e88 plus that file: README, "Installing as a ROS 2 package".)"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]

# PyPI name (lower case) -> the rosdistro key that installs it (apt on Ubuntu/Debian), or None when
# another dependency brings it (llvmlite: numba's own dependency, apt and pip alike).
ROSDISTRO_KEYS: dict[str, str | None] = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "pyyaml": "python3-yaml",
    "pillow": "python3-pil",
    "numba": "python3-numba",
    "llvmlite": None,
    "pytest": "python3-pytest",
    "websockets": "python3-websockets",
}
TOOLS = {
    "mypy",
    "ruff",
    "types-pyyaml",
    "colcon-core",
    "colcon-ros",
    "colcon-python-setup-py",
    "setuptools",
    "wheel",
}


def _requirements(name: str) -> list[str]:
    names = []
    for line in (REPO / name).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            names.append(re.split(r"[\[=<>!~ ]", line, maxsplit=1)[0].lower())
    return names


def _depends(tag: str) -> list[str]:
    root = ET.parse(REPO / "package.xml").getroot()
    return [e.text.strip() for e in root.iter(tag) if e.text]


def _pip_keys() -> dict[str, list[str]]:
    data = yaml.safe_load((REPO / "rosdep" / "compass_walker.yaml").read_text())
    return {key: rule["*"]["pip"]["packages"] for key, rule in data.items()}


def _key_for(pypi: str, pip_keys: dict[str, list[str]]) -> str | None:
    if pypi in ROSDISTRO_KEYS:
        return ROSDISTRO_KEYS[pypi]
    owners = [k for k, pkgs in pip_keys.items() if pypi in (p.lower() for p in pkgs)]
    assert len(owners) == 1, f"{pypi}: no rosdep key (add it to ROSDISTRO_KEYS or rosdep/compass_walker.yaml)"
    return owners[0]


def test_every_runtime_requirement_is_an_exec_depend() -> None:
    pip_keys = _pip_keys()
    exec_depends = set(_depends("exec_depend"))
    runtime = [n for n in _requirements("requirements.txt") if not n.startswith("ros-jazzy-")]
    assert {"mcap", "foxglove-sdk", "imageio-ffmpeg", "pillow", "numba", "dask", "distributed"} <= set(
        runtime
    )
    for name in runtime:
        key = _key_for(name, pip_keys)
        assert key is None or key in exec_depends, (
            f"{name}: package.xml lacks <exec_depend>{key}</exec_depend>"
        )


def test_every_test_requirement_is_a_test_depend() -> None:
    pip_keys = {**_pip_keys(), "python3-rosbags-pip": ["rosbags"]}  # rosdistro's own pip key
    test_depends = set(_depends("test_depend"))
    for name in _requirements("requirements-dev.txt"):
        if name in TOOLS:
            continue
        key = _key_for(name, pip_keys)
        assert key in test_depends, f"{name}: package.xml lacks <test_depend>{key}</test_depend>"


def test_every_pip_key_of_package_xml_is_defined_for_a_pinned_package() -> None:
    """A *-pip key that rosdistro lacks is defined in rosdep/compass_walker.yaml, for a pinned package."""
    pip_keys = _pip_keys()
    pinned = set(_requirements("requirements.txt"))
    used = [k for k in _depends("exec_depend") if k.endswith("-pip")]
    assert used and sorted(used) == sorted(pip_keys)  # no key left undefined, none defined unused
    for key in used:
        (package,) = pip_keys[key]
        assert package.lower() in pinned and key == f"python3-{package.lower()}-pip"
