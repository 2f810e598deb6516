"""The numba cache of erti's kernels is dropped when any of erti's sources changes."""

from __future__ import annotations

import hashlib

from erti._numba_cache import STAMP_NAME, invalidate_stale_cache, source_digest


def _package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "inference" / "__pycache__").mkdir(parents=True)
    (pkg / "__pycache__").mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "inference" / "b.py").write_text("y = 2\n")
    return pkg


def _cache_files(pkg):
    for name in ("run-1.py311.nbi", "run-1.py311.1.nbc"):
        (pkg / "inference" / "__pycache__" / name).write_bytes(b"cached")
    return sorted(p.name for p in pkg.rglob("*.nb?"))


def test_digest_is_sha256_of_paths_and_contents(tmp_path):
    pkg = _package(tmp_path)
    want = hashlib.sha256()
    for rel, text in (("a.py", "x = 1\n"), ("inference/b.py", "y = 2\n")):
        want.update(rel.encode() + b"\0" + text.encode())
    assert source_digest(pkg) == want.hexdigest()


def test_cache_kept_while_sources_unchanged_and_dropped_when_one_changes(tmp_path):
    pkg = _package(tmp_path)
    assert len(_cache_files(pkg)) == 2
    assert invalidate_stale_cache(pkg) == 2  # no stamp yet: the cache's origin is unknown
    assert (pkg / "__pycache__" / STAMP_NAME).read_text().strip() == source_digest(pkg)
    _cache_files(pkg)
    assert invalidate_stale_cache(pkg) == 0  # same sources: the cache stays
    assert len(list(pkg.rglob("*.nb?"))) == 2
    (pkg / "inference" / "b.py").write_text("y = 3\n")  # a kernel in another file edited
    assert invalidate_stale_cache(pkg) == 2
    assert list(pkg.rglob("*.nb?")) == []


def test_cache_kept_where_the_stamp_cannot_be_written(tmp_path):
    """Deleting without a stamp would recompile at every import: keep the cache instead."""
    pkg = _package(tmp_path)
    _cache_files(pkg)
    (pkg / "__pycache__").rmdir()
    (pkg / "__pycache__").write_text("not a folder")  # the stamp cannot be written
    assert invalidate_stale_cache(pkg) == 0
    assert len(list(pkg.rglob("*.nb?"))) == 2
