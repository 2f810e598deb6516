"""From chains to a result: MAP post-processing, per-facet posterior statistics, R-hat.

* **Post-processing** of the MAP configuration (docs/inference.md, section 6): heights are
  capped at the ceiling (already in the forward model's parameter map); facets shorter
  than ``min_height_m`` or whose removal lowers their wedge's log-likelihood by less than
  ``min_delta_loglik`` are removed; a facet whose orientation sign the posterior leaves
  undecided takes the sign that brings its normal closest to its neighbours'.
* **Uncertainty**: for each retained MAP facet, the posterior samples (all chains,
  after burn-in) are searched for a facet in the same wedge within ``match_radius_m``;
  the fraction of samples with one is its existence probability, and the matched
  facets' physical parameters give its posterior mean and standard deviation.
* **Chain agreement**: split R-hat (Gelman et al., Bayesian Data Analysis, 3rd ed.,
  eq. 11.4) of scalar summaries across chains.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from erti.inference.posterior import Posterior
from erti.inference.sampler import ChainResult
from erti.inference.state import State
from erti.inference.transforms import physical_rows as _physical_rows
from erti.inference.transforms import transformed_rows

__all__ = [
    "FacetStatistics",
    "coherent_estimates",
    "facet_statistics",
    "physical_rows",
    "postprocess_map",
    "split_rhat",
    "to_transformed",
]


class FacetStatistics(NamedTuple):
    """Posterior statistics of one MAP facet (physical rows ``[distance_m, height_m,
    albedo, orientation_rad]``).

    Attributes
    ----------
    wedge : int
        Wedge index in the level's numbering.
    map : ndarray of shape (4,)
        The post-processed MAP facet.
    mean, std : ndarray of shape (4,)
        Posterior mean and std over the matched samples (orientation: of its magnitude,
        the mean carrying the MAP's sign).
    existence : float
        Fraction of samples with a matched facet.
    sign_fraction : float
        Fraction of matched samples with a positive orientation.
    matched : tuple of ndarray
        Per chain, the matched facets' physical rows at each record (NaN where a record
        has none), shape (num_records, 4): the per-facet traces for R-hat and ESS.
    reaches_ceiling : float
        Fraction of the matched samples whose facet reaches that sample's ceiling (its
        height ``exp(h)`` at least the ceiling height, where the model caps it); NaN
        without matched samples.
    """

    wedge: int
    map: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    existence: float
    sign_fraction: float
    matched: tuple = ()
    reaches_ceiling: float = math.nan


def physical_rows(rows: np.ndarray, post: Posterior, ceiling_height_m) -> np.ndarray:
    """:func:`erti.inference.transforms.physical_rows` on ``post``'s range grid."""
    return _physical_rows(rows, post.grid, ceiling_height_m)


def split_rhat(chains: list[np.ndarray]) -> float:
    """Split R-hat of a scalar across chains (BDA3 eq. 11.4); 1 means agreement.

    Each chain is cut in two halves, so a single chain is compared with itself.
    Returns NaN if there are fewer than 4 draws per chain or no variance at all.
    """
    halves = []
    for c in chains:
        c = np.asarray(c, float)
        n = c.size // 2
        if n < 2:
            return math.nan
        halves += [c[:n], c[n : 2 * n]]
    x = np.array(halves)
    n = x.shape[1]
    w = x.var(axis=1, ddof=1).mean()
    b = n * x.mean(axis=1).var(ddof=1)
    if w <= 0:
        return 1.0 if b <= 0 else math.inf
    var_plus = (n - 1) / n * w + b / n
    return float(math.sqrt(var_plus / w))


def postprocess_map(
    state: State, post: Posterior, *, min_height_m: float, min_delta_loglik: float
) -> State:
    """Remove negligible facets from a MAP state (see the module docstring)."""
    for k in range(post.data.num_wedges):
        while True:
            rows = state.wedge_rows(k)
            if rows.shape[0] == 0:
                break
            phys = physical_rows(rows, post, state.ceiling_height_m)
            full = state.loglik[k]
            worst, worst_gain = -1, math.inf
            for i in range(rows.shape[0]):
                without = np.delete(rows, i, axis=0)
                gain = full - post.wedge_loglik(
                    k, without, state.ceiling_height_m, state.ceiling_albedo
                )
                if phys[i, 1] < min_height_m:
                    gain = -math.inf
                if gain < worst_gain:
                    worst, worst_gain = i, gain
            if worst_gain >= min_delta_loglik:
                break
            without = np.delete(rows, worst, axis=0)
            ll = post.wedge_loglik(k, without, state.ceiling_height_m, state.ceiling_albedo)
            state = state.with_wedge(k, without, ll, 0.0)
    return state


