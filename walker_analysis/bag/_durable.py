"""The MCAP writer's output file: unbuffered, crash-safe, undoing a failed write (disk full)."""

from __future__ import annotations

import errno
import os
from pathlib import Path

from walker_analysis.bag.errors import BagWriteError

_DISK_FULL = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


def _write_fd(fd: int, data: memoryview) -> int:
    """One ``os.write`` (a seam for tests that simulate a full disk)."""
    return os.write(fd, data)


class DurableFile:
    """The MCAP writer's output: every write goes straight to the kernel (no user-space buffer).

    The MCAP writer writes a whole record group per call (header, a chunk, its message indexes,
    the summary), so a write that fails is undone by truncating back to where it started: the
    file always ends on a record boundary.
    """

    def __init__(self, path: Path, fsync: bool) -> None:
        self.path = path
        self.fsync = fsync
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o644)
        self._position = 0
        self.failed: BagWriteError | None = None

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if self.failed is not None:
            raise self.failed
        view = memoryview(data)
        start = self._position
        try:
            while view:
                written = _write_fd(self._fd, view)
                view = view[written:]
                self._position += written
            if self.fsync:
                os.fsync(self._fd)
        except OSError as error:
            self._undo(start)
            reason = "disk full" if error.errno in _DISK_FULL else "write failed"
            self.failed = BagWriteError(
                f"{self.path}: {reason} ({error.strerror or error}) at byte {start}; the file keeps every "
                f"complete chunk before that: run `walker bag recover {self.path.parent}` to index it",
                self.path,
            )
            raise self.failed from None
        return len(data)

    def _undo(self, position: int) -> None:
        try:
            os.ftruncate(self._fd, position)
            os.lseek(self._fd, position, os.SEEK_SET)
            self._position = position
        except OSError:
            pass

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        if self.fsync and self.failed is None:
            os.fsync(self._fd)

    def seekable(self) -> bool:
        return False

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
