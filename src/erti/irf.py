"""The instrument response (IRF): a Gaussian sampled on the histogram bins, and rebinning.

One definition for the whole package (reader, renderer, simulator, forward model,
inference). An IRF is a 1D array of odd length ``2 m + 1`` whose centre sample ``m`` is
time zero, sampled at the histogram's bin width, non-negative and summing to 1; it
blurs a transient by discrete convolution ('same' alignment).

Gaussian (docs/model.md, "Instrument response"): sample ``j`` (``j = -m .. m``)
is the Gaussian's probability mass over the bin ``[(j - 1/2) dt, (j + 1/2) dt]``,

    irf[j] = Phi((j + 1/2) dt / sigma) - Phi((j - 1/2) dt / sigma)            (I.1)

renormalised to sum 1 after truncation at ``m = ceil(truncate_sigmas * sigma / dt)``
(at least 1), where ``Phi`` is the standard normal CDF and
``sigma = FWHM / (2 sqrt(2 ln 2))``. Being bin-integrated, (I.1) is exact for any
sigma, however much narrower than a bin; its variance is ``sigma^2 + dt^2 / 12``.

Gaussian with an exponential tail (a detector's diffusion shoulder; docs/model.md,
"IRF tail", docs/simulator.md): a share ``f`` of the photons is delayed by an
exponential time of mean ``tau`` after the Gaussian, i.e. the mixture of the Gaussian
and the exponentially modified Gaussian ``N(0, sigma^2) + Exp(tau)``, integrated over
the bins like (I.1),

    irf[j] = (1 - f) [Phi]_j + f [F_EMG]_j,                                       (I.2)
    F_EMG(t) = Phi(t / sigma) - exp(sigma^2 / (2 tau^2) - t / tau) Phi(t / sigma - sigma / tau)

(``[F]_j = F((j + 1/2) dt) - F((j - 1/2) dt)``; ``F_EMG`` is
``scipy.stats.exponnorm(tau / sigma, scale=sigma).cdf``), truncated at
``m = ceil((4 sigma + 10 tau) / dt)`` and renormalised. Its mean is ``f tau`` and its
variance ``sigma^2 + f (2 - f) tau^2`` (before binning).
"""

from __future__ import annotations

import math

import numpy as np

from erti.errors import ErtiError

__all__ = [
    "FWHM_PER_SIGMA",
    "fwhm_from_sigma",
    "gaussian_irf",
    "gaussian_irf_with_tail",
    "rebin_irf",
    "response_cdf",
    "sigma_from_fwhm",
    "tailed_irf_samples",
]

#: Full width at half maximum of a Gaussian over its standard deviation, 2 sqrt(2 ln 2).
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))


def fwhm_from_sigma(sigma_s: float) -> float:
    """Full width at half maximum (s) of a Gaussian of standard deviation ``sigma_s`` (s)."""
    return FWHM_PER_SIGMA * sigma_s


def sigma_from_fwhm(fwhm_s: float) -> float:
    """Standard deviation (s) of a Gaussian of full width at half maximum ``fwhm_s`` (s)."""
    return fwhm_s / FWHM_PER_SIGMA


