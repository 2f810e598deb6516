"""erti.irf: the Gaussian instrument response and IRF rebinning.

Expected values come from the Gaussian's closed forms (the half-maximum half-width
``sigma sqrt(2 ln 2)``, the variance ``sigma^2 + dt^2 / 12`` of a bin-integrated
Gaussian) and from numerical quadrature with ``math.erf``, not from the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq

from erti.errors import ErtiError
from erti.irf import (
    fwhm_from_sigma,
    gaussian_irf,
    gaussian_irf_with_tail,
    rebin_irf,
    response_cdf,
    sigma_from_fwhm,
)

CASES = [  # (fwhm_s, bin_width_s)
    (1.0e-10, 16e-12),
    (300e-12, 16e-12),
    (300e-12, 64e-12),
    (5e-12, 16e-12),  # far narrower than a bin
    (0.7e-9 / 5 * 2.3548200450309493, 16e-12),  # the synthetic 2020 files' pulse
]


def _sampled_fwhm_bins(irf: np.ndarray) -> float:
    """Half-maximum width (bins) of a sampled peak by linear interpolation of its flanks."""
    half = 0.5 * irf.max()
    c = irf.size // 2
    right = c + np.flatnonzero(irf[c:] < half)[0]  # first sample below half on the right
    x = (right - 1) + (irf[right - 1] - half) / (irf[right - 1] - irf[right])
    return 2.0 * (x - c)


def test_fwhm_sigma_conversion_is_the_gaussian_half_maximum():
    # exp(-x^2 / (2 sigma^2)) = 1/2 at x = sigma sqrt(2 ln 2): FWHM = 2 sigma sqrt(2 ln 2)
    sigma = 37e-12
    x = brentq(lambda x: math.exp(-(x**2) / (2 * sigma**2)) - 0.5, 0.0, 10 * sigma)
    assert fwhm_from_sigma(sigma) == pytest.approx(2 * x, rel=1e-12)
    assert sigma_from_fwhm(fwhm_from_sigma(sigma)) == pytest.approx(sigma, rel=1e-15)


@pytest.mark.parametrize(("fwhm", "dt"), CASES)
def test_sum_odd_length_centre_and_symmetry(fwhm, dt):
    irf = gaussian_irf(fwhm, dt)
    assert irf.ndim == 1 and irf.size % 2 == 1
    assert irf.sum() == pytest.approx(1.0, abs=1e-13)
    assert np.all(irf >= 0)
    assert np.argmax(irf) == irf.size // 2
    np.testing.assert_allclose(irf, irf[::-1], rtol=0, atol=1e-15)
    t = np.arange(irf.size) - irf.size // 2
    assert abs(np.sum(t * irf)) < 1e-13
    # support: at least 4 sigma each side, and not a bin more than needed
    m = irf.size // 2
    sigma_bins = fwhm / (2 * math.sqrt(2 * math.log(2))) / dt
    assert m == max(1, math.ceil(4 * sigma_bins - 1e-9))


@pytest.mark.parametrize(("fwhm", "dt"), [(1.0e-10, 4e-12), (300e-12, 16e-12), (1e-9, 16e-12)])
def test_sampled_fwhm_matches_the_request(fwhm, dt):
    # bins much narrower than the pulse: the sampled peak's half-maximum width is the
    # requested FWHM, up to the box blur of bin integration (relative ~ dt^2 / sigma^2)
    irf = gaussian_irf(fwhm, dt)
    sigma = fwhm / (2 * math.sqrt(2 * math.log(2)))
    assert _sampled_fwhm_bins(irf) * dt == pytest.approx(fwhm, rel=0.5 * (dt / sigma) ** 2 + 2e-3)


def test_sampled_fwhm_of_a_coarse_response_is_the_box_blurred_gaussian():
    # 300 ps on 64 ps bins: the samples are the Gaussian convolved with a 1-bin box,
    # g(x) = Phi(x + 1/2) - Phi(x - 1/2) (x in bins, sigma in bins), at integer x.
    fwhm, dt = 300e-12, 64e-12
    s = fwhm / (2 * math.sqrt(2 * math.log(2))) / dt

    def g(x):
        return 0.5 * (
            math.erf((x + 0.5) / (s * math.sqrt(2))) - math.erf((x - 0.5) / (s * math.sqrt(2)))
        )

    irf = gaussian_irf(fwhm, dt)
    c = irf.size // 2
    for j in range(-c, c + 1):  # each sample is the bin's probability mass (up to truncation)
        assert irf[c + j] == pytest.approx(g(j), rel=1e-3, abs=1e-9)
    half_width = brentq(lambda x: g(x) - 0.5 * g(0.0), 0.0, 10 * s)
    assert 2 * half_width > fwhm / dt  # the box blur widens the peak
    # linear interpolation between samples cannot recover the exact crossing; within 5 %
    assert _sampled_fwhm_bins(irf) == pytest.approx(2 * half_width, rel=0.05)


def test_variance_is_sigma_squared_plus_a_twelfth_of_a_bin():
    # bin integration = convolution with a uniform of width dt: variance sigma^2 + dt^2/12
    for fwhm, dt in [(300e-12, 16e-12), (1.0e-10, 16e-12), (300e-12, 64e-12)]:
        irf = gaussian_irf(fwhm, dt, truncate_sigmas=8.0)
        t = (np.arange(irf.size) - irf.size // 2) * dt
        sigma = fwhm / 2.3548200450309493
        assert np.sum(t**2 * irf) == pytest.approx(sigma**2 + dt**2 / 12, rel=1e-6)


def test_narrow_pulse_is_exact_bin_masses():
    # a 5 ps FWHM pulse on 16 ps bins: the centre bin holds the mass in [-dt/2, dt/2]
    fwhm, dt = 5e-12, 16e-12
    sigma = fwhm / 2.3548200450309493
    irf = gaussian_irf(fwhm, dt)
    centre = math.erf(0.5 * dt / (sigma * math.sqrt(2)))
    assert irf.size == 3
    assert irf[1] == pytest.approx(centre, abs=1e-12)
    assert irf[0] == pytest.approx(0.5 * (1 - centre), abs=1e-12)


def test_truncation_keeps_the_requested_number_of_sigmas():
    irf = gaussian_irf(300e-12, 16e-12, truncate_sigmas=2.0)
    sigma_bins = 300e-12 / 2.3548200450309493 / 16e-12
    assert irf.size == 2 * math.ceil(2 * sigma_bins) + 1
    # mass of a Gaussian within +-(m + 1/2) bins, renormalised to 1
    m = irf.size // 2
    inside, _ = quad(lambda x: math.exp(-(x**2) / (2 * sigma_bins**2)), -m - 0.5, m + 0.5)
    total = sigma_bins * math.sqrt(2 * math.pi)
    centre, _ = quad(lambda x: math.exp(-(x**2) / (2 * sigma_bins**2)), -0.5, 0.5)
    assert irf[m] == pytest.approx(centre / inside, rel=1e-9)
    assert inside < total  # truncation removed some mass, and it was renormalised


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fwhm_s": -1.0, "bin_width_s": 16e-12}, "fwhm_s"),
        ({"fwhm_s": 0.0, "bin_width_s": 16e-12}, "fwhm_s"),
        ({"fwhm_s": float("nan"), "bin_width_s": 16e-12}, "fwhm_s"),
        ({"fwhm_s": 1e-10, "bin_width_s": 0.0}, "bin_width_s"),
        ({"fwhm_s": 1e-10, "bin_width_s": 16e-12, "truncate_sigmas": 0.0}, "truncate_sigmas"),
    ],
)
def test_bad_arguments_raise_one_line(kwargs, match):
    with pytest.raises(ErtiError, match=match) as info:
        gaussian_irf(**kwargs)
    assert "\n" not in str(info.value)


def test_rebin_keeps_mass_centre_and_variance():
    irf = gaussian_irf(300e-12, 16e-12)
    new = rebin_irf(irf, 4)
    assert new.size % 2 == 1 and new.sum() == pytest.approx(1.0, abs=1e-13)
    np.testing.assert_allclose(new, new[::-1], atol=1e-15)
    # a fresh Gaussian on 64 ps bins has the same (bin-integrated) masses up to the
    # piecewise-linear CDF of the old samples
    fresh = gaussian_irf(300e-12, 64e-12)
    assert new.size == fresh.size
    np.testing.assert_allclose(new, fresh, atol=2e-3)


def test_rebin_rejects_bad_input():
    with pytest.raises(ErtiError, match="rebin factor"):
        rebin_irf(np.array([0.25, 0.5, 0.25]), 0)
    with pytest.raises(ErtiError, match="odd length"):
        rebin_irf(np.array([0.5, 0.5]), 2)


# --- moved here from test_render, test_forward_kernels and test_io_mat (one IRF now) ---
def test_gaussian_irf_shape_and_width():
    fwhm, bw = 1.0e-10, 16e-12
    irf = gaussian_irf(fwhm, bw)
    sigma_bins = fwhm / (2 * math.sqrt(2 * math.log(2))) / bw
    assert irf.size % 2 == 1
    assert irf.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(irf, irf[::-1], atol=1e-15)
    assert irf.size // 2 >= 4 * sigma_bins
    t = np.arange(irf.size) - irf.size // 2
    # bin-integrated Gaussian: variance sigma^2 + 1/12 (in bins^2)
    assert (irf * t**2).sum() == pytest.approx(sigma_bins**2 + 1 / 12, rel=1e-3)
    with pytest.raises(ErtiError):
        gaussian_irf(-1.0, bw)


def test_gaussian_irf_moments():
    irf = gaussian_irf(300e-12, 16e-12)
    assert irf.size % 2 == 1 and irf.sum() == pytest.approx(1.0)
    k = (np.arange(irf.size) - irf.size // 2) * 16e-12
    sigma = math.sqrt(np.sum(irf * k**2))
    # bin-integrated samples: variance = sigma^2 + dt^2 / 12
    expected = math.sqrt((300e-12 / 2.3548200450309493) ** 2 + (16e-12) ** 2 / 12)
    assert sigma == pytest.approx(expected, rel=1e-3)
    assert np.sum(irf * k) == pytest.approx(0.0, abs=1e-18)


def test_gaussian_irf_exact_moments():
    irf = gaussian_irf(fwhm_from_sigma(50e-12), bin_width_s=16e-12)
    assert irf.size % 2 == 1 and irf.sum() == pytest.approx(1.0)
    assert np.argmax(irf) == irf.size // 2
    np.testing.assert_allclose(irf, irf[::-1])


# --- the Gaussian with an exponential tail, eq. (I.2) -------------------------------------

TAIL_CASES = [  # (fwhm_s, bin_width_s, tail_fraction, tail_s)
    (1.0e-10, 16e-12, 0.1, 150e-12),
    (1.0e-10, 16e-12, 0.2, 300e-12),
    (1.25e-10, 64e-12, 0.5, 40e-12),
    (1.0e-10, 16e-12, 1.0, 1e-9),
]


def _emg_pdf(t: float, sigma: float, tau: float) -> float:
    """Density of N(0, sigma^2) + Exp(mean tau), written out (not scipy's exponnorm):
    (1/tau) exp(sigma^2 / (2 tau^2) - t / tau) Phi(t / sigma - sigma / tau)."""
    x = t / sigma - sigma / tau
    log_phi = math.log(0.5 * math.erfc(-x / math.sqrt(2.0)) + 1e-300)
    return math.exp(sigma**2 / (2 * tau**2) - t / tau + log_phi) / tau


@pytest.mark.parametrize(("fwhm_s", "bin_width_s", "f", "tau"), TAIL_CASES)
def test_tailed_irf_bins_match_quadrature_of_the_mixture(fwhm_s, bin_width_s, f, tau):
    irf = gaussian_irf_with_tail(fwhm_s, bin_width_s, f, tau)
    m = irf.size // 2
    sigma = fwhm_s / (2 * math.sqrt(2 * math.log(2)))

    def gauss(t: float) -> float:
        return math.exp(-0.5 * (t / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))

    # bins from before the peak to well into the tail
    for j in sorted({-3, -1, 0, 1, 2, 5, 10, 25, 60} & set(range(-m, m + 1))):
        a, b = (j - 0.5) * bin_width_s, (j + 0.5) * bin_width_s
        mass = (1 - f) * quad(gauss, a, b, epsabs=0, epsrel=1e-11)[0]
        mass += f * quad(lambda t: _emg_pdf(t, sigma, tau), a, b, epsabs=0, epsrel=1e-11)[0]
        # the renormalisation after truncation changes the sum by < exp(-10) of the tail
        assert irf[m + j] == pytest.approx(mass, rel=1e-4 * f + 1e-9, abs=1e-14)


@pytest.mark.parametrize(("fwhm_s", "bin_width_s", "f", "tau"), TAIL_CASES)
def test_tailed_irf_moments(fwhm_s, bin_width_s, f, tau):
    # mixture of N(0, s^2) and N(0, s^2) + Exp(tau): mean f tau, variance
    # s^2 + f (2 - f) tau^2; bin integration adds dt^2 / 12 (Sheppard)
    irf = gaussian_irf_with_tail(fwhm_s, bin_width_s, f, tau)
    assert irf.size % 2 == 1 and irf.min() >= 0 and irf.sum() == pytest.approx(1.0, abs=1e-12)
    t = (np.arange(irf.size) - irf.size // 2) * bin_width_s
    mean = float(np.sum(irf * t))
    var = float(np.sum(irf * (t - mean) ** 2))
    sigma = sigma_from_fwhm(fwhm_s)
    # truncation at 10 tau removes ~11 exp(-10) tau of the tail's mean (5e-4 relative)
    assert mean == pytest.approx(f * tau, rel=1e-3)
    assert var == pytest.approx(sigma**2 + f * (2 - f) * tau**2 + bin_width_s**2 / 12, rel=5e-3)


def test_tailed_irf_without_tail_is_the_gaussian():
    g = gaussian_irf(1e-10, 16e-12)
    h = gaussian_irf_with_tail(1e-10, 16e-12, 0.0, 200e-12)
    m, k = h.size // 2, g.size // 2
    # gaussian_irf renormalises after cutting its 6e-5 of mass beyond 4 sigma
    np.testing.assert_allclose(h[m - k : m + k + 1], g, rtol=1e-4)
    # beyond gaussian_irf's support (k + 1/2 bins) lies the Gaussian's mass erfc(x / sqrt 2)
    x = (k + 0.5) * 16e-12 / sigma_from_fwhm(1e-10)
    outside = h[: m - k].sum() + h[m + k + 1 :].sum()
    assert outside == pytest.approx(math.erfc(x / math.sqrt(2)), rel=1e-6)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((1e-10, 16e-12, -0.1, 1e-10), r"tail_fraction must be in \[0, 1\]"),
        ((1e-10, 16e-12, 1.5, 1e-10), r"tail_fraction must be in \[0, 1\]"),
        ((1e-10, 16e-12, float("nan"), 1e-10), r"tail_fraction must be in \[0, 1\]"),
        ((1e-10, 16e-12, "x", 1e-10), "tail_fraction must be a number"),
        ((1e-10, 16e-12, 0.1, 0.0), "tail_s must be a positive number"),
        ((1e-10, 16e-12, 0.1, 2e-9), "tail_s must be at most 1e-09 s"),
        ((0.0, 16e-12, 0.1, 1e-10), "fwhm_s must be a positive number"),
    ],
)
def test_tailed_irf_refuses_impossible_parameters(args, match):
    with pytest.raises(ErtiError, match=match):
        gaussian_irf_with_tail(*args)


def test_response_cdf_of_a_return_between_bin_centres():
    # a return 7 ps after time zero: bin masses of the shifted mixture by quadrature
    fwhm, f, tau, dt, shift = 1e-10, 0.3, 200e-12, 16e-12, 7e-12
    sigma = sigma_from_fwhm(fwhm)
    edges = (np.arange(-5, 30) - 0.5) * dt
    masses = np.diff(response_cdf(edges - shift, fwhm, f, tau))

    def gauss(t: float) -> float:
        return math.exp(-0.5 * (t / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))

    for i in (0, 4, 5, 6, 10, 33):
        a, b = edges[i] - shift, edges[i + 1] - shift
        want = (1 - f) * quad(gauss, a, b, epsabs=0, epsrel=1e-11)[0]
        want += f * quad(lambda t: _emg_pdf(t, sigma, tau), a, b, epsabs=0, epsrel=1e-11)[0]
        assert masses[i] == pytest.approx(want, rel=1e-8, abs=1e-15)
    # without a tail it is the Gaussian's CDF
    np.testing.assert_allclose(
        response_cdf(edges, fwhm), [0.5 * math.erfc(-e / sigma / math.sqrt(2)) for e in edges]
    )
    with pytest.raises(ErtiError, match="tail_fraction must be in"):
        response_cdf(edges, fwhm, 2.0, tau)
