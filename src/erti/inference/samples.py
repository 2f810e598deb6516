"""Posterior samples as HDF5 (``erti reconstruct --samples OUT.h5``).

The file format (``erti-samples``, version 1) and its reader are in
:mod:`erti.io.samples`; this module turns the sampler's chains into its arrays.
"""

from __future__ import annotations

import os

import numpy as np

from erti.inference.posterior import Posterior
from erti.inference.sampler import ChainResult
from erti.inference.transforms import physical_rows
from erti.io.samples import ChainSamples, write_samples_file

__all__ = ["write_samples"]


def write_samples(
    path: str | os.PathLike, chains: list[ChainResult], post: Posterior, wedge_offset: int = 0
) -> None:
    """Write the chains' post-burn-in samples of the fine level atomically."""
    chain_arrays = []
    for ch in chains:
        counts = [len(idx) for idx, _ in ch.samples]
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        wedge = (
            np.concatenate([idx for idx, _ in ch.samples]) if ch.samples else np.zeros(0, np.int64)
        )
        rows = [
            physical_rows(r, post.grid, float(ch.trace_ceiling[s, 0]))
            for s, (_, r) in enumerate(ch.samples)
        ]
        chain_arrays.append(
            ChainSamples(
                offsets=offsets,
                wedge=post.data.wedge_index[wedge] + wedge_offset,
                facets=np.concatenate(rows) if rows else np.zeros((0, 4)),
                log_posterior=ch.trace_log_posterior,
                num_facets=ch.trace_num_facets,
                ceiling=ch.trace_ceiling,
            )
        )
    write_samples_file(path, chain_arrays)
