"""Rank statistics, thinning, uniformity tests and interval coverage (SBC).

Simulation-based calibration (Talts, Betancourt, Simpson, Vehtari, Gelman 2018,
"Validating Bayesian inference algorithms with simulation-based calibration",
arXiv:1804.06788): if ``theta ~ p(theta)``, ``y ~ p(y | theta)`` and ``theta_1..theta_L``
are *independent* draws from ``p(theta | y)``, the rank

    r = #{l : theta_l < theta}                                              (SBC.1)

is uniform on ``{0, ..., L}``. Correlated MCMC draws break this (they cluster, and the
truth tends to fall outside the cluster: a U-shaped histogram even for an exact sampler),
so the draws are first thinned to about the effective sample size (Talts et al., section
5.1). Here every rank is turned into a continuous statistic

    u = (r + V) / (L + 1),   V ~ Uniform(0, 1)                              (SBC.2)

which is exactly Uniform(0, 1) under (SBC.1) whatever ``L`` is, so rooms with different
thinned sample counts can be pooled and tested with one chi-square and one KS test.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import stats

from erti.errors import ErtiError
from erti.inference.diagnostics import ess_bulk

__all__ = [
    "CoverageEstimate",
    "UniformityTest",
    "central_interval",
    "coverage",
    "effective_sample_size",
    "fractional_rank",
    "thin_to_independent",
    "uniformity_test",
]


def effective_sample_size(draws: np.ndarray) -> float:
    """Multi-chain effective sample size of draws, for thinning the ranks.

    The bulk ESS of :func:`erti.inference.diagnostics.ess_bulk` (split, rank-normalised
    chains, Geyer's initial monotone sequence; Vehtari, Gelman, Simpson, Carpenter,
    Buerkner 2021, as ArviZ computes it). Ranks allow draws of ``inf`` (a wedge with no
    facet).

    Parameters
    ----------
    draws : ndarray of shape (num_chains, num_draws)
        MCMC draws, in chain order.

    Returns
    -------
    float
        Estimated number of independent draws, in ``[1, num_chains * num_draws]``;
        NaN if the draws do not vary at all (a chain that never moved carries no
        measurable information).
    """
    x = np.asarray(draws, dtype=float)
    if x.ndim != 2 or x.shape[1] < 4:
        raise ErtiError(f"draws must have shape (num_chains, >= 4), got {x.shape}")
    if np.all(x == x.flat[0]):
        return math.nan
    return float(np.clip(ess_bulk(x), 1.0, x.size))


def thin_to_independent(draws: np.ndarray) -> np.ndarray:
    """Thin each chain to roughly independent draws (Talts et al. 2018, section 5.1).

    Keeps every ``k``-th draw of every chain, ``k = ceil(num_chains * num_draws / ESS)``
    with the ESS of :func:`effective_sample_size`; one draw per chain if the ESS is
    undefined (constant draws).

    Parameters
    ----------
    draws : ndarray of shape (num_chains, num_draws)

    Returns
    -------
    ndarray of shape (num_kept,)
        The kept draws of all chains, concatenated.
    """
    x = np.asarray(draws, dtype=float)
    ess = effective_sample_size(x)
    step = x.shape[1] if math.isnan(ess) else max(1, int(math.ceil(x.size / ess)))
    return x[:, ::step].ravel()


def fractional_rank(
    truth: float, draws: np.ndarray, rng: np.random.Generator | int | None = None
) -> float:
    """The continuous rank statistic ``u`` of eqs. (SBC.1)-(SBC.2).

    Parameters
    ----------
    truth : float
        The true value (may be ``inf``).
    draws : ndarray of shape (L,)
        Independent posterior draws (may contain ``inf``).
    rng : Generator, int or None
        Breaks ties (``draws == truth``) uniformly and draws ``V``.

    Returns
    -------
    float
        In (0, 1); Uniform(0, 1) if the draws come from the exact posterior.
    """
    rng = np.random.default_rng(rng)
    d = np.asarray(draws, dtype=float).ravel()
    if d.size == 0:
        raise ErtiError("fractional_rank needs at least one draw")
    less = int(np.count_nonzero(d < truth))
    ties = int(np.count_nonzero(d == truth))
    r = less + int(rng.integers(0, ties + 1))  # uniform among the tied positions
    return (r + float(rng.uniform())) / (d.size + 1)


class UniformityTest(NamedTuple):
    """Tests of ``u ~ Uniform(0, 1)`` for a set of fractional ranks.

    Attributes
    ----------
    num_ranks, num_bins : int
    bin_counts : ndarray of shape (num_bins,)
        Histogram of the ranks on ``num_bins`` equal bins of (0, 1).
    chi2, chi2_p_value : float
        Pearson chi-square statistic of the bin counts and its p-value
        (``num_bins - 1`` degrees of freedom).
    ks, ks_p_value : float
        Kolmogorov-Smirnov statistic against Uniform(0, 1) and its exact p-value.
    """

    num_ranks: int
    num_bins: int
    bin_counts: np.ndarray
    chi2: float
    chi2_p_value: float
    ks: float
    ks_p_value: float


def uniformity_test(ranks: np.ndarray, num_bins: int | None = None) -> UniformityTest:
    """Chi-square on binned ranks and KS of fractional ranks against Uniform(0, 1).

    Parameters
    ----------
    ranks : ndarray of shape (num_ranks,)
        Fractional ranks in (0, 1) from :func:`fractional_rank`, *independent* of each
        other (one per simulated scene and quantity).
    num_bins : int, optional
        Default: ``min(20, num_ranks // 5)`` (at least 2), so that every bin expects at
        least five ranks.

    Returns
    -------
    UniformityTest
    """
    u = np.asarray(ranks, dtype=float).ravel()
    if u.size < 2 or np.any((u <= 0) | (u >= 1)):
        raise ErtiError("need at least two ranks, all in (0, 1)")
    b = num_bins if num_bins is not None else max(2, min(20, u.size // 5))
    counts = np.histogram(u, bins=b, range=(0.0, 1.0))[0]
    chi2, p_chi2 = stats.chisquare(counts)
    ks = stats.kstest(u, "uniform", method="exact")
    return UniformityTest(
        num_ranks=int(u.size),
        num_bins=int(b),
        bin_counts=counts,
        chi2=float(chi2),
        chi2_p_value=float(p_chi2),
        ks=float(ks.statistic),
        ks_p_value=float(ks.pvalue),
    )


def central_interval(draws: np.ndarray, level: float) -> tuple[float, float]:
    """Equal-tailed posterior interval of probability ``level`` from draws.

    Uses the empirical quantiles without interpolation (``inverted_cdf``), so draws
    equal to ``inf`` give an infinite upper end rather than NaN.

    Returns
    -------
    (lower, upper) : tuple of float
    """
    d = np.asarray(draws, dtype=float).ravel()
    if not 0 < level < 1:
        raise ErtiError(f"level must lie in (0, 1), got {level}")
    lo = float(np.quantile(d, 0.5 * (1.0 - level), method="inverted_cdf"))
    hi = float(np.quantile(d, 0.5 * (1.0 + level), method="inverted_cdf"))
    return lo, hi


class CoverageEstimate(NamedTuple):
    """Fraction of intervals that contain the truth.

    Attributes
    ----------
    level : float
        Nominal probability of the intervals.
    num_intervals, num_covered : int
    fraction : float
        ``num_covered / num_intervals``.
    std_error : float
        Binomial standard error at the nominal level, ``sqrt(level (1 - level) / n)``.
    p_value : float
        Two-sided exact binomial test of ``fraction == level``.
    """

    level: float
    num_intervals: int
    num_covered: int
    fraction: float
    std_error: float
    p_value: float


def coverage(covered: np.ndarray, level: float) -> CoverageEstimate:
    """Coverage of a set of independent intervals of nominal probability ``level``."""
    c = np.asarray(covered, dtype=bool).ravel()
    n, k = int(c.size), int(c.sum())
    if n == 0:
        raise ErtiError("coverage needs at least one interval")
    return CoverageEstimate(
        level=float(level),
        num_intervals=n,
        num_covered=k,
        fraction=k / n,
        std_error=math.sqrt(level * (1.0 - level) / n),
        p_value=float(stats.binomtest(k, n, level).pvalue),
    )
