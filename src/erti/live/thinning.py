"""Shorter dwells from longer ones by binomial thinning.

The photons of one spot form a Poisson process in time; the counts of a bin after a
dwell ``tau`` are ``X ~ Poisson(lambda tau)``. Keeping each counted photon independently
with probability ``p`` gives ``Y | X ~ Binomial(X, p)``, and then (sum over ``x >= y``)

    P(Y = y) = sum_x Poisson(x; lambda) C(x, y) p^y (1 - p)^(x - y)
             = e^(-p lambda) (p lambda)^y / y!,

i.e. ``Y ~ Poisson(p lambda)`` exactly: the counts of a dwell ``p tau`` (the
"thinning" property of the Poisson distribution). The bins of a histogram are
independent Poisson counts, so thinning each bin gives an exact sample of the whole
histogram at the shorter dwell. Thinning again from ``Y`` with ``q`` gives a dwell
``q p tau``, so a ladder of nested dwells ``tau_1 < tau_2 < ... < tau`` is drawn from
the top down: what an acquisition would have counted after ``tau_1``, ``tau_2``, ... of
one longer integration.
"""

from __future__ import annotations

import numpy as np

from erti.errors import ErtiError
from erti.measurement import Measurement

__all__ = ["dwell_ladder", "thin_counts", "thin_measurement"]


def thin_counts(counts: np.ndarray, p: float, rng=None) -> np.ndarray:
    """Keep each photon with probability ``p``: ``Binomial(counts, p)`` per bin.

    Parameters
    ----------
    counts : ndarray of int
        Non-negative counts (any shape).
    p : float
        Keep probability in [0, 1] (the dwell ratio).
    rng : Generator, int or None

    Returns
    -------
    ndarray of int64, same shape
    """
    if not 0.0 <= p <= 1.0:
        raise ErtiError(f"thinning probability must lie in [0, 1], got {p}")
    rng = np.random.default_rng(rng)
    return rng.binomial(np.asarray(counts, dtype=np.int64), p).astype(np.int64)


def dwell_ladder(counts: np.ndarray, dwell_s: float, dwells_s, rng=None) -> np.ndarray:
    """Nested histograms at increasing dwells from one histogram of dwell ``dwell_s``.

    Parameters
    ----------
    counts : ndarray of shape (num_bins,)
    dwell_s : float
        Dwell of ``counts`` (s).
    dwells_s : sequence of float
        Increasing dwells, each in (0, dwell_s].
    rng : Generator, int or None

    Returns
    -------
    ndarray of shape (len(dwells_s), num_bins), int64
        Row ``i`` is the histogram after ``dwells_s[i]``; rows are nested (each is a
        thinning of the next), drawn from the top down.
    """
    dw = np.asarray(dwells_s, dtype=float)
    if dw.ndim != 1 or dw.size == 0 or np.any(np.diff(dw) <= 0):
        raise ErtiError("dwells must be a non-empty increasing sequence")
    if dw[0] <= 0 or dw[-1] > dwell_s * (1 + 1e-12):
        raise ErtiError(f"dwells must lie in (0, {dwell_s}] s")
    rng = np.random.default_rng(rng)
    out = np.empty((dw.size, np.asarray(counts).shape[-1]), np.int64)
    x, current = np.asarray(counts, dtype=np.int64), float(dwell_s)
    for i in range(dw.size - 1, -1, -1):
        x = thin_counts(x, min(dw[i] / current, 1.0), rng)
        current = dw[i]
        out[i] = x
    return out


def thin_measurement(meas: Measurement, dwell_s: float, rng=None) -> Measurement:
    """The measurement as if each spot had been integrated for ``dwell_s`` only."""
    if not 0 < dwell_s <= meas.dwell_s:
        raise ErtiError(f"dwell must lie in (0, {meas.dwell_s}] s, got {dwell_s}")
    counts = thin_counts(meas.counts, dwell_s / meas.dwell_s, rng)
    return meas.replace(counts=counts, dwell_s=dwell_s)
