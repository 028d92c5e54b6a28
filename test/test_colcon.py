"""`colcon build` of the package (colcon-core + colcon-ros + colcon-python-setup-py from PyPI), then
every executable resolved through ament_index_python exactly as ros2run does, and started.

The sources are copied to a temporary directory first, so the build never writes into the work
tree. ROS_DOMAIN_ID 40.
"""

from __future__ import annotations

import ast
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from walker_analysis import executables

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "compass_walker"
MINE = ("simulator", "passive_controller", "vpdw_controller", "ctr_controller", "uvpdw_controller")
COLCON = Path(sys.executable).with_name("colcon")


def _console_scripts() -> dict[str, str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    assert isinstance(value, ast.List)
                    pairs = [ast.literal_eval(e) for e in value.elts]
                    return dict(p.replace(" ", "").split("=", 1) for p in pairs)
    raise AssertionError("no console_scripts in setup.py")


def test_entry_points_match_setup_py() -> None:
    scripts = _console_scripts()
    scripts.pop("walker")
    assert scripts == executables.ENTRY_POINTS


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if not COLCON.exists():
        pytest.skip("colcon is not installed in this environment")
    root = tmp_path_factory.mktemp("colcon")
    src = root / "src" / PACKAGE
    src.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy2(REPO / name, src / name)
    for name in ("resource", "config", "launch", "walker_sim", "walker_control", "walker_analysis"):
        shutil.copytree(REPO / name, src / name, ignore=ignore)
    out = subprocess.run(
        [
            str(COLCON),
            "--log-base",
            str(root / "log"),
            "build",
            "--base-paths",
            str(root / "src"),
            "--build-base",
            str(root / "build"),
            "--install-base",
            str(root / "install"),
        ],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    # The engine's compiled cache, as `make venv` builds it for the venv: an installed copy has its
    # own (the copies keep the sources' mtimes, so numba accepts the same cache files), and
    # without it the first tick would compile the kernels (tens of seconds, uninterruptible).
    cache = REPO / "walker_sim" / "engine" / "__pycache__"
    for engine in (root / "install").glob("**/site-packages/walker_sim/engine"):
        shutil.copytree(
            cache, engine / "__pycache__", dirs_exist_ok=True, ignore=shutil.ignore_patterns("*.pyc")
        )
    return root / "install"


def _env(install: Path) -> dict[str, str]:
    prefix = install / PACKAGE
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(prefix)
    env["PYTHONPATH"] = str(site)  # as the workspace's setup script would: the installed copy only
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = "40"
    return env


def test_layout_and_ros2run_resolution(install: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = install / PACKAGE
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert get_package_prefix(PACKAGE) == str(prefix)
    share = Path(get_package_share_directory(PACKAGE))
    assert (share / "package.xml").is_file()
    assert (share / "config" / "walker.yaml").is_file()
    assert (share / "config" / "foxglove_layout.json").is_file()
    assert (share / "launch" / "walker.launch.py").is_file()
    for exe in executables.ENTRY_POINTS:
        # ros2run: <prefix>/lib/<package>/<executable>, an executable file
        expected = os.path.join(get_package_prefix(PACKAGE), "lib", PACKAGE, exe)
        assert os.path.isfile(expected) and os.access(expected, os.X_OK), exe
        assert executables.ament_executable(exe) == expected
        assert executables.command(exe, ["--help"]) == [expected, "--help"]


@pytest.mark.parametrize("exe", MINE)
def test_installed_executables_start(install: Path, exe: str) -> None:
    env = _env(install)
    path = install / PACKAGE / "lib" / PACKAGE / exe
    out = subprocess.run([str(path), "--help"], env=env, capture_output=True, text=True, timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert exe in out.stdout


def test_installed_simulator_short_start_via_walker_run(install: Path) -> None:
    """`walker run simulator --ros-args ...` resolves the installed script and runs it (a child)."""
    env = _env(install)
    # the installed copy of `walker run` itself
    code = "import sys; from walker_analysis.executables import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            code,
            "simulator",
            "--ros-args",
            "-p",
            "mode:=realtime",
            "-p",
            "initial_state:=[-0.3, 0.3, 1.1, 0.8]",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd="/",
        start_new_session=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    try:
        # until it says it started (a loaded machine may take a while), not a fixed wait
        deadline = time.monotonic() + 90.0
        while not any("started: realtime" in line for line in lines) and time.monotonic() < deadline:
            assert proc.poll() is None, "".join(lines)
            time.sleep(0.1)
        assert proc.poll() is None, "".join(lines)
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        reader.join(timeout=5)
    output = "".join(lines)
    assert proc.returncode == 0, output
    assert "started: realtime" in output, output


def test_installed_copy_is_the_one_imported(install: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-c", "import walker_sim.nodes.simulator_node as m; print(m.__file__)"],
        env=_env(install),
        capture_output=True,
        text=True,
        timeout=60,
        cwd="/",
    )
    assert out.returncode == 0 and out.stdout.strip().startswith(str(install)), out.stdout + out.stderr


def test_walker_run_without_an_ament_prefix_calls_the_entry_point(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert executables.ament_executable("simulator") is None
    module = "walker_sim.nodes.simulator_node"
    assert executables.command("simulator", ["--help"])[1:] == ["-m", module, "--help"]
    assert executables.main(["uvpdw_controller", "--help"]) == 0
    assert "uvpdw_controller" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        executables.main(["no_such_exe"])
