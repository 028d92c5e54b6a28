"""Errors of the bag layer.

Every failure the bag layer reports is a :class:`BagError`, so the CLI and the nodes can catch
one type and print ``str(error)``: one line that names the file and says what was expected.
"""

from __future__ import annotations

from pathlib import Path


class BagError(Exception):
    """Base of every error raised by :mod:`walker_analysis.bag`.

    ``path`` is the file or directory concerned (None when there is none).
    """

    def __init__(self, message: str, path: Path | str | None = None) -> None:
        super().__init__(message)
        self.path: Path | None = Path(path) if path is not None else None

    @property
    def why(self) -> str:
        """The message without the leading ``<path>: `` and any trailing ``; <what to do>``."""
        return str(self).split(": ", 1)[-1].split(";", 1)[0]


class BagExistsError(BagError):
    """The output bag directory (or file) already exists; bags are never overwritten."""

    def __init__(self, path: Path | str) -> None:
        super().__init__(f"{path}: already exists; refusing to overwrite a bag (choose another output)", path)


class KeptCopyExistsError(BagError):
    """An in-place recovery's name for a damaged file it keeps (``run_0.mcap.damaged``) is taken."""

    def __init__(self, path: Path | str) -> None:
        super().__init__(
            f"{path}: exists already (kept by an earlier recovery); move it away to recover again "
            "(or recover elsewhere with --out)",
            path,
        )


class BagNotFoundError(BagError):
    """The bag path does not exist or holds no MCAP file."""


class BagPathError(BagNotFoundError):
    """The bag path is unusable as such: empty, or not a regular file / directory (a FIFO, a device,
    a socket: opening one would block or read forever). The CLIs exit 2 (bad usage) on it."""


class BagFormatError(BagError):
    """A file is not a (readable) rosbag2 MCAP bag: foreign, corrupt or truncated.

    ``offset`` is the byte offset where the problem was found, when known.
    """

    def __init__(self, message: str, path: Path | str | None = None, offset: int | None = None) -> None:
        super().__init__(message, path)
        self.offset = offset


class BagChunkError(BagFormatError):
    """One chunk of an MCAP file cannot be decoded (CRC mismatch, bad compression, bad records).

    ``offset`` is the chunk's byte offset, ``reason`` what is wrong; ``topics`` the topics whose
    messages it holds and ``start_ns``/``end_ns`` their log-time range (from the chunk index).
    ``walker bag recover --force`` keeps every other chunk.
    """

    def __init__(
        self,
        message: str,
        path: Path | str,
        offset: int,
        topics: tuple[str, ...] = (),
        start_ns: int = 0,
        end_ns: int = 0,
        reason: str = "",
    ) -> None:
        super().__init__(message, path, offset)
        self.reason = reason
        self.topics = topics
        self.start_ns = start_ns
        self.end_ns = end_ns


class BagPermissionError(BagError):
    """The bag (directory, metadata.yaml or an MCAP file) cannot be read with this user's rights."""


class BagWarning(UserWarning):
    """Something is wrong with a bag that a tool could work around (e.g. a garbage metadata.yaml).

    The bag layer issues it with :func:`warnings.warn`; the ``walker`` CLI prints it as one line.
    """


class BagTruncatedError(BagFormatError):
    """An MCAP file without footer/summary: its writer was killed. ``walker bag recover`` fixes it."""


class BagWriteError(BagError):
    """Writing the bag failed (disk full, I/O error, writer used after close, unknown topic)."""


class MessageDefinitionError(BagError):
    """A message definition (.msg) could not be found or parsed.

    ``type_name`` is the ROS type (``pkg/msg/Type``) concerned.
    """

    def __init__(self, message: str, type_name: str, path: Path | str | None = None) -> None:
        super().__init__(message, path)
        self.type_name = type_name


class MetadataError(BagFormatError):
    """metadata.yaml is missing a field, has a wrong type or an unsupported version."""
