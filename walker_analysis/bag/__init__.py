"""rosbag2 (Jazzy, MCAP) bags without rclpy: write from raw CDR bytes, read, summarize, recover.

Modules: ``errors`` (BagError family), ``msgdefs`` (.msg schemas), ``qos`` (offered QoS
profiles), ``metadata`` (metadata.yaml v9), ``layout`` (which files make a bag, split bags),
``mcapfile`` (one MCAP file, chunk decoding), ``writer`` (BagWriter), ``reader`` (BagReader),
``verify`` (chunk checks), ``ticks`` (missing ticks), ``info`` (``walker bag info``),
``salvage``, ``rebuild`` and ``recover`` (``walker bag recover``), ``cli``.
"""

from __future__ import annotations

from walker_analysis.bag.errors import (
    BagChunkError,
    BagError,
    BagExistsError,
    BagFormatError,
    BagNotFoundError,
    BagPathError,
    BagPermissionError,
    BagTruncatedError,
    BagWarning,
    BagWriteError,
    KeptCopyExistsError,
    MessageDefinitionError,
    MetadataError,
)
from walker_analysis.bag.reader import BagMessage, BagReader, TopicSummary
from walker_analysis.bag.writer import BagWriter

__all__ = [
    "BagChunkError",
    "BagError",
    "BagExistsError",
    "BagFormatError",
    "BagMessage",
    "BagNotFoundError",
    "BagPathError",
    "BagPermissionError",
    "BagReader",
    "BagTruncatedError",
    "BagWarning",
    "BagWriteError",
    "BagWriter",
    "KeptCopyExistsError",
    "MessageDefinitionError",
    "MetadataError",
    "TopicSummary",
]
