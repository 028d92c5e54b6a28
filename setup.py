"""ament_python package setup for compass_walker (colcon build; ros2 run compass_walker <exe>)."""

from __future__ import annotations

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "compass_walker"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={
        "walker_sim": ["py.typed", "data/*.xml"],
        "walker_control": ["py.typed"],
        "walker_analysis": ["py.typed"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", [*glob("config/*.yaml"), *glob("config/*.json")]),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="compass_walker developers",
    maintainer_email="compass-walker@example.org",
    description="Compass-like biped simulation and UVPDW analysis after Asano and Luo, on ROS 2 Jazzy.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "walker = walker_analysis.cli:main",
            "simulator = walker_sim.nodes.simulator_node:main",
            "container = walker_control.nodes.container:main",
            "passive_controller = walker_control.nodes.passive_controller:main",
            "vpdw_controller = walker_control.nodes.vpdw_controller:main",
            "ctr_controller = walker_control.nodes.ctr_controller:main",
            "uvpdw_controller = walker_control.nodes.uvpdw_controller:main",
            "analysis = walker_analysis.nodes.analysis_node:main",
            "recorder = walker_analysis.nodes.recorder_node:main",
            "player = walker_analysis.nodes.player_node:main",
            "foxglove_bridge = walker_analysis.nodes.foxglove_bridge_node:main",
        ],
    },
)
