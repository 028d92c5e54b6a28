"""Output files written whole or not at all, and the one-line error when they cannot be.

Every file goes to a :class:`Temporary` in the same directory, ``.<name>.<random>.tmp``, is renamed
over the target with :func:`os.replace` only once complete, and is removed on any failure (a full
disk, a read-only file system, a name too long, Ctrl-C): an earlier output stays intact until its
replacement is complete. :func:`out_dir` and :func:`check_writable` check before a long job that
its outputs can be written at all. A failure is an :class:`OutputError` naming the file and the OS
reason; the commands report it as one line and exit 1 (the job failed, :mod:`walker_analysis.cli`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from walker_analysis.model_args import UsageError

NAME_MAX = 255  # bytes of one file name (ext4, xfs, btrfs, tmpfs)
STEM_CHARS = 64  # of the target's name kept in its temporary's
STEM_BYTES = NAME_MAX - len("..XXXXXXXX.tmp")  # what is left of NAME_MAX for them


def reason(exc: OSError) -> str:
    """The OS reason of ``exc`` ('No space left on device'), without the errno or the file name."""
    return exc.strerror or str(exc) or type(exc).__name__


def _shown(path: Path) -> Path:
    """``path`` with a file name too long to show cut to its start and suffix."""
    if len(os.fsencode(path.name)) <= NAME_MAX:
        return path
    return path.parent / f"{path.name[:24]}...{path.suffix[:16]}"


class OutputError(RuntimeError):
    """An output could not be written; the message names the file and the OS reason."""

    def __init__(self, path: Path | str, exc: OSError | str, what: str = "cannot write") -> None:
        why = reason(exc) if isinstance(exc, OSError) else exc
        super().__init__(f"{what} {_shown(Path(path))}: {why}")
        self.path = Path(path)
        self.reason = why
        self.errno = exc.errno if isinstance(exc, OSError) else None


def current_umask() -> int:
    """The process's umask (read by setting it, then setting it back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_prefix(target: Path) -> str:
    """``.<stem>.``: how the name of a temporary beside ``target`` begins (a file's, or a staging
    directory's: walker_analysis.bag.staging), short enough for NAME_MAX with the random part."""
    return f".{_stem(target.name)}."


def _stem(name: str) -> str:
    """The part of the target's name its temporary's starts with: at most STEM_CHARS characters
    and STEM_BYTES bytes (a temporary of a long multibyte name must still fit NAME_MAX)."""
    stem = name[:STEM_CHARS]
    while len(os.fsencode(stem)) > STEM_BYTES:
        stem = stem[:-1]
    return stem


class Temporary:
    """A new file beside ``target`` to fill, then moved onto it whole or removed.

    ``.path`` is ``.<name>.<random>.tmp`` in the target's directory (so the move is a rename; the
    name cut to 64 characters), created empty with the mode open() would give (0o666 & ~umask).
    :meth:`commit` renames it over the target (an existing target stays as it was until then),
    :meth:`discard` removes it; once either is done the other is a no-op or an error. As a context
    manager: committed when the block ends normally unless already done, discarded on an
    exception. An OSError, making it, committing it or in the block, is an OutputError naming the
    target. A file written piece by piece (a GIF, ffmpeg's MP4) is written to ``.path``, then
    commit() once complete and discard() on every other way out.
    """

    def __init__(self, target: Path | str) -> None:
        self.target = Path(target)
        try:
            fd, name = tempfile.mkstemp(
                dir=self.target.parent, prefix=temporary_prefix(self.target), suffix=".tmp"
            )
        except OSError as exc:
            raise OutputError(self.target, exc) from None
        self.path = Path(name)
        self._pending = True  # self.path is ours, neither moved nor removed yet
        try:
            try:
                os.fchmod(fd, 0o666 & ~current_umask())  # mkstemp's 0600 -> what open() would have made
            finally:
                os.close(fd)
        except OSError as exc:
            self.discard()
            raise OutputError(self.target, exc) from None

    @property
    def pending(self) -> bool:
        """True until the temporary is committed or discarded."""
        return self._pending

    def commit(self) -> None:
        """Rename the complete temporary over the target; on failure remove it (OutputError)."""
        if not self._pending:
            raise RuntimeError(f"{self.path}: already committed or discarded: expected a pending temporary")
        try:
            os.replace(self.path, self.target)
        except OSError as exc:
            self.discard()
            raise OutputError(self.target, exc) from None
        self._pending = False

    def discard(self) -> None:
        """Remove the temporary (never the target); a no-op once committed or discarded."""
        if self._pending:
            self._pending = False
            with contextlib.suppress(OSError):
                self.path.unlink(missing_ok=True)

    def __enter__(self) -> Temporary:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            if self._pending:
                self.commit()
            return
        self.discard()
        if isinstance(exc, OSError):
            raise OutputError(self.target, exc) from None


def _probe(directory: Path, target: Path) -> None:
    """OutputError unless ``directory`` exists, is a directory and takes a new file (a Temporary
    for ``target`` made and removed); the errors name ``target``."""
    if not directory.is_dir():
        if directory.exists():
            raise OutputError(target, f"{directory} is a file, not a directory")
        raise OutputError(target, f"the directory {directory} does not exist: create it first")
    Temporary(target).discard()


def check_writable(path: Path | str) -> Path:
    """The pre-flight of an output file, before the work that makes it: OutputError (one line)
    unless a file can be written at ``path``: its name fits NAME_MAX bytes, it is not a directory,
    its directory exists, is a directory and takes a new file."""
    path = Path(path)
    size = len(os.fsencode(path.name))
    if size > NAME_MAX:
        raise OutputError(path, f"the file name is {size} bytes long: expected at most {NAME_MAX}")
    if path.is_dir():
        raise OutputError(path, "it is a directory: expected the name of a file to write")
    _probe(path.parent, path)
    return path


def out_dir(text: str | None, flag: str = "--out") -> Path:
    """The output directory of ``--out TEXT``, created if need be and checked as check_writable
    checks a file's. An empty TEXT is a UsageError (it would write into the current directory
    unasked); a directory that cannot be created or written in is an OutputError."""
    if text is None or not text.strip():
        raise UsageError(
            f"{flag} {text!r}: expected a directory name, e.g. {flag} results ({flag} . for here)"
        )
    path = Path(text)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, exc, "cannot create the directory") from None
    try:
        _probe(path, path / "output")
    except OutputError as exc:
        raise OutputError(path, exc.reason, "cannot write in the directory") from None
    return path


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A Temporary's path to write to: renamed over ``path`` when the block ends without an
    exception, removed otherwise. OSError (here or in the block) -> OutputError."""
    with Temporary(path) as tmp:
        yield tmp.path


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


def write_figure(fig: Any, path: Path | str, **kwargs: Any) -> None:
    """A pyplot figure laid out (tight_layout), written whole (:func:`save_figure`), then closed,
    whatever happened: what every PNG of sweep, robustness and figures needs."""
    import matplotlib.pyplot as plt  # the callers drew with it: already imported

    try:
        fig.tight_layout()
        save_figure(fig, path, **kwargs)
    finally:
        plt.close(fig)


def report(command: str, exc: OutputError) -> int:
    """The one line of an output that could not be written; exit code 1."""
    print(f"walker {command}: error: {exc}", file=sys.stderr)
    return 1
