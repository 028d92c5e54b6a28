"""walker_analysis.bag.staging: a staged file is put in place only where no file is, and staging
directories are private (or as mkdir makes them, for a directory renamed into place)."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from walker_analysis.bag.errors import BagExistsError
from walker_analysis.bag.staging import link_into_place, staging_directory


def test_a_staged_file_is_linked_into_place_and_never_over_a_file(tmp_path: Path) -> None:
    staging = staging_directory(tmp_path / "new.mcap")
    assert (
        staging.parent == tmp_path and staging.name.startswith(".new.mcap.") and staging.name.endswith(".tmp")
    )
    assert stat.S_IMODE(staging.stat().st_mode) == 0o700  # nobody else can make a file in it
    staged = staging / "new.mcap"
    staged.write_bytes(b"ours")
    link_into_place(staged, tmp_path / "new.mcap")
    assert (tmp_path / "new.mcap").read_bytes() == b"ours"
    (tmp_path / "taken.mcap").write_bytes(b"theirs")
    with pytest.raises(BagExistsError, match=r"taken\.mcap: already exists; refusing to overwrite"):
        link_into_place(staged, tmp_path / "taken.mcap")
    assert (tmp_path / "taken.mcap").read_bytes() == b"theirs"


def test_a_staging_directory_for_a_bag_directory_has_mkdirs_mode(tmp_path: Path) -> None:
    mask = os.umask(0o027)
    try:
        staging = staging_directory(tmp_path / "bag", mode_of_mkdir=True)
    finally:
        os.umask(mask)
    assert stat.S_IMODE(staging.stat().st_mode) == 0o750


def test_a_staging_directory_of_a_long_multibyte_name_fits_name_max(tmp_path: Path) -> None:
    # 62 four-byte characters and ".mcap": 253 bytes, a legal name; its first 64 characters alone
    # with the random part and ".tmp" were 264 bytes (ENAMETOOLONG): the stem is cut as
    # outputs.Temporary cuts it
    name = "\U0001f600" * 62 + ".mcap"
    assert len(os.fsencode(name)) <= 255
    staging = staging_directory(tmp_path / name)
    assert staging.is_dir() and len(os.fsencode(staging.name)) <= 255
