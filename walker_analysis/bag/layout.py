"""Which files make a bag: a bare .mcap, or a bag directory with one or several (split) MCAP files.

rosbag2 names the files of bag directory ``run1`` ``run1_0.mcap``, ``run1_1.mcap``, ... (a new
one each time ``--max-bag-size``/``--max-bag-duration`` is reached) and lists them, in order, in
``metadata.yaml`` (``relative_file_paths``, and ``files`` with each file's start, duration and
message count). :func:`resolve_bag` finds them:

* metadata.yaml parses and lists exactly the directory's ``*.mcap`` files: those, in its order;
* otherwise every ``*.mcap`` of the directory, ordered by the index after the last ``_``
  (``run1_2.mcap`` before ``run1_10.mcap``), then by name; and a warning says why
  metadata.yaml was not used (garbage, unreadable, lists a missing file or misses one). The MCAP
  files' own summaries are authoritative for counts and times in every case.

Unreadable paths raise BagPermissionError naming the path, never a bare PermissionError.
"""

from __future__ import annotations

import errno
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

from walker_analysis.bag.errors import (
    BagError,
    BagNotFoundError,
    BagPathError,
    BagPermissionError,
    MetadataError,
)
from walker_analysis.bag.metadata import METADATA_FILENAME, BagMetadata, read_metadata

MCAP_SUFFIX = ".mcap"
_INDEX = re.compile(r"_(\d+)\.mcap$")


@dataclass(frozen=True)
class BagLayout:
    """The files of a bag. ``directory`` is None for a bare .mcap file.

    ``metadata`` is the parsed metadata.yaml when it was usable; ``warnings`` are one-line
    messages for what was wrong with it (already naming the path).
    """

    target: Path
    directory: Path | None
    files: tuple[Path, ...]
    metadata: BagMetadata | None
    warnings: tuple[str, ...]


def permission_error(path: Path, what: str) -> BagPermissionError:
    return BagPermissionError(
        f"{path}: permission denied: cannot {what} (check its owner and mode, e.g. `ls -ld {path}`)", path
    )


def _kind_name(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    return "not a regular file"


def not_regular(path: Path, mode: int) -> BagPathError:
    return BagPathError(
        f"{path}: is {_kind_name(mode)}, not a regular file; a bag is a directory of .mcap files or a "
        "regular .mcap file",
        path,
    )


def require_regular_file(path: Path) -> None:
    """BagPathError unless ``path`` is a regular file (opening a FIFO would block forever).

    A missing or unreadable path is left to the caller's open(), which names it."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return
    if not stat.S_ISREG(mode):
        raise not_regular(path, mode)


def _stat_kind(target: Path) -> str:
    """``dir``, ``file`` or ``missing``; BagPermissionError when a parent cannot be searched,
    BagPathError when it is neither a directory nor a regular file."""
    try:
        mode = os.stat(target).st_mode
    except PermissionError:
        raise permission_error(target, "look up the bag (a parent directory is not searchable)") from None
    except FileNotFoundError:
        return "missing"
    except OSError as error:
        if error.errno in (errno.ENOTDIR, errno.ELOOP, errno.ENAMETOOLONG):
            return "missing"
        raise BagError(f"{target}: cannot stat: {error.strerror or error}", target) from None
    if stat.S_ISDIR(mode):
        return "dir"
    if not stat.S_ISREG(mode):
        raise not_regular(target, mode)
    return "file"


def split_index(name: str) -> tuple[int, str]:
    """The sort key of a storage file: its ``_<index>`` suffix (rosbag2's split numbering), then name."""
    match = _INDEX.search(name)
    return (int(match.group(1)) if match else -1, name)


def _listed_files(directory: Path) -> list[Path]:
    try:
        names = os.listdir(directory)
    except PermissionError:
        raise permission_error(
            directory, "list the bag directory (it needs read and execute permission)"
        ) from None
    except OSError as error:
        raise BagError(f"{directory}: cannot list: {error.strerror or error}", directory) from None
    found = sorted((directory / name for name in names if name.endswith(MCAP_SUFFIX)), key=lambda p: p.name)
    for path in found:
        require_regular_file(path)
    return sorted((p for p in found if p.is_file()), key=lambda p: split_index(p.name))


def _metadata_files(directory: Path, warnings: list[str]) -> tuple[BagMetadata | None, list[Path]]:
    path = directory / METADATA_FILENAME
    if not os.path.lexists(path):
        return None, []
    try:
        metadata = read_metadata(directory)
    except MetadataError as error:
        warnings.append(f"{str(error).rstrip('.')}; ignored it, using the MCAP files' own summary")
        return None, []
    listed = [directory / relative for relative in metadata.relative_file_paths]
    missing = [p.name for p in listed if not p.is_file()]
    if not listed or missing:
        what = f"lists missing file(s) {', '.join(missing)}" if missing else "lists no file"
        warnings.append(f"{path}: {what}; ignored it, using the MCAP files of the directory")
        return None, []
    return metadata, listed


def _listed_names(directory: Path) -> list[str]:
    """The storage files metadata.yaml lists (when it parses), for the error naming them."""
    try:
        return list(read_metadata(directory).relative_file_paths)
    except (BagError, OSError):
        return []


def resolve_bag(path: Path | str) -> BagLayout:
    """The files of the bag at ``path`` (bag directory or bare .mcap file), in reading order.

    Raises BagNotFoundError (nothing there, or a directory without MCAP file) and
    BagPermissionError (unreadable directory).
    """
    if not str(path).strip():
        raise BagPathError(
            "empty bag path: give a bag directory or a .mcap file (e.g. bags/run1 or run1_0.mcap)", None
        )
    target = Path(path)
    kind = _stat_kind(target)
    if kind == "missing":
        raise BagNotFoundError(f"{target}: no such bag (neither a bag directory nor a file)", target)
    if kind == "file":
        return BagLayout(target, None, (target,), None, ())
    warnings: list[str] = []
    present = _listed_files(target)
    metadata, files = _metadata_files(target, warnings)
    if metadata is not None:
        unlisted = [p.name for p in present if p not in files]
        if unlisted:
            warnings.append(
                f"{target / METADATA_FILENAME}: does not list {', '.join(unlisted)}; reading every .mcap "
                "file of the directory"
            )
            files = present
    else:
        files = present
    if not files:
        listed = _listed_names(target)
        if listed:
            raise BagNotFoundError(
                f"{target / METADATA_FILENAME}: lists {', '.join(listed)}, which is missing from {target} "
                "(and no other .mcap file is there); restore the file or point to the directory that has it",
                target,
            )
        raise BagNotFoundError(f"{target}: no .mcap file in this directory (not a bag?)", target)
    return BagLayout(target, target, tuple(files), metadata, tuple(warnings))
