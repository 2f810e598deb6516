"""The 2020 measurements by name: ``erti2020:staircase_30s``, found locally or fetched.

The 2020 release (Rapp et al., Nature Communications 11, 5929, 2020) lives in the
authors' public repository, Computational-Periscopy/ERTI on GitHub, folder ``data/``.
erti ships the SHA-256 of every file (``erti/erti2020.sha256``, the release's
``SHA256SUMS``) and resolves a name ``erti2020:<stem>`` to a local file, in this order:

1. the data folder ``$ERTI_DATA`` if that variable is set (then only it), else the
   checkout's sibling folder ``../shared/data/erti2020`` (relative to the working
   directory, then to this source tree), as the tests and studies use it;
2. the download cache (``$ERTI_DATA_CACHE``, default the user cache folder
   ``~/.cache/erti`` on Linux), downloading the file there with :mod:`pooch` if needed.

A local or cached file whose SHA-256 does not match the registry is never used: a local
one is passed over, a cached one is downloaded again (pooch downloads to a temporary
file and moves it into place only after the checksum matched, so an interrupted or
corrupted download never lands in the cache). The download URL is
``BASE_URL + file name``; ``$ERTI_DATA_URL`` replaces ``BASE_URL`` (a mirror, a test
server).
"""

from __future__ import annotations

import fnmatch
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from erti.errors import ErtiError
from erti.io.files import file_sha256

__all__ = [
    "BASE_URL",
    "COLLECTION",
    "DatasetStatus",
    "cache_dir",
    "dataset_names",
    "expand_names",
    "fetch",
    "file_sha256",
    "is_dataset_name",
    "local_path",
    "registry",
    "resolve",
    "status",
]

#: Prefix of dataset names: ``erti2020:staircase_30s``.
COLLECTION = "erti2020"

#: Where the 2020 files are downloaded from (the authors' repository, default branch);
#: ``$ERTI_DATA_URL`` overrides it.
BASE_URL = "https://raw.githubusercontent.com/Computational-Periscopy/ERTI/HEAD/data/"

_REGISTRY_RESOURCE = "erti2020.sha256"
_DOWNLOAD_TIMEOUT_S = 30.0


def registry() -> dict[str, str]:
    """File name -> SHA-256 (hex) of every file of the 2020 release erti knows."""
    text = resources.files("erti").joinpath(_REGISTRY_RESOURCE).read_text(encoding="utf-8")
    out = {}
    for line in text.splitlines():
        if line.strip():
            digest, name = line.split(maxsplit=1)
            out[name.strip()] = digest.lower()
    return out


def dataset_names() -> list[str]:
    """Every dataset name, ``erti2020:<stem>``, sorted."""
    return sorted(f"{COLLECTION}:{Path(n).stem}" for n in registry())


def is_dataset_name(text: object) -> bool:
    """Whether ``text`` is written as a dataset name (``erti2020:...``), known or not."""
    return isinstance(text, str) and text.startswith(COLLECTION + ":")


def _file_name(name: str) -> str:
    """The registry file name of a dataset name; ``ErtiError`` if unknown."""
    stem = name[len(COLLECTION) + 1 :] if is_dataset_name(name) else name
    reg = registry()
    for candidate in (stem, stem + ".mat"):
        if candidate in reg:
            return candidate
    raise ErtiError(
        f"unknown dataset {name!r} (erti data list shows the {len(reg)} known; "
        f"e.g. {COLLECTION}:staircase_30s)"
    )


def expand_names(pattern: str) -> list[str]:
    """Dataset names matching ``pattern`` (``erti2020:*_30s``; shell wildcards), sorted."""
    return [n for n in dataset_names() if fnmatch.fnmatchcase(n, pattern)]


