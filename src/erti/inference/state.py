"""The sampler's state: a configuration of facets per wedge, the ceiling, cached terms.

A :class:`State` is treated as immutable: an accepted move makes a new one with
:meth:`State.with_wedge` or :meth:`State.with_ceiling`, which copy only what changes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["State"]


class State(NamedTuple):
    """One point of the chain.

    Attributes
    ----------
    F : ndarray of shape (num_wedges, capacity, 4)
        Facet rows ``[t, a, h, o]`` per wedge (grid cell, log albedo, log height,
        transformed orientation; see :mod:`erti.inference.prior`); rows beyond ``n[k]``
        are unused.
    n : ndarray of shape (num_wedges,), int64
        Facets per wedge.
    ceiling_height_m, ceiling_albedo : float
    loglik : ndarray of shape (num_wedges,)
        Cached log-likelihood of each wedge.
    log_prior : float
        Cached full log prior of the facets (point process and marks), without the ceiling.
    """

    F: np.ndarray
    n: np.ndarray
    ceiling_height_m: float
    ceiling_albedo: float
    loglik: np.ndarray
    log_prior: float

    @property
    def num_facets(self) -> int:
        """Total number of facets."""
        return int(self.n.sum())

    def wedge_rows(self, k: int) -> np.ndarray:
        """ndarray of shape (n[k], 4): wedge ``k``'s facet rows (a view)."""
        return self.F[k, : self.n[k]]

    def with_wedge(self, k: int, rows: np.ndarray, loglik_k: float, d_log_prior: float) -> State:
        """A new state with wedge ``k``'s facets replaced by ``rows`` (m, 4)."""
        F = self.F.copy()
        n = self.n.copy()
        m = rows.shape[0]
        F[k, :m] = rows
        n[k] = m
        loglik = self.loglik.copy()
        loglik[k] = loglik_k
        return self._replace(F=F, n=n, loglik=loglik, log_prior=self.log_prior + d_log_prior)

    def with_ceiling(self, height_m: float, albedo: float, loglik: np.ndarray) -> State:
        """A new state with the ceiling changed and every wedge's log-likelihood updated."""
        return self._replace(
            ceiling_height_m=height_m, ceiling_albedo=albedo, loglik=np.array(loglik, dtype=float)
        )
