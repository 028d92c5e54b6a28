"""Output files written whole or not at all, and the one-line error when they cannot be.

Every file goes to a temporary file in the same directory, is renamed over the target with
:func:`os.replace` only once complete, and is removed on any failure (a full disk, a read-only
file system, a name too long, Ctrl-C): an earlier output stays intact until its replacement is
complete. A failure is an :class:`OutputError` naming the file and the OS reason; the commands
report it as one line and exit 1 (the job failed, :mod:`walker_analysis.cli`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from walker_analysis.model_args import UsageError


class OutputError(RuntimeError):
    """An output could not be written; the message names the file and the OS reason."""

    def __init__(self, path: Path | str, exc: OSError, what: str = "cannot write") -> None:
        reason = exc.strerror or str(exc) or type(exc).__name__
        super().__init__(f"{what} {path}: {reason}")
        self.path = Path(path)
        self.errno = exc.errno


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def out_dir(text: str | None, flag: str = "--out") -> Path:
    """The output directory of ``--out TEXT``, created if need be. An empty TEXT is a UsageError
    (it would write into the current directory unasked); a directory that cannot be created is an
    OutputError."""
    if text is None or not text.strip():
        raise UsageError(
            f"{flag} {text!r}: expected a directory name, e.g. {flag} results ({flag} . for here)"
        )
    path = Path(text)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, exc, "cannot create the directory") from None
    return path


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path next to ``path`` to write to; renamed over ``path`` when the block ends
    without an exception, removed otherwise. OSError (here or in the block) -> OutputError."""
    path = Path(path)
    tmp: Path | None = None
    try:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:64]}.", suffix=".tmp")
        tmp = Path(name)
        try:
            os.fchmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 -> what open() would have made
        finally:
            os.close(fd)
        yield tmp
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise OutputError(path, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                tmp.unlink()


def write_text(path: Path | str, text: str) -> None:
    """``path`` holds ``text`` (no newline translation), or is unchanged."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, newline="")


def save_figure(fig: Any, path: Path | str, **kwargs: Any) -> None:
    """``fig.savefig(path)`` written whole, then renamed (format from the suffix, PNG by default)."""
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".") or "png")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)


def report(command: str, exc: OutputError) -> int:
    """The one line of an output that could not be written; exit code 1."""
    print(f"walker {command}: error: {exc}", file=sys.stderr)
    return 1
