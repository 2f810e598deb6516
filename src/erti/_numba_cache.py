"""Keep numba's on-disk cache of erti's kernels in step with erti's source.

numba keys a cached function by its own source file (its modification time and size)
and its argument types only. erti's compiled sampler loop (``run_segment``) inlines the
likelihood and the move kernels from other files, so after an edit of, say,
``inference/moves/birth_death.py`` alone, the cache would still hand out the loop compiled
with the old kernel. :func:`invalidate_stale_cache` therefore keeps a SHA-256 of all of
erti's Python sources next to the cache and, when it changes, deletes the package's
cached functions (``*.nbi`` index and ``*.nbc`` data files in its ``__pycache__``
folders), so that they are compiled again from the current source. A fresh install
never has a stale cache; this is for editable installs, where sources change.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

__all__ = ["STAMP_NAME", "invalidate_stale_cache", "source_digest"]

#: Name of the stamp file (in the package's top ``__pycache__`` folder).
STAMP_NAME = "erti-sources.sha256"


def source_digest(package_dir: Path) -> str:
    """SHA-256 over the relative paths and contents of every ``*.py`` below ``package_dir``."""
    h = hashlib.sha256()
    for path in sorted(package_dir.rglob("*.py")):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def invalidate_stale_cache(package_dir: Path | None = None) -> int:
    """Delete the package's numba cache files if its sources changed since they were made.

    Parameters
    ----------
    package_dir : Path, optional
        The package's folder (default: erti's own).

    Returns
    -------
    int
        Number of cache files deleted (0 when the sources are unchanged, or the cache
        folder cannot be written, e.g. a read-only install: numba then keeps its cache
        elsewhere, keyed by file times a reinstall changes).
    """
    root = Path(__file__).resolve().parent if package_dir is None else Path(package_dir)
    stamp = root / "__pycache__" / STAMP_NAME
    try:
        digest = source_digest(root)
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return 0
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_suffix(".tmp")
        tmp.write_text(digest + "\n")  # first: where the stamp cannot be kept, keep the cache
        removed = 0
        for pattern in ("__pycache__/*.nbi", "__pycache__/*.nbc"):
            for f in root.rglob(pattern):
                f.unlink(missing_ok=True)
                removed += 1
        tmp.replace(stamp)
        return removed
    except OSError:
        return 0
