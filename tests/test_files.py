"""Files written whole or not at all (atpid.files): what a fault leaves behind."""

import errno

import pytest

import atpid.files
from atpid.files import atomic, write_atomically


def test_a_file_is_written_whole_and_no_temporary_is_left(tmp_path):
    path = tmp_path / "deep" / "table.bin"  # its folder is made
    write_atomically(path, b"first")
    write_atomically(path, b"second")
    assert path.read_bytes() == b"second" and [p.name for p in path.parent.iterdir()] == ["table.bin"]


def test_a_full_disk_leaves_the_old_file_as_it_was(tmp_path, monkeypatch):
    path = tmp_path / "predictor.npz"
    write_atomically(path, b"old")

    def full(name, mode="r", *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(name))

    monkeypatch.setattr(atpid.files, "open", full, raising=False)
    with pytest.raises(OSError, match="No space left"):
        write_atomically(path, b"new")
    assert path.read_bytes() == b"old" and list(tmp_path.iterdir()) == [path]


def test_a_writer_that_raises_midway_renames_nothing(tmp_path):
    path = tmp_path / "rows.parquet"
    with pytest.raises(KeyboardInterrupt), atomic(path) as tmp:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt
    assert not path.exists() and not list(tmp_path.iterdir())
