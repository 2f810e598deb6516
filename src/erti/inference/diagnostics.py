"""Convergence diagnostics: rank-normalised split R-hat, bulk and tail ESS.

As defined by Vehtari, Gelman, Simpson, Carpenter and Buerkner (2021), "Rank-normalization,
folding, and localization: an improved R-hat for assessing convergence of MCMC",
Bayesian Analysis 16(2), and computed by ArviZ (``arviz.rhat(method="rank")``,
``arviz.ess(method="bulk" | "tail")``); ``tests/inference/test_diagnostics.py`` checks
these functions against ArviZ itself. They are written out here (numpy and scipy only)
because importing ArviZ costs 1-3 s of CPU (xarray, pandas), more than the whole fast
preset's budget.

For draws ``x`` of shape (chains, draws):

* **split**: each chain is cut into its first and last ``draws // 2`` draws
  (the middle draw of an odd count dropped), giving ``2 * chains`` chains;
* **rank normalisation** (eq. 14 of the paper): ``z = Phi^-1((r - 3/8) / (S + 1/4))`` with
  ``r`` the average rank of each draw among all ``S`` draws;
* **R-hat** (eqs. 3-4): ``sqrt(((n - 1)/n W + B/n) / W)`` with ``W`` the mean within-chain
  variance and ``B/n`` the variance of the chain means, of the split, rank-normalised
  draws (bulk) and of the split draws folded about their median ``|x - median|`` then
  rank-normalised (tail); the reported R-hat is the larger;
* **ESS** (eqs. 10-11): ``S / tau`` with ``tau = -1 + 2 sum_t rho_t`` over Geyer's
  initial monotone sequence of the combined autocorrelations ``rho_t = 1 - (W -
  mean_c acov_c(t)) / var+``; **bulk** ESS of the split rank-normalised draws, **tail**
  ESS the smaller of the ESS of the indicators ``x <= q_0.05`` and ``x <= q_0.95``.

Too few draws (fewer than 4 per chain), fewer than 2 chains for R-hat, or a NaN give NaN;
so does R-hat when every chain is constant (infinite if the constants differ).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import fft, stats

__all__ = ["ChainDiagnostics", "ess_bulk", "ess_tail", "rank_rhat", "summarise_draws"]

_MIN_DRAWS = 4


class ChainDiagnostics(NamedTuple):
    """R-hat and ESS of one scalar across chains.

    Attributes
    ----------
    rhat : float
        Rank-normalised split R-hat (max of bulk and tail); NaN if not computable.
    ess_bulk, ess_tail : float
        Bulk and tail effective sample sizes (over all chains); NaN if not computable.
    """

    rhat: float
    ess_bulk: float
    ess_tail: float


def _as_draws(draws) -> np.ndarray:
    x = np.asarray(draws, dtype=float)
    if x.ndim == 1:
        x = x[None, :]
    return x


def _valid(x: np.ndarray, min_chains: int) -> bool:
    return x.shape[0] >= min_chains and x.shape[1] >= _MIN_DRAWS and not np.isnan(x).any()


def _split(x: np.ndarray) -> np.ndarray:
    half = x.shape[1] // 2
    return np.vstack((x[:, :half], x[:, -half:]))


def _z_scale(x: np.ndarray) -> np.ndarray:
    """Rank normalisation (average ranks of all draws; Blom's offset 3/8)."""
    rank = stats.rankdata(x, method="average").reshape(x.shape)
    return stats.norm.ppf((rank - 0.375) / (x.size + 0.25))


def _rhat(x: np.ndarray) -> float:
    n = x.shape[1]
    between = n * np.var(x.mean(axis=1), ddof=1)
    within = np.mean(np.var(x, axis=1, ddof=1))
    if within <= 0:  # every chain constant: undefined if they agree, infinite if not
        return math.nan if between <= 0 else math.inf
    return float(np.sqrt((between / within + n - 1) / n))


def _autocov(x: np.ndarray) -> np.ndarray:
    """Autocovariance of each chain at every lag (biased, divided by ``n``), by FFT."""
    n = x.shape[1]
    m = fft.next_fast_len(2 * n)
    y = x - x.mean(axis=1, keepdims=True)
    f = fft.rfft(y, n=m, axis=1)
    return fft.irfft(f * np.conjugate(f), n=m, axis=1)[:, :n] / n


def _ess(x: np.ndarray) -> float:
    """ESS of (chains, draws) by Geyer's initial monotone sequence (the paper's eq. 10)."""
    x = np.asarray(x, dtype=float)
    if np.max(x) - np.min(x) < np.finfo(float).resolution:
        return float(x.size)
    n_chain, n_draw = x.shape
    acov = _autocov(x)
    mean_var = np.mean(acov[:, 0]) * n_draw / (n_draw - 1.0)
    var_plus = mean_var * (n_draw - 1.0) / n_draw
    if n_chain > 1:
        var_plus += np.var(x.mean(axis=1), ddof=1)
    rho = np.zeros(n_draw)
    rho_even = 1.0
    rho[0] = rho_even
    rho_odd = 1.0 - (mean_var - np.mean(acov[:, 1])) / var_plus
    rho[1] = rho_odd
    # initial positive sequence: sums of adjacent pairs while positive
    t = 1
    while t < n_draw - 3 and rho_even + rho_odd > 0.0:
        rho_even = 1.0 - (mean_var - np.mean(acov[:, t + 1])) / var_plus
        rho_odd = 1.0 - (mean_var - np.mean(acov[:, t + 2])) / var_plus
        if rho_even + rho_odd >= 0:
            rho[t + 1] = rho_even
            rho[t + 2] = rho_odd
        t += 2
    max_t = t - 2
    if rho_even > 0:
        rho[max_t + 1] = rho_even
    # initial monotone sequence: pair sums made non-increasing
    t = 1
    while t <= max_t - 2:
        if rho[t + 1] + rho[t + 2] > rho[t - 1] + rho[t]:
            rho[t + 1] = (rho[t - 1] + rho[t]) / 2.0
            rho[t + 2] = rho[t + 1]
        t += 2
    size = n_chain * n_draw
    tau = -1.0 + 2.0 * np.sum(rho[: max_t + 1]) + np.sum(rho[max_t + 1 : max_t + 2])
    tau = max(tau, 1.0 / math.log10(size))
    return float(size / tau) if not np.isnan(rho).any() else math.nan


def rank_rhat(draws) -> float:
    """Rank-normalised split R-hat of draws (chains, draws): max of bulk and tail."""
    x = _as_draws(draws)
    if not _valid(x, 2):
        return math.nan
    s = _split(x)
    bulk = _rhat(_z_scale(s))
    tail = _rhat(_z_scale(np.abs(s - np.median(s))))
    return max(bulk, tail)


def ess_bulk(draws) -> float:
    """Bulk effective sample size of draws (chains, draws) (split, rank-normalised)."""
    x = _as_draws(draws)
    if not _valid(x, 1):
        return math.nan
    return _ess(_z_scale(_split(x)))


def ess_tail(draws, probabilities: tuple[float, float] = (0.05, 0.95)) -> float:
    """Tail effective sample size: the smaller ESS of the 5 % and 95 % quantile indicators."""
    x = _as_draws(draws)
    if not _valid(x, 1):
        return math.nan
    return min(_ess(_split(x <= np.quantile(x, p))) for p in probabilities)


def summarise_draws(draws) -> ChainDiagnostics:
    """R-hat, bulk and tail ESS of draws (chains, draws); chains are truncated to the
    shortest (a list of unequal 1-D arrays is accepted)."""
    if isinstance(draws, (list, tuple)):
        chains = [np.asarray(c, dtype=float).ravel() for c in draws]
        n = min((c.size for c in chains), default=0)
        x = np.array([c[:n] for c in chains]) if chains else np.zeros((0, 0))
    else:
        x = _as_draws(draws)
    if x.size == 0:
        return ChainDiagnostics(math.nan, math.nan, math.nan)
    return ChainDiagnostics(rank_rhat(x), ess_bulk(x), ess_tail(x))
