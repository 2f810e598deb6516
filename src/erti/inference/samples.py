"""Posterior samples as HDF5 (``erti reconstruct --samples OUT.h5``).

Layout (format ``erti-samples``, version 1), one group per chain ``chain_<c>``:

* ``offsets`` (num_samples + 1,): sample ``s``'s facets are rows ``offsets[s]:offsets[s+1]``;
* ``wedge`` (num_rows,): wedge index of each facet row (original numbering);
* ``facets`` (num_rows, 4): ``distance_m, height_m, albedo, orientation_rad`` (attribute
  ``columns``), heights capped at the sample's ceiling;
* ``log_posterior``, ``num_facets`` (num_samples,), ``ceiling`` (num_samples, 2): height (m)
  and albedo.

and a group ``fit`` (version 2) with the goodness of fit of the reported state (the
post-processed MAP; :meth:`erti.inference.posterior.Posterior.fit_statistics`):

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
from erti.inference.summary import physical_rows
from erti.io.atomic import atomic_path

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
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = "erti-samples"
        f.attrs["format_version"] = 2 if state is not None else 1
        if state is not None:
            fit = post.fit_statistics(state)
            d = post.data
            g = f.create_group("fit")
            g.create_dataset("residuals", data=fit.residuals.astype(np.float32), compression="gzip")
            g.create_dataset("wedge", data=d.wedge_index + wedge_offset)
            g.create_dataset("chi2", data=fit.chi2)
            g.create_dataset("dof", data=fit.dof)
            g.create_dataset(
                "range_m",
                data=0.5
                * SPEED_OF_LIGHT_M_PER_S
                * (d.first_bin_s + (np.arange(d.num_bins) + 0.5) * d.bin_width_s),
            )
            g.attrs["chi2_per_dof"] = fit.overall
        f.attrs["frame"] = "origin at the edge base; occluding wall along +x at y=0; z up"
        for c, ch in enumerate(chains):
            g = f.create_group(f"chain_{c}")
            counts = [len(idx) for idx, _ in ch.samples]
            offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            wedge = (
                np.concatenate([idx for idx, _ in ch.samples])
                if ch.samples
                else np.zeros(0, np.int64)
            )
            rows = []
            for s, (_, r) in enumerate(ch.samples):
                rows.append(physical_rows(r, post, float(ch.trace_ceiling[s, 0])))
            facets = np.concatenate(rows) if rows else np.zeros((0, 4))
            g.create_dataset("offsets", data=offsets)
            g.create_dataset(
                "wedge", data=post.data.wedge_index[wedge] + wedge_offset, compression="gzip"
            )
            ds = g.create_dataset("facets", data=facets, compression="gzip")
            ds.attrs["columns"] = "distance_m, height_m, albedo, orientation_rad"
            g.create_dataset("log_posterior", data=ch.trace_log_posterior)
            g.create_dataset("num_facets", data=ch.trace_num_facets)
            ds = g.create_dataset("ceiling", data=ch.trace_ceiling)
            ds.attrs["columns"] = "height_m, albedo"
