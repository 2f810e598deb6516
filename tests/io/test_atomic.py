"""The atomic write keeps what ``cp`` keeps: mode, symlinks, read-only targets."""

from __future__ import annotations

import os
import stat

import pytest

from erti.errors import ErtiError
from erti.io.atomic import atomic_path


def _write(path, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_existing_mode_is_kept(tmp_path):
    target = tmp_path / "private.json"
    target.write_text("old")
    target.chmod(0o600)
    _write(target, "new")
    assert target.read_text() == "new"
    assert _mode(target) == 0o600


def test_new_file_follows_the_umask(tmp_path):
    umask = os.umask(0o027)
    try:
        _write(tmp_path / "new.json", "x")
    finally:
        os.umask(umask)
    assert _mode(tmp_path / "new.json") == 0o640


def test_symlink_is_written_through(tmp_path):
    real = tmp_path / "data" / "result.json"
    real.parent.mkdir()
    real.write_text("old")
    real.chmod(0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    _write(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_text() == "new" and _mode(real) == 0o640
    assert sorted(p.name for p in real.parent.iterdir()) == ["result.json"]


def test_read_only_target_is_refused(tmp_path):
    target = tmp_path / "keep.json"
    target.write_text("precious")
    target.chmod(0o444)
    with pytest.raises(ErtiError, match="keep.json: is read-only; not replaced"):
        _write(target, "new")
    assert target.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.json"]


def test_directory_and_fifo_targets_are_refused(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(ErtiError, match="is a directory"):
        _write(tmp_path / "d", "x")
    os.mkfifo(tmp_path / "p")
    with pytest.raises(ErtiError, match="not a regular file"):
        _write(tmp_path / "p", "x")


def test_failure_leaves_the_target_and_no_temporary(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
