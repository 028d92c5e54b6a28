"""rosbag2 (Jazzy, MCAP) bags without rclpy: write from raw CDR bytes, read, summarize, recover.

Modules: ``errors`` (BagError family), ``msgdefs`` (.msg schemas), ``qos`` (offered QoS
profiles), ``metadata`` (metadata.yaml v9), ``writer`` (BagWriter), ``reader`` (BagReader),
``info`` (``walker bag info``), ``recover`` (``walker bag recover``), ``cli``.
"""

from __future__ import annotations

from walker_analysis.bag.errors import (
    BagError,
    BagExistsError,
    BagFormatError,
    BagNotFoundError,
    BagTruncatedError,
    BagWriteError,
    MessageDefinitionError,
    MetadataError,
)
from walker_analysis.bag.reader import BagMessage, BagReader, TopicSummary
from walker_analysis.bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagMessage",
    "BagNotFoundError",
    "BagReader",
    "BagTruncatedError",
    "BagWriteError",
    "BagWriter",
    "MessageDefinitionError",
    "MetadataError",
    "TopicSummary",
]