def _positive_seconds(value: float, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ErtiError(f"{name} must be a positive number of seconds, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ErtiError(f"{name} must be a positive number of seconds, got {value}")
    return value


def gaussian_irf(fwhm_s: float, bin_width_s: float, *, truncate_sigmas: float = 4.0) -> np.ndarray:
    """A Gaussian instrument response integrated over histogram bins, eq. (I.1).

    Parameters
    ----------
    fwhm_s : float
        Full width at half maximum of the Gaussian (s), > 0.
    bin_width_s : float
        Histogram bin width (s), > 0.
    truncate_sigmas : float
        Half-length of the support in standard deviations, > 0.

    Returns
    -------
    ndarray of shape (2 m + 1,)
        ``m = max(1, ceil(truncate_sigmas * sigma / bin_width_s))``; non-negative,
        symmetric, time zero at the centre sample ``m``, summing to 1.

    Raises
    ------
    ErtiError
        A width, bin width or truncation that is not a positive finite number.
    """
    from scipy.special import ndtr

    fwhm_s = _positive_seconds(fwhm_s, "irf fwhm_s")
    bin_width_s = _positive_seconds(bin_width_s, "irf bin_width_s")
    if not (math.isfinite(truncate_sigmas) and truncate_sigmas > 0):
        raise ErtiError(f"irf truncate_sigmas must be > 0, got {truncate_sigmas}")
    sigma_bins = sigma_from_fwhm(fwhm_s) / bin_width_s
    m = max(1, math.ceil(truncate_sigmas * sigma_bins))
    # eq. (I.1): bin edges at (j -+ 1/2) bins, j = -m .. m
    edges = np.arange(-m - 0.5, m + 1.0, 1.0)
    samples = np.diff(ndtr(edges / sigma_bins))
    return samples / samples.sum()


#: Longest exponential tail accepted (s): 10 tail lengths of 1 ns already span 10 ns.
MAX_TAIL_S = 1e-9


def gaussian_irf_with_tail(
    fwhm_s: float, bin_width_s: float, tail_fraction: float, tail_s: float
) -> np.ndarray:
    """A Gaussian response with an exponential tail, integrated over bins, eq. (I.2).

    Parameters
    ----------
    fwhm_s : float
        Full width at half maximum of the Gaussian core (s), > 0.
    bin_width_s : float
        Histogram bin width (s), > 0.
    tail_fraction : float
        Share ``f`` of the photons in the tail, in [0, 1]; 0 gives :func:`gaussian_irf`'s
        Gaussian on the longer support.
    tail_s : float
        Mean delay ``tau`` of a tail photon after the Gaussian (s), in (0, 1e-9].

    Returns
    -------
    ndarray of shape (2 m + 1,)
        ``m = max(1, ceil((4 sigma + 10 tau) / bin_width_s))``; non-negative, time zero at
        the centre sample ``m``, summing to 1. Its mean is ``f tau`` (the tail delays the
        light on average) up to the truncation, ``exp(-10)`` of the tail.

    Raises
    ------
    ErtiError
        A width, bin width or tail length that is not a positive finite number, a tail
        longer than 1 ns, or a fraction outside [0, 1].
    """
    fwhm_s, f, tail_s = _tail_parameters(fwhm_s, tail_fraction, tail_s)
    bin_width_s = _positive_seconds(bin_width_s, "irf bin_width_s")
    sigma = sigma_from_fwhm(fwhm_s)
    m = (tailed_irf_samples(fwhm_s, bin_width_s, tail_s) - 1) // 2
    edges_s = (np.arange(-m - 0.5, m + 1.0, 1.0)) * bin_width_s  # eq. (I.2)'s bin edges
    samples = np.clip(np.diff(_tailed_cdf(edges_s, sigma, f, tail_s)), 0.0, None)
    return samples / samples.sum()


def tailed_irf_samples(fwhm_s: float, bin_width_s: float, tail_s: float) -> int:
    """Length ``2 m + 1`` of :func:`gaussian_irf_with_tail`'s response, without building
    it: ``m = max(1, ceil((4 sigma + 10 tau) / bin_width_s))``."""
    sigma = sigma_from_fwhm(float(fwhm_s))
    return 2 * max(1, math.ceil((4.0 * sigma + 10.0 * float(tail_s)) / float(bin_width_s))) + 1


def _tail_parameters(
    fwhm_s: float, tail_fraction: float, tail_s: float
) -> tuple[float, float, float]:
    """Checked ``(fwhm_s, tail_fraction, tail_s)`` of eq. (I.2), as floats."""
    fwhm_s = _positive_seconds(fwhm_s, "irf fwhm_s")
    tail_s = _positive_seconds(tail_s, "irf tail_s")
    if tail_s > MAX_TAIL_S:
        raise ErtiError(f"irf tail_s must be at most {MAX_TAIL_S:g} s, got {tail_s:g}")
    try:
        f = float(tail_fraction)
    except (TypeError, ValueError):
        raise ErtiError(
            f"irf tail_fraction must be a number in [0, 1], got {tail_fraction!r}"
        ) from None
    if not 0.0 <= f <= 1.0:
        raise ErtiError(f"irf tail_fraction must be in [0, 1], got {f}")
    return fwhm_s, f, tail_s


def _tailed_cdf(t_s: np.ndarray, sigma_s: float, fraction: float, tail_s: float) -> np.ndarray:
    """CDF of eq. (I.2)'s response at times ``t_s`` (s): ``(1 - f) Phi + f F_EMG``."""
    from scipy.special import ndtr
    from scipy.stats import exponnorm

    core = ndtr(np.asarray(t_s, dtype=float) / sigma_s)
    if fraction == 0:
        return core
    return (1.0 - fraction) * core + fraction * exponnorm.cdf(t_s, tail_s / sigma_s, scale=sigma_s)


def response_cdf(
    t_s: np.ndarray, fwhm_s: float, tail_fraction: float = 0.0, tail_s: float = 1.5e-10
) -> np.ndarray:
    """Cumulative distribution of the response at times ``t_s`` (s, any shape).

    The Gaussian of FWHM ``fwhm_s`` (eq. I.1) or, with ``tail_fraction > 0``, the
    Gaussian with the exponential tail of eq. (I.2). Differences of it over bin edges
    give the bins' probability masses, for a return at any time, not only at a bin's
    centre (the simulator's visible-side return uses it). Parameters are validated as
    by :func:`gaussian_irf_with_tail`.
    """
    fwhm_s, f, tail_s = _tail_parameters(fwhm_s, tail_fraction, tail_s)
    return _tailed_cdf(t_s, sigma_from_fwhm(fwhm_s), f, tail_s)


def rebin_irf(irf: np.ndarray, factor: int) -> np.ndarray:
    """Resample an instrument response onto bins ``factor`` times wider.

    The IRF's cumulative distribution (piecewise linear across each old bin) is
    evaluated at the new bin edges ``(j - 1/2) * factor`` old bins from time zero, so
    the new samples are the probability mass of each new bin, still centred on time
    zero.

    Parameters
    ----------
    irf : ndarray of shape (n,)
        Odd length, time zero at the centre sample, non-negative.
    factor : int
        Rebinning factor, >= 1.

    Returns
    -------
    ndarray of shape (2 m + 1,)
        Odd length, centred, summing to 1.
    """
    irf = np.asarray(irf, dtype=float)
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ErtiError(f"rebin factor must be a positive integer, got {factor!r}")
    factor = int(factor)
    if irf.ndim != 1 or irf.size % 2 != 1:
        raise ErtiError(f"irf must be a 1D array of odd length, got shape {irf.shape}")
    half_old = (irf.size - 1) // 2
    # Old sample j covers [j - half_old - 1/2, j - half_old + 1/2] (old bin units).
    old_edges = np.arange(irf.size + 1) - half_old - 0.5
    cdf = np.concatenate([[0.0], np.cumsum(irf)])
    half_new = math.ceil((half_old + 0.5) / factor - 0.5)
    new_edges = (np.arange(-half_new, half_new + 2) - 0.5) * factor
    new = np.diff(np.interp(new_edges, old_edges, cdf))
    return new / new.sum()