def facet_statistics(
    state: State,
    post: Posterior,
    chains: list[ChainResult],
    *,
    match_radius_m: float,
) -> list[FacetStatistics]:
    """Posterior statistics of each facet of ``state`` (a post-processed MAP), in wedge
    order (see :class:`FacetStatistics`)."""
    samples = [s for ch in chains for s in ch.samples]
    num_samples = len(samples)
    chain_of_sample = np.concatenate(
        [np.full(len(ch.samples), c, np.int64) for c, ch in enumerate(chains)] or [np.zeros(0)]
    ).astype(np.int64)
    record_of_sample = np.concatenate(
        [np.arange(len(ch.samples)) for ch in chains] or [np.zeros(0)]
    ).astype(np.int64)
    d = post.data
    radius_cells = match_radius_m / d.range_step_m
    # all sampled facets as flat arrays: sample index, wedge, transformed row
    if num_samples:
        sample_of = np.concatenate([np.full(len(idx), s) for s, (idx, _) in enumerate(samples)])
        wedge_of = np.concatenate([idx for idx, _ in samples])
        rows_all = np.concatenate([r for _, r in samples]).reshape(-1, 4)
        ceil_h = np.concatenate([ch.trace_ceiling[:, 0] for ch in chains])
    else:
        sample_of = wedge_of = np.zeros(0, np.int64)
        rows_all, ceil_h = np.zeros((0, 4)), np.zeros(0)
    out = []
    for k in range(d.num_wedges):
        rows = state.wedge_rows(k)
        phys = physical_rows(rows, post, state.ceiling_height_m)
        in_k = wedge_of == k
        s_k, r_k = sample_of[in_k], rows_all[in_k]
        for i in range(rows.shape[0]):
            dist = np.abs(r_k[:, 0] - rows[i, 0])
            # per sample, its facet of wedge k nearest to the MAP facet, if within radius
            order = np.lexsort((dist, s_k))
            first = np.ones(order.size, bool)
            first[1:] = s_k[order][1:] != s_k[order][:-1]
            nearest = order[first]
            nearest = nearest[dist[nearest] <= radius_cells]
            matched = tuple(np.full((len(ch.samples), 4), np.nan) for ch in chains)
            reach = math.nan
            if nearest.size:
                m = physical_rows(r_k[nearest], post, ceil_h[s_k[nearest]])
                reach = float(np.mean(m[:, 1] >= ceil_h[s_k[nearest]]))  # height capped
                sign = float(np.mean(m[:, 3] > 0))
                m[:, 3] = np.abs(m[:, 3])  # the sign is decided below, from the MAP
                mean, std = m.mean(axis=0), m.std(axis=0)
                mean[3] = mean[3] if phys[i, 3] >= 0 else -mean[3]
                sid = s_k[nearest]
                for c in range(len(chains)):
                    mine = chain_of_sample[sid] == c
                    matched[c][record_of_sample[sid[mine]]] = m[mine]
            else:
                mean, std, sign = phys[i].copy(), np.zeros(4), float(phys[i, 3] > 0)
            out.append(
                FacetStatistics(
                    wedge=k,
                    map=phys[i],
                    mean=mean,
                    std=std,
                    existence=nearest.size / max(num_samples, 1),
                    sign_fraction=sign,
                    matched=matched,
                    reaches_ceiling=reach,
                )
            )
    return _harmonise_signs(out, post)


def to_transformed(phys: np.ndarray, post: Posterior) -> np.ndarray:
    """:func:`erti.inference.transforms.transformed_rows` on ``post``'s range grid."""
    return transformed_rows(phys, post.grid)


def coherent_estimates(
    stats: list[FacetStatistics], post: Posterior, state: State, max_loss: float
) -> tuple[list[FacetStatistics], list[int]]:
    """Fall back to the MAP values in wedges where the posterior means do not fit.

    A posterior mean over samples that mix two modes (e.g. a faint facet at two ranges)
    can describe no configuration the data support. For each wedge the log-likelihood of
    its facets at their posterior means is compared with that of the MAP values; where
    it is lower by more than ``max_loss``, the wedge's facets report their MAP values.

    Returns
    -------
    stats : list of FacetStatistics
        A new list, with ``mean = map`` in the fallen-back wedges.
    fallback : list of int
        The wedges where that happened.
    """
    fallback = []
    h, a = state.ceiling_height_m, state.ceiling_albedo
    for k in range(post.data.num_wedges):
        entries = [f for f in stats if f.wedge == k]
        if not entries:
            continue
        ll_mean = post.wedge_loglik(
            k, to_transformed(np.array([f.mean for f in entries]), post), h, a
        )
        ll_map = post.wedge_loglik(
            k, to_transformed(np.array([f.map for f in entries]), post), h, a
        )
        if ll_mean < ll_map - max_loss:
            fallback.append(k)
    out = [f._replace(mean=f.map.copy()) if f.wedge in fallback else f for f in stats]
    return out, fallback


def _harmonise_signs(facets: list[FacetStatistics], post: Posterior) -> list[FacetStatistics]:
    """Undecided orientation signs follow the neighbours' absolute normal direction.

    Returns a new list; facets are visited in order, each judged against its
    neighbours' signs as they stand (earlier changes included).
    """
    bis = post.data.bisectors_rad
    out = list(facets)
    for j, f in enumerate(facets):
        if not 0.25 <= f.sign_fraction <= 0.75 or f.map[3] == 0:
            continue
        k, r, phi = f.wedge, f.map[0], f.map[3]
        neigh = [
            g for g in out if abs(g.wedge - k) == 1 and abs(g.map[0] - r) <= 0.4 and g is not f
        ]
        if not neigh:
            continue
        target = np.mean([bis[g.wedge] + g.map[3] for g in neigh])
        if abs(bis[k] - phi - target) < abs(bis[k] + phi - target):
            new_map, new_mean = f.map.copy(), f.mean.copy()
            new_map[3], new_mean[3] = -phi, -new_mean[3]
            out[j] = f._replace(map=new_map, mean=new_mean)
    return out
