"""Compatibility names for code written against the old ``walker_analysis.offline`` module.

It was split into one-concept modules (issue 8): :mod:`walker_analysis.analyze_cli` (the
``walker analyze`` command), :mod:`walker_analysis.sampled_run` (sampled runs without ROS),
:mod:`walker_analysis.run_bag` (runs in bags) and :mod:`walker_analysis.codec` (messages through
``rclpy.serialization``; the hand-written CDR codec is gone). New code imports those.
"""

from __future__ import annotations

from walker_analysis.analyze_cli import main, run, write_csv, write_table
from walker_analysis.codec import (
    CdrError,
    JointStateMsg,
    decode_joint_state,
    decode_pose_stamped,
    decode_string,
    decode_vector3_stamped,
    encode_joint_state,
    encode_pose_stamped,
    encode_string,
    encode_vector3_stamped,
)
from walker_analysis.run_bag import load_bag, write_run_bag
from walker_analysis.sampled_run import SampledRun, simulate_samples

__all__ = [
    "CdrError",
    "JointStateMsg",
    "SampledRun",
    "decode_joint_state",
    "decode_pose_stamped",
    "decode_string",
    "decode_vector3_stamped",
    "encode_joint_state",
    "encode_pose_stamped",
    "encode_string",
    "encode_vector3_stamped",
    "load_bag",
    "main",
    "run",
    "simulate_samples",
    "write_csv",
    "write_run_bag",
    "write_table",
]
