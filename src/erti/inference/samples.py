"""Posterior samples as HDF5 (``erti reconstruct --samples OUT.h5``).

The file format (``erti-samples``, version 1) and its reader are in
:mod:`erti.io.samples`; this module turns the sampler's chains into its arrays.

Given the reported state, the file also holds a group ``fit`` (optional; readers of
version 1 ignore it) with its goodness of fit
(:meth:`erti.inference.posterior.Posterior.fit_statistics`):

* ``residuals`` (num_wedges, num_bins): normalised residuals ``(y - e) / sigma`` with the
  nuisance terms at their posterior mean, 0 outside the gate;
* ``wedge`` (num_wedges,): wedge indices (original numbering); ``chi2``, ``dof``
  (num_wedges,); ``range_m`` (num_bins,): one-way range of each bin centre; attribute
  ``chi2_per_dof`` (overall).
"""

from __future__ import annotations

import os

import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.inference.posterior import Posterior
from erti.inference.sampler import ChainResult
from erti.inference.transforms import physical_rows
from erti.io.atomic import atomic_path
from erti.io.samples import ChainSamples, write_samples_file

__all__ = ["write_samples"]


def write_samples(
    path: str | os.PathLike,
    chains: list[ChainResult],
    post: Posterior,
    wedge_offset: int = 0,
    state=None,
) -> None:
    """Write the chains' post-burn-in samples of the fine level atomically.

    ``state`` (a :class:`~erti.inference.state.State`, optional): the reported state,
    whose normalised residuals go to the ``fit`` group.
    """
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
    if state is None:
        write_samples_file(path, chain_arrays)
        return
    import h5py

    fit = post.fit_statistics(state)
    d = post.data
    with atomic_path(path) as tmp:
        write_samples_file(tmp, chain_arrays)
        with h5py.File(tmp, "a") as f:
            g = f.create_group("fit")
            g.create_dataset("residuals", data=fit.residuals.astype(np.float32), compression="gzip")
            g.create_dataset("wedge", data=d.wedge_index + wedge_offset)
            g.create_dataset("chi2", data=fit.chi2)
            g.create_dataset("dof", data=fit.dof)
            centres_s = d.first_bin_s + (np.arange(d.num_bins) + 0.5) * d.bin_width_s
            g.create_dataset("range_m", data=0.5 * SPEED_OF_LIGHT_M_PER_S * centres_s)
            g.attrs["chi2_per_dof"] = fit.overall
