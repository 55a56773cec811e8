"""Atomic writes: the file appears whole, with the permissions a plain ``open()`` gives it.
Reading: errors name the file and what it is."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from sorter_gui.fileio import (
    atomic_write_bytes,
    atomic_write_text,
    is_image_file,
    read_text,
    read_text_if_exists,
)


def mode_of(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_a_new_file_gets_the_umask_mode_an_old_one_keeps_its_own(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        new = atomic_write_text(tmp_path / "a.toml", "x = 1\n")
        assert mode_of(new) == 0o640  # 0o666 less the umask, not mkstemp's 0o600
        assert new.read_text() == "x = 1\n"
        os.chmod(new, 0o604)
        atomic_write_bytes(new, b"x = 2\n")
        assert mode_of(new) == 0o604 and new.read_bytes() == b"x = 2\n"
        secret = atomic_write_text(tmp_path / "pin.json", "{}", mode=0o600)
        assert mode_of(secret) == 0o600
    finally:
        os.umask(old)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


class _NamedError(ValueError):
    pass


def test_reading_names_the_file_and_what_it_is(tmp_path: Path) -> None:
    good = atomic_write_text(tmp_path / "a.toml", "x = 1\n")
    assert read_text(good, "configuration file", _NamedError) == "x = 1\n"
    missing = tmp_path / "gone.toml"
    with pytest.raises(_NamedError, match=r"gone\.toml: configuration file not found$"):
        read_text(missing, "configuration file", _NamedError)
    assert read_text_if_exists(missing, "configuration file", _NamedError) is None
    (tmp_path / "bad.toml").write_bytes(b"\xff\xfe x")
    with pytest.raises(_NamedError, match=r"bad\.toml: cannot read configuration file: not UTF-8"):
        read_text(tmp_path / "bad.toml", "configuration file", _NamedError)
    with pytest.raises(_NamedError, match=r": cannot read label file: "):
        read_text_if_exists(tmp_path, "label file", _NamedError)  # a folder


def test_image_files_are_told_by_suffix_in_any_case() -> None:
    assert is_image_file("a/b.PNG") and is_image_file("c.webp") and is_image_file("d.pgm")
    assert not is_image_file("e.json") and not is_image_file("f")
