"""walker_analysis.bag.staging: a staged file or directory is put in place only where nothing is,
and staging directories are private (or as mkdir makes them, for a directory renamed into place)."""

from __future__ import annotations

import ctypes
import errno
import os
import stat
from pathlib import Path

import pytest

import walker_analysis.bag.staging as staging_module
from walker_analysis.bag.errors import BagExistsError
from walker_analysis.bag.staging import link_into_place, rename_no_replace, staging_directory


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


def _tree(tmp_path: Path) -> Path:
    source = tmp_path / "staged"
    source.mkdir()
    (source / "run_0.mcap").write_bytes(b"ours")
    return source


@pytest.mark.parametrize("renameat2", ["kernel", "no RENAME_NOREPLACE"])
def test_rename_no_replace_never_replaces_an_empty_directory_or_a_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, renameat2: str
) -> None:
    # rename(2) replaces an empty directory silently: a recovered bag directory renamed into place
    # would have taken the name of one made there meanwhile
    if renameat2 == "kernel":
        assert staging_module._renameat2 is not None, "glibc's renameat2 not found"
    else:  # a filesystem without the flag (EINVAL): the rename after one more look

        def no_flag(*args: object) -> int:
            ctypes.set_errno(errno.EINVAL)
            return -1

        monkeypatch.setattr(staging_module, "_renameat2", no_flag)
    source = _tree(tmp_path)
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_bytes(b"theirs")
    for taken in ("empty", "file"):
        with pytest.raises(BagExistsError, match=rf"{taken}: already exists; refusing to overwrite"):
            rename_no_replace(source, tmp_path / taken)
    assert (tmp_path / "empty").is_dir() and not any((tmp_path / "empty").iterdir())
    assert (tmp_path / "file").read_bytes() == b"theirs"
    rename_no_replace(source, tmp_path / "bag")
    assert (tmp_path / "bag" / "run_0.mcap").read_bytes() == b"ours" and not source.exists()


def test_rename_no_replace_reports_other_failures_with_both_names(tmp_path: Path) -> None:
    source = _tree(tmp_path)
    target = tmp_path / "missing" / "bag"  # no such parent
    with pytest.raises(OSError) as caught:
        rename_no_replace(source, target)
    assert caught.value.errno == errno.ENOENT and not isinstance(caught.value, BagExistsError)
    assert caught.value.filename == str(source) and caught.value.filename2 == str(target)
    assert source.is_dir()
