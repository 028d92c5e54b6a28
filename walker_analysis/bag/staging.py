"""A new bag staged beside its destination and put in place whole, never over anybody's file.

:func:`staging_directory` makes the private temporary directory (named as
:class:`walker_analysis.outputs.Temporary` names its files, ``.<name>.<random>.tmp``, beside the
destination, so the move is a rename); :func:`link_into_place` puts a finished file at its
destination with link(2), which never replaces a file: one that appeared there since the
caller checked is kept and refused (BagExistsError), where a rename would have overwritten it.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from walker_analysis.bag.errors import BagExistsError
from walker_analysis.outputs import current_umask, temporary_prefix

# link(2) refused because the filesystem has no hard links (FAT, some FUSE), not because of the name
_NO_HARD_LINKS = (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK)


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
        if os.path.lexists(destination):
            raise BagExistsError(destination) from None
        os.rename(staged, destination)
