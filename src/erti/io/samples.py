"""The posterior-samples file (``erti reconstruct --samples OUT.h5``), format ``erti-samples``.

Layout (version 1), one group per chain ``chain_<c>``:

* ``offsets`` (num_samples + 1,) int64: sample ``s``'s facets are rows
  ``offsets[s]:offsets[s+1]``;
* ``wedge`` (num_rows,): wedge index of each facet row (original numbering);
* ``facets`` (num_rows, 4): ``distance_m, height_m, albedo, orientation_rad`` (attribute
  ``columns``), heights capped at the sample's ceiling;
* ``log_posterior``, ``num_facets`` (num_samples,), ``ceiling`` (num_samples, 2): height (m)
  and albedo.

This module holds the file side only, on plain arrays (:class:`ChainSamples`); building
them from the sampler's chains is :func:`erti.inference.samples.write_samples`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from erti.errors import ErtiError
from erti.io.atomic import atomic_path
from erti.io.files import check_input_file
from erti.limits import check_memory

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "ChainSamples", "read_samples", "write_samples_file"]

FORMAT_NAME = "erti-samples"
FORMAT_VERSION = 1
_FRAME = "origin at the edge base; occluding wall along +x at y=0; z up"


@dataclass(frozen=True, eq=False)
class ChainSamples:
    """The post-burn-in samples of one chain, as stored (shapes in the module docstring)."""

    offsets: np.ndarray
    wedge: np.ndarray
    facets: np.ndarray
    log_posterior: np.ndarray
    num_facets: np.ndarray
    ceiling: np.ndarray


def write_samples_file(path: str | os.PathLike, chains: list[ChainSamples]) -> None:
    """Write the chains' samples atomically.

    Raises
    ------
    ErtiError
        If the destination cannot be written.
    """
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = FORMAT_NAME
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["frame"] = _FRAME
        for c, ch in enumerate(chains):
            g = f.create_group(f"chain_{c}")
            g.create_dataset("offsets", data=np.asarray(ch.offsets, dtype=np.int64))
            g.create_dataset("wedge", data=ch.wedge, compression="gzip")
            ds = g.create_dataset("facets", data=ch.facets, compression="gzip")
            ds.attrs["columns"] = "distance_m, height_m, albedo, orientation_rad"
            g.create_dataset("log_posterior", data=ch.log_posterior)
            g.create_dataset("num_facets", data=ch.num_facets)
            ds = g.create_dataset("ceiling", data=ch.ceiling)
            ds.attrs["columns"] = "height_m, albedo"


def read_samples(path: str | os.PathLike) -> list[ChainSamples]:
    """Read a samples file written by :func:`write_samples_file`.

    Raises
    ------
    ErtiError
        Not a regular file, not HDF5, not ``erti-samples`` version 1, datasets missing,
        of the wrong shape, inconsistent offsets, or larger than the memory budget.
    """
    import h5py

    path = Path(path)
    check_input_file(path, "samples file")
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
            fmt = fmt.decode() if isinstance(fmt, bytes) else fmt
            version = np.asarray(f.attrs.get("format_version"))
            if fmt != FORMAT_NAME or version.dtype.kind not in "iu" or version.size != 1:
                raise ErtiError(f"{path}: not an erti samples file")
            if int(version.reshape(())) != FORMAT_VERSION:
                raise ErtiError(f"{path}: samples format version {version} is not supported")
            chains = []
            # the chains are chain_0 .. chain_{n-1}; other members (the optional ``fit``
            # group of normalised residuals) are not chains
            num_chains = sum(1 for key in f if key.startswith("chain_"))
            for c in range(num_chains):
                name = f"chain_{c}"
                if name not in f or not isinstance(f[name], h5py.Group):
                    raise ErtiError(f"{path}: missing group {name}")
                chains.append(_read_chain(f[name], f"{path}: {name}"))
            return chains
    except ErtiError:
        raise
    except Exception as exc:  # h5py raises OSError/KeyError/... on damaged files
        detail = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise ErtiError(f"{path}: cannot read samples file: {detail}") from None


def _read_chain(g, source: str) -> ChainSamples:
    import h5py

    arrays = {}
    for key, ndim in (("offsets", 1), ("wedge", 1), ("facets", 2), ("log_posterior", 1),
                      ("num_facets", 1), ("ceiling", 2)):  # fmt: skip
        link = g.get(key, getlink=True)
        if not isinstance(link, h5py.HardLink) or not isinstance(g[key], h5py.Dataset):
            raise ErtiError(f"{source}: missing dataset {key!r}")
        ds = g[key]
        if len(ds.shape) != ndim or ds.dtype.kind not in "iuf":
            raise ErtiError(f"{source}: {key} must be a {ndim}-D numeric array")
        check_memory(float(np.prod([float(n) for n in ds.shape])) * 8, key, source)
        arrays[key] = np.asarray(ds[()])
    off = arrays["offsets"]
    n = off.size - 1
    rows = arrays["facets"].shape[0]
    if (
        n < 0
        or off[0] != 0
        or np.any(np.diff(off) < 0)
        or off[-1] != rows
        or arrays["facets"].shape[1] != 4
        or arrays["wedge"].shape != (rows,)
        or any(arrays[k].shape[0] != n for k in ("log_posterior", "num_facets", "ceiling"))
        or arrays["ceiling"].shape[1] != 2
    ):
        raise ErtiError(f"{source}: inconsistent sample arrays (offsets, rows, samples)")
    return ChainSamples(**arrays)