def _local_dirs() -> list[Path]:
    env = os.environ.get("ERTI_DATA")
    if env:
        return [Path(env)]
    here = Path(__file__).resolve().parents[2]  # the checkout, for a source install
    dirs = [Path.cwd().parent / "shared" / "data" / COLLECTION]
    dirs.append(here.parent / "shared" / "data" / COLLECTION)
    return list(dict.fromkeys(d.resolve() for d in dirs))


def cache_dir() -> Path:
    """The download cache folder (``$ERTI_DATA_CACHE`` or the user cache's ``erti``)."""
    env = os.environ.get("ERTI_DATA_CACHE")
    if env:
        return Path(env)
    import pooch

    return Path(pooch.os_cache("erti"))


def _base_url() -> str:
    url = os.environ.get("ERTI_DATA_URL") or BASE_URL
    return url if url.endswith("/") else url + "/"


def local_path(name: str) -> Path | None:
    """A local copy with the right checksum ($ERTI_DATA or ../shared), or ``None``."""
    fname = _file_name(name)
    want = registry()[fname]
    for folder in _local_dirs():
        candidate = folder / fname
        if candidate.is_file() and file_sha256(candidate) == want:
            return candidate
    return None


@dataclass(frozen=True)
class DatasetStatus:
    """Where a dataset is: ``state`` is ``"local"``, ``"cached"``, ``"corrupt"``
    (a cached file with the wrong checksum, to be downloaded again) or ``"missing"``."""

    name: str
    file: str
    sha256: str
    state: str
    path: Path | None


def status(name: str) -> DatasetStatus:
    """The :class:`DatasetStatus` of one dataset (no download)."""
    fname = _file_name(name)
    want = registry()[fname]
    full = f"{COLLECTION}:{Path(fname).stem}"
    local = local_path(name)
    if local is not None:
        return DatasetStatus(full, fname, want, "local", local)
    cached = cache_dir() / fname
    if cached.is_file():
        ok = file_sha256(cached) == want
        return DatasetStatus(full, fname, want, "cached" if ok else "corrupt", cached)
    return DatasetStatus(full, fname, want, "missing", None)


def fetch(name: str, *, progressbar: bool = False) -> Path:
    """Download a dataset into the cache (if not there with the right checksum).

    Returns
    -------
    Path
        The cached file, whose SHA-256 matches the registry.

    Raises
    ------
    ErtiError
        Unknown name, unreachable server, HTTP error, or a download whose checksum does
        not match (the bad download is discarded).
    """
    fname = _file_name(name)
    try:
        import pooch
        import requests
    except ImportError:
        raise ErtiError("downloading the 2020 data needs pooch: pip install 'erti[data]'") from None
    pooch.get_logger().setLevel("WARNING")
    store = pooch.create(
        path=cache_dir(),
        base_url=_base_url(),
        registry={k: f"sha256:{v}" for k, v in registry().items()},
        retry_if_failed=1,
    )
    downloader = pooch.HTTPDownloader(progressbar=progressbar, timeout=_DOWNLOAD_TIMEOUT_S)
    url = _base_url() + fname
    try:
        path = store.fetch(fname, downloader=downloader)
    except requests.HTTPError as exc:
        code = exc.response.status_code if exc.response is not None else "?"
        raise ErtiError(f"{name}: download from {url} failed (HTTP {code})") from None
    except requests.RequestException as exc:
        raise ErtiError(f"{name}: download from {url} failed ({type(exc).__name__})") from None
    except ValueError as exc:  # pooch's checksum mismatch
        if "hash" not in str(exc).lower():
            raise
        raise ErtiError(
            f"{name}: the file downloaded from {url} has the wrong SHA-256 "
            "(corrupted or changed upstream); it was discarded"
        ) from None
    except OSError as exc:
        raise ErtiError(f"{name}: cannot write the cache {cache_dir()}: {exc}") from None
    return Path(path)


def resolve(name: str) -> Path:
    """A readable local file for a dataset name: a checked local copy, else the cache
    (downloading it if needed). See the module docstring for the order."""
    local = local_path(name)
    return local if local is not None else fetch(name)
