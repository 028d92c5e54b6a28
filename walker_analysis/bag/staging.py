"""A new bag staged beside its destination and put in place whole, never over anybody's file.

:func:`staging_directory` makes the private temporary directory (named as
:class:`walker_analysis.outputs.Temporary` names its files, ``.<name>.<random>.tmp``, beside the
destination, so the move is a rename); :func:`link_into_place` puts a finished file at its
destination with link(2), which never replaces a file: one that appeared there since the
caller checked is kept and refused (BagExistsError), where a rename would have overwritten it;
:func:`rename_no_replace` is rename(2) that never replaces anything, for directories (rename(2)
replaces an empty directory) and where link(2) cannot be used.
"""

from __future__ import annotations

import ctypes
import errno
import os
import tempfile
from pathlib import Path
from typing import Any

from walker_analysis.bag.errors import BagExistsError
from walker_analysis.outputs import current_umask, temporary_prefix

# link(2) refused because the filesystem has no hard links (FAT, some FUSE), not because of the name
_NO_HARD_LINKS = (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK)
# renameat2(2) (Linux 3.15, glibc 2.28; Python's os.rename has no flags): RENAME_NOREPLACE fails
# with EEXIST instead of replacing the destination. EINVAL: the filesystem has no such flag.
_AT_FDCWD = -100
_RENAME_NOREPLACE = 1
_NO_NOREPLACE = (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP)


def _libc_renameat2() -> Any:
    try:
        return ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):  # not glibc/Linux: the fallback below
        return None


_renameat2 = _libc_renameat2()


def staging_directory(destination: Path, mode_of_mkdir: bool = False) -> Path:
    """A new private directory beside ``destination`` (mkdtemp: 0700, only ours). With
    ``mode_of_mkdir`` it gets the mode mkdir would have given (for a bag directory renamed into
    place as a whole)."""
    staging = Path(
        tempfile.mkdtemp(dir=destination.parent, prefix=temporary_prefix(destination), suffix=".tmp")
    )
    if mode_of_mkdir:
        os.chmod(staging, 0o777 & ~current_umask())
    return staging


def link_into_place(staged: Path, destination: Path) -> None:
    """``staged`` (complete) also at ``destination``; BagExistsError if that name is taken. On a
    filesystem without hard links, renamed after one more look (a narrow window there)."""
    try:
        os.link(staged, destination)
    except FileExistsError:
        raise BagExistsError(destination) from None
    except OSError as error:
        if error.errno not in _NO_HARD_LINKS:
            raise
        rename_no_replace(staged, destination)


def rename_no_replace(source: Path, destination: Path) -> None:
    """Rename ``source`` to ``destination`` unless that name is taken (by anything, an empty
    directory too): BagExistsError then, and ``destination`` is left as it is. Where the kernel or
    the filesystem has no RENAME_NOREPLACE, renamed after one more look (a narrow window there)."""
    if _renameat2 is not None:
        src, dst = os.fsencode(source), os.fsencode(destination)
        if _renameat2(_AT_FDCWD, src, _AT_FDCWD, dst, _RENAME_NOREPLACE) == 0:
            return
        code = ctypes.get_errno()
        if code == errno.EEXIST:
            raise BagExistsError(destination)
        if code not in _NO_NOREPLACE:
            raise OSError(code, os.strerror(code), str(source), None, str(destination))
    if os.path.lexists(destination):
        raise BagExistsError(destination)
    os.rename(source, destination)
