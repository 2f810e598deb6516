"""Birth and death of a facet: a reverse pair in one class.

Birth: pick a wedge uniformly, a range cell from the wedge's candidate distribution
``q_k`` (matched filter mixed with a uniform floor), and marks from the conditional
prior given the parents in the previous wedge (docs/inference.md, section 4). Death: remove a
facet chosen uniformly among all ``N``. With ``P(birth) = P(death) = 1/2``:

    log ratio(birth x -> x + xi) = log[(1/(N+1))] - log[(1/L) q_k(t) g(m | parents)]

and its negative for the death of ``xi`` from ``x + xi``; marks are drawn in the
transformed coordinates the prior is written in, so the Jacobian is 1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.inference.moves._kernels import (
    birth_marks_mean_std,
    draw_cell,
    locate,
    log_q_birth,
    total_facets,
)
from erti.inference.moves.base import NOT_APPLICABLE, KernelMove

__all__ = ["BirthDeath", "BirthDeathParams", "candidate_distribution"]


class BirthDeathParams(NamedTuple):
    """Parameters of :class:`BirthDeath`.

    Attributes
    ----------
    cdf : ndarray of shape (L, G)
        Cumulative birth-range distribution of each wedge (from ``log_candidates``).
    """

    cdf: np.ndarray


@numba.njit(cache=True)
def birth_death_kernel(params, F, n, scalars, ctx, rng, scratch):
    """Birth (prob 1/2) or death (1/2); kinds ``("birth", "death")``."""
    p, log_candidates, cdf = ctx.prior, ctx.data.log_candidates, params.cdf
    out, buf, mean, std = scratch.out, scratch.buf, scratch.b1, scratch.b2
    L = n.shape[0]
    N = total_facets(n)
    if rng.random() < 0.5:
        k = rng.integers(0, L)
        t = draw_cell(cdf[k], rng.random())
        birth_marks_mean_std(F, n, k, float(t), p, buf, mean, std)
        for i in range(n[k]):
            out[i] = F[k, i]
        m = n[k]
        out[m, 0] = float(t)
        for c in range(3):
            out[m, 1 + c] = mean[c] + std[c] * rng.standard_normal()
        lr = -math.log(N + 1) - log_q_birth(F, n, k, out[m], p, log_candidates, buf, mean, std)
        return k, m + 1, lr, 0
    if N == 0:
        return NOT_APPLICABLE, 0, 0.0, 1
    k, i = locate(n, rng.integers(0, N))
    lr = log_q_birth(F, n, k, F[k, i], p, log_candidates, buf, mean, std) + math.log(N)
    m = 0
    for j in range(n[k]):
        if j != i:
            out[m] = F[k, j]
            m += 1
    return k, m, lr, 1


def candidate_distribution(log_candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative and log birth-range distribution ``q_k`` of each wedge.

    Parameters
    ----------
    log_candidates : ndarray of shape (L, G)
        Unnormalised log weights of the range cells (``LevelData.log_candidates``).

    Returns
    -------
    cdf, log_q : ndarrays of shape (L, G)
        ``cdf[k, -1] == 1``; ``log_q`` normalised (``-inf`` where the weight is 0).
    """
    w = np.exp(np.asarray(log_candidates, dtype=float))
    cdf = np.cumsum(w, axis=1)
    cdf = cdf / cdf[:, -1:]
    with np.errstate(divide="ignore"):
        log_q = np.log(w / w.sum(axis=1, keepdims=True))
    return np.ascontiguousarray(cdf), np.ascontiguousarray(log_q)


class BirthDeath(KernelMove):
    """Add a facet at a candidate range, or remove one."""

    name = "birth_death"
    kinds = ("birth", "death")
    Params = BirthDeathParams
    kernel = birth_death_kernel

    def __init__(self, posterior) -> None:
        self.post = posterior
        self.params = BirthDeathParams(candidate_distribution(posterior.data.log_candidates)[0])

    @property
    def cdf(self) -> np.ndarray:
        """ndarray of shape (L, G): the cumulative birth-range distributions."""
        return self.params.cdf

    @classmethod
    def from_settings(cls, posterior, settings) -> BirthDeath:
        """The move for ``posterior``'s level (no settings of its own)."""
        return cls(posterior)
