"""The packages' layers point down, and no file is too long (issue 8, section 7).

Read from the sources (ast), every import counted, also the lazy ones inside functions:

* walker_sim, the bottom layer, imports nothing of walker_control or walker_analysis;
* a pure module (not a node, not one of the ROS helper modules listed below) imports no ROS
  package (rclpy, the message and service packages);
* no module imports a node module (one that defines a ``main`` or a ``Node`` subclass in a
  ``nodes/`` package), except the per-law controller entry points, which subclass the one
  controller node, and the container, which composes the simulator and the controllers;
* no source file of the packages exceeds MAX_LINES lines.

Every exception is listed here with its reason.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("walker_sim", "walker_control", "walker_analysis")
MAX_LINES = 520  # "no file over about 500 lines"

# Modules outside nodes/ that talk to ROS on purpose (everything else outside nodes/ is pure).
ROS_MODULES = {
    "walker_sim.ros_contract": "the ROS contract every node imports: names, QoS, message builders",
    "walker_sim.ros_runtime": "init/spin/shutdown of every node",
    "walker_sim.ros_gid_subscription": "subscriptions that report the publisher's GID",
    "walker_analysis.bringup_run": "walker bringup's own node (select_controller, push, status)",
    "walker_analysis.codec": "CDR of bag messages through rclpy.serialization",
}
# walker_sim modules that may import the layers above, and why (none).
UPWARD_IMPORTS: dict[str, str] = {}
# Node modules that may import another node module, and why.
NODE_IMPORTS = {
    "walker_control.nodes.controller_node": "the one controller node; the per-law executables "
    "(passive_controller, vpdw_controller, ...) subclass it with their gains",
}
# Node modules that may import every other node module, and why.
COMPOSERS = {
    "walker_control.nodes.container": "the component container: builds the simulator and controller "
    "nodes in one process (walker bringup --compose)",
}
# Files longer than MAX_LINES, and why.
LONG_FILES: dict[str, str] = {}  # files allowed over MAX_LINES, and why (none)
ROS_PACKAGES = ("rclpy", "rcl_interfaces", "rosidl_runtime_py", "builtin_interfaces")


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()
TREES = {name: ast.parse(path.read_text(), str(path)) for name, path in MODULES.items()}


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _walk(tree: ast.AST, type_only: bool) -> list[ast.AST]:
    """The nodes of ``tree`` outside ``if TYPE_CHECKING:`` blocks (``type_only``: only inside)."""
    out: list[ast.AST] = []

    def visit(node: ast.AST, in_type_block: bool) -> None:
        if in_type_block == type_only:
            out.append(node)
        for child in ast.iter_child_nodes(node):
            inside = in_type_block or (
                isinstance(node, ast.If) and _is_type_checking(node) and child in node.body
            )
            visit(child, inside)

    visit(tree, False)
    return out


def _imports(name: str, type_only: bool = False) -> set[str]:
    """Every module ``name`` imports at run time (``type_only``: in ``if TYPE_CHECKING:`` blocks),
    as absolute names; ``from a import b`` gives a and a.b."""
    found: set[str] = set()
    for node in _walk(TREES[name], type_only):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module is not None:
            assert node.level == 0, f"{name}: relative import of {node.module}"
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _is_node_module(name: str) -> bool:
    if ".nodes." not in f"{name}.":
        return False
    for node in TREES[name].body:
        if isinstance(node, ast.FunctionDef) and node.name == "main":
            return True
        if isinstance(node, ast.ClassDef) and any(
            isinstance(b, ast.Name) and b.id == "Node" for b in node.bases
        ):
            return True
    return False


NODE_MODULES = {name for name in MODULES if _is_node_module(name)}


def _is_ros(module: str) -> bool:
    top = module.split(".")[0]
    return top in ROS_PACKAGES or top.endswith(("_msgs", "_srvs"))


def test_the_scan_sees_the_modules_it_is_about() -> None:
    # Guards the test itself: a wrong root or a broken node detection would pass everything.
    assert {"walker_sim.hybrid", "walker_sim.nodes.simulator_node", "walker_analysis.bringup"} <= set(MODULES)
    assert {
        "walker_sim.nodes.simulator_node",
        "walker_control.nodes.controller_node",
        "walker_control.nodes.uvpdw_controller",
        "walker_analysis.nodes.recorder_node",
    } <= NODE_MODULES
    assert "walker_sim.nodes.controller_sources" not in NODE_MODULES
    assert "rclpy.node" in _imports("walker_sim.nodes.simulator_node")
    assert set(ROS_MODULES) | set(UPWARD_IMPORTS) | set(NODE_IMPORTS) <= set(MODULES)
    assert all((REPO / path).is_file() for path in LONG_FILES)


def test_walker_sim_imports_no_layer_above_it() -> None:
    bad = {
        name: sorted(m for m in _imports(name) if m.split(".")[0] in ("walker_control", "walker_analysis"))
        for name in MODULES
        if name.startswith("walker_sim") and name not in UPWARD_IMPORTS
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_pure_modules_import_no_ros_package() -> None:
    pure = [n for n in MODULES if ".nodes" not in f"{n}." and n not in ROS_MODULES]
    bad = {name: sorted(m for m in _imports(name) if _is_ros(m)) for name in pure}
    assert {k: v for k, v in bad.items() if v} == {}


def test_no_module_imports_a_node_module() -> None:
    bad = {
        name: sorted(m for m in _imports(name) if m in NODE_MODULES and m not in NODE_IMPORTS)
        for name in MODULES
        if name not in COMPOSERS
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_type_only_imports_of_a_node_come_from_its_own_collaborators() -> None:
    # simulator_status, controller_sources, ... annotate their owner (SimulatorNode) under
    # TYPE_CHECKING: no import at run time, and only from the node's own nodes/ package.
    bad = {
        name: sorted(
            m
            for m in _imports(name, type_only=True)
            if m in NODE_MODULES and m.rsplit(".", 1)[0] != name.rsplit(".", 1)[0]
        )
        for name in MODULES
    }
    assert {k: v for k, v in bad.items() if v} == {}
    assert "walker_sim.nodes.simulator_node" in _imports("walker_sim.nodes.simulator_status", type_only=True)
    assert "walker_sim.nodes.simulator_node" not in _imports("walker_sim.nodes.simulator_status")


def test_only_controller_entry_points_import_the_controller_node() -> None:
    users = {name for name in MODULES if "walker_control.nodes.controller_node" in _imports(name)}
    assert users <= {n for n in NODE_MODULES if n.startswith("walker_control.nodes.")}


@pytest.mark.parametrize("package", PACKAGES)
def test_no_file_over_the_line_limit(package: str) -> None:
    long = {
        str(path.relative_to(REPO)): len(path.read_text().splitlines())
        for path in sorted((REPO / package).rglob("*.py"))
        if len(path.read_text().splitlines()) > MAX_LINES
    }
    assert {k: v for k, v in long.items() if k not in LONG_FILES} == {}


def test_the_old_import_paths_still_name_the_same_objects() -> None:
    from walker_analysis import limit_cycle as old_cycle
    from walker_control import errors as old_errors
    from walker_control import laws as old_laws
    from walker_sim import errors, laws, limit_cycle

    assert old_cycle.find_limit_cycle is limit_cycle.find_limit_cycle
    assert old_cycle.LimitCycle is limit_cycle.LimitCycle
    assert old_laws.make_law is laws.make_law
    assert old_laws.ControlLaw is laws.ControlLaw
    assert old_errors.ControlError is errors.ControlError
