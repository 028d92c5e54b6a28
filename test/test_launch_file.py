"""launch/walker.launch.py without ROS's launch (not installable here): the launch and launch_ros
classes it uses are replaced by recorders, the file's node list is checked against the package
(executables in setup.py, the container's own argument parser, names, parameters), and the
composed lockstep plan is run the way launch_ros would start it.

ROS_DOMAIN_ID 176.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from walker_analysis import executables
from walker_control.nodes.container import parse_args

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / "launch" / "walker.launch.py"


class _Node:
    def __init__(self, **kwargs: Any) -> None:
        self.kwargs = kwargs

    def argv(self) -> list[str]:
        """The command line launch_ros builds: arguments, then --ros-args with the node name (if
        given), the namespace, each params file and each dict as -p (launch_ros writes dicts to a
        temporary file of the same effect)."""
        k = self.kwargs
        ros = ["--ros-args"]
        if k.get("name"):
            ros += ["-r", f"__node:={k['name']}"]
        ros += ["-r", f"__ns:={k['namespace']}"]
        for p in k.get("parameters", []):
            if isinstance(p, str):
                ros += ["--params-file", p]
            else:
                for key, value in p.items():
                    ros += ["-p", f"{key}:={executables.ros_value(value)}"]
        return executables.command(k["executable"], [*k.get("arguments", []), *ros])


class _Config:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict[str, str]) -> str:
        return context[self.name]


@pytest.fixture(scope="module")
def launch_file() -> Iterator[Any]:
    fakes = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
    }
    fakes["launch"].LaunchDescription = list  # type: ignore[attr-defined]
    fakes["launch.actions"].DeclareLaunchArgument = lambda name, default_value: (name, default_value)  # type: ignore[attr-defined]
    fakes["launch.actions"].OpaqueFunction = lambda function: function  # type: ignore[attr-defined]
    fakes["launch.substitutions"].LaunchConfiguration = _Config  # type: ignore[attr-defined]
    fakes["launch_ros.actions"].Node = _Node  # type: ignore[attr-defined]
    saved = {name: sys.modules.get(name) for name in fakes}
    sys.modules.update(fakes)
    try:
        spec = importlib.util.spec_from_file_location("walker_launch", LAUNCH_FILE)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old


def _nodes(launch_file: Any, **overrides: str) -> list[_Node]:
    description = launch_file.generate_launch_description()
    defaults: dict[str, str] = dict(a for a in description if isinstance(a, tuple))
    unknown = set(overrides) - set(defaults)
    assert not unknown, f"not launch arguments: {unknown}"
    function = next(a for a in description if callable(a))
    return list(function({**defaults, **overrides}))


def _inside(node: _Node) -> list[tuple[str, str]]:
    """(executable, node name) of each --node of a container."""
    entries, ros = parse_args([*node.kwargs["arguments"], "--ros-args", "-r", "__ns:=/walker"])
    assert ros == ["--ros-args", "-r", "__ns:=/walker"]
    out = []
    for e in entries:
        words = e.ros_args
        out.append((e.exe, words[words.index("-r") + 1].removeprefix("__node:=")))
    return out


def test_lockstep_composes_the_simulator_and_controllers_by_default(launch_file: Any) -> None:
    nodes = _nodes(launch_file, swap_phi="0.02", record="/tmp/bag")
    exes = [n.kwargs["executable"] for n in nodes]
    assert sorted(exes) == ["analysis", "container", "recorder"]
    container = nodes[exes.index("container")]
    assert "name" not in container.kwargs  # a name would rename every node in the process
    assert _inside(container) == [
        ("simulator", "simulator"),
        ("uvpdw_controller", "uvpdw_controller"),
        ("uvpdw_controller", "uvpdw_controller_b"),
    ]
    words = " ".join(container.kwargs["arguments"])
    assert "phi:=0.02" in words and "controllers:=[uvpdw_controller, uvpdw_controller_b]" in words
    assert "wait_for_nodes:=[uvpdw_controller, uvpdw_controller_b, analysis, recorder]" in words
    assert "wait_for_recorders:=[recorder]" in words  # tick 0 waits for it on the commands too


@pytest.mark.parametrize("overrides", [{"mode": "realtime"}, {"compose": "false"}])
def test_separate_processes_when_realtime_or_asked(launch_file: Any, overrides: dict[str, str]) -> None:
    nodes = _nodes(launch_file, **overrides)
    named = {n.kwargs["name"]: n.kwargs["executable"] for n in nodes}
    assert named == {"uvpdw_controller": "uvpdw_controller", "analysis": "analysis", "simulator": "simulator"}
    for n in nodes:
        assert n.kwargs["executable"] in executables.ENTRY_POINTS


def test_realtime_composed_when_asked(launch_file: Any) -> None:
    nodes = _nodes(launch_file, mode="realtime", compose="true", controller="ctr")
    container = next(n for n in nodes if n.kwargs["executable"] == "container")
    assert _inside(container) == [("simulator", "simulator"), ("ctr_controller", "ctr_controller")]


def test_a_bad_compose_value_names_the_choices(launch_file: Any) -> None:
    with pytest.raises(ValueError, match=r"compose:='yes': expected one of auto, true, false"):
        _nodes(launch_file, compose="yes")


def test_the_composed_plan_runs_as_launch_starts_it(launch_file: Any, tmp_path: Path) -> None:
    """The default plan (lockstep, composed) with a 2 s duration, each process started with the
    command line launch_ros builds: the container runs the simulator to its duration and exits 0."""
    env = executables.child_env()
    env["ROS_DOMAIN_ID"] = "176"
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    nodes = _nodes(launch_file, duration="2.0")
    procs: dict[str, subprocess.Popen[bytes]] = {}
    logs = {n.kwargs["executable"]: tmp_path / f"{n.kwargs['executable']}.log" for n in nodes}
    try:
        for n in nodes:
            exe = n.kwargs["executable"]
            with open(logs[exe], "wb") as log:
                procs[exe] = subprocess.Popen(n.argv(), env=env, stdout=log, stderr=subprocess.STDOUT)
        assert procs["container"].wait(timeout=120) == 0, logs["container"].read_text()
        assert procs["analysis"].poll() is None, logs["analysis"].read_text()  # still serving
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
    assert procs["analysis"].returncode == 0, logs["analysis"].read_text()
    text = logs["container"].read_text()
    assert "Traceback" not in text, text


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"controller": "passive", "phi": "0.02"},
            "phi:=0.02 does not apply to controller:=passive (it reads no gain)",
        ),
        ({"controller": "uvpdw", "mu": "5"}, "mu:=5 does not apply to controller:=uvpdw (it reads phi): "),
        (
            {"controller": "passive", "swap_phi": "0.02"},
            "swap_phi:=0.02 does not apply to controller:=passive",
        ),
        ({"controller": "walk"}, "controller:='walk': expected one of passive, vpdw, uvpdw, ctr"),
        ({"controller": "ctr", "mu": "five"}, "mu:='five': expected a number"),
    ],
)
def test_gains_the_controller_does_not_read_are_refused_as_bringup_refuses_them(
    launch_file: Any, overrides: dict[str, str], message: str
) -> None:
    with pytest.raises(ValueError) as caught:
        _nodes(launch_file, **overrides)
    assert message in str(caught.value)


def _params(nodes: list[_Node], name: str) -> dict[str, Any]:
    node = next(n for n in nodes if n.kwargs.get("name") == name)
    return {k: v for p in node.kwargs["parameters"] if isinstance(p, dict) for k, v in p.items()}


def test_gains_go_where_they_are_read_with_the_defaults_when_unset(launch_file: Any) -> None:
    nodes = _nodes(launch_file, controller="ctr", mu="5", swap_phi="0.03", compose="false")
    assert _params(nodes, "ctr_controller") == {"phi": 0.01, "mu": 5.0}
    assert _params(nodes, "ctr_controller_b") == {"phi": 0.03, "mu": 5.0}
    sim = _params(nodes, "simulator")
    assert (sim["initial_gait.law"], sim["initial_gait.phi"], sim["initial_gait.mu"]) == ("ctr", 0.01, 5.0)
    passive = _nodes(launch_file, controller="passive", compose="false")
    assert _params(passive, "passive_controller") == {}
