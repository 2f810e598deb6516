"""Linear nuisance terms of the likelihood: what the instrument adds to each wedge.

The facet model explains the light of the hidden wedges. The 2020 measurements carry
more (docs/model.md, "Nuisance terms"; measured by ``studies/nuisance_evidence.py``):

* a **pedestal**: a flat level in every wedge's difference, present from the moment the
  gate opens (before any hidden surface can return light), a fixed fraction ``f`` of the
  wedge's mean difference over the gate;
* **late light**: light beyond the ceiling's onset that the single-bounce ceiling term
  (cut off behind facets, falling as ``R^-7``) cannot make;
* the **visible-side shift**: the visible scene's light reaches spot ``s`` at a delay
  ``delta_s`` that grows over the scan, so differencing leaves
  ``-(delta_{k+1} - delta_k) v'(t)`` (``v`` the common visible component).

Each is a column ``B_k[:, j]`` of wedge ``k``'s nuisance basis with an amplitude
``beta_kj ~ N(mu_kj, s_kj^2)`` that the likelihood marginalises analytically
(:mod:`erti.inference.posterior`). This module estimates the columns and their priors at
level setup, from the level's own data; nothing here is sampled.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from erti.constants import SPEED_OF_LIGHT_M_PER_S

__all__ = [
    "BAND_TABLE_STEP_M",
    "LATE_EXPONENT_BOUNDS",
    "PRE_HIDDEN_WINDOW_M",
    "NuisanceBasis",
    "band_spans",
    "band_table",
    "band_transients",
    "box_steps",
    "build_nuisance",
    "marginal_terms",
    "variances",
]

_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S

#: One-way range window (m) in which no hidden surface returns light in any 2020 room:
#: after the gate opens (0.37-0.66 m) and before the nearest hidden surface (>= 1.0 m).
#: Only the pedestal (and the visible-side residue) lives here.
PRE_HIDDEN_WINDOW_M = (0.70, 0.90)

#: A wedge's pre-hidden window counts as flat (pedestal only) when the means of its first
#: and last thirds differ by at most this many standard deviations of their difference.
FLATNESS_SIGMAS = 4.0

#: Range (m) in which the late-light onset (the data's ceiling onset) is looked for.
ONSET_SEARCH_M = (2.8, 5.0)

#: Width of the boxes of the onset's step statistic (m).
ONSET_BOX_M = 0.25

#: Start of the late-light tail after the ceiling onset (m): the data's plateau of ceiling
#: light spans ~0.4 m (3.84-4.2 m in every 2020 room); the tail is fitted beyond it.
TAIL_START_M = 0.6

#: The visible feature's slope must exceed this many robust standard deviations of the
#: slope over the gate (the 2020 files: 30-200; flat simulated light: < 6).
MIN_FEATURE_SNR = 10.0

#: Largest median relative deviation of the spots' amplitudes of the visible feature
#: from the first spot's for the feature to count as visible-side light.
MAX_FEATURE_AMPLITUDE_SPREAD = 0.3

#: Bounds of the late-light radial exponent fitted at setup (Lambertian ceiling: 7).
LATE_EXPONENT_BOUNDS = (2.0, 10.0)


class NuisanceBasis(NamedTuple):
    """The nuisance columns of one level and their Gaussian priors.

    Attributes
    ----------
    basis : ndarray of shape (L, J, T)
        Column ``j`` of wedge ``k`` over the analysis bins (counts per unit amplitude);
        zero outside the gate.
    prior_mean, prior_std : ndarray of shape (L, J)
        Prior of each amplitude ``beta_kj ~ N(mean, std^2)``.
    names : tuple of str
        ``J`` column names (``"pedestal"``, ``"late_light"``, ``"visible_shift"``).
    estimates : dict
        Setup estimates recorded in the result (plain data: floats and lists).
    notes : tuple of str
        Terms that were asked for but could not be estimated (and why).
    """

    basis: np.ndarray
    prior_mean: np.ndarray
    prior_std: np.ndarray
    names: tuple
    estimates: dict
    notes: tuple


def variances(inv_var: np.ndarray) -> np.ndarray:
    """``1 / inv_var`` where ``inv_var > 0``, else 0 (bins outside the gate)."""
    return np.where(inv_var > 0, 1.0 / np.where(inv_var > 0, inv_var, 1.0), 0.0)


def box_steps(x: np.ndarray, n: int) -> np.ndarray:
    """Step statistic of ``x`` (T,): its mean over the ``n`` bins from ``t`` minus its mean
    over the ``n`` bins before ``t``, for ``t = n .. T - n``; ndarray (T - 2n + 1,)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    t = np.arange(n, x.size - n + 1)
    return (c[t + n] - 2.0 * c[t] + c[t - n]) / n


def _robust_std(x: np.ndarray) -> float:
    """1.4826 x the median absolute deviation about the median (0 for < 2 values)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 2:
        return 0.0
    return 1.4826 * float(np.median(np.abs(x - np.median(x))))


def _smooth(x: np.ndarray, irf: np.ndarray) -> np.ndarray:
    """``x`` blurred by the IRF (or a 3-tap binomial kernel without one), 'same'."""
    kernel = irf if irf.size >= 3 else np.array([0.25, 0.5, 0.25])
    return np.convolve(x, kernel, mode="same")


def _gate_efficiency(counts, gate, window):
    """The detector gate's relative efficiency per bin (1 inside, ramps at the edges).

    The spots' summed counts in the pre-hidden window are pedestal and visible light
    only; nowhere inside the gate does the total fall below ~90 % of that level except
    where the gate opens and closes (measured on every 2020 file), so
    ``eff(t) = clip(total(t) / (0.9 level), 0, 1)`` on the gate (eq. N.1).
    """
    total = counts.sum(axis=0).astype(float)
    level = 0.9 * float(np.median(total[window]))
    if not level > 0:
        return gate.astype(float)
    return np.where(gate, np.clip(total / level, 0.0, 1.0), 0.0)


def gate_efficiency(counts: np.ndarray, gate: np.ndarray, centres_m: np.ndarray) -> np.ndarray:
    """The gate's relative efficiency per bin, ndarray of shape (T,) (eq. N.1).

    :func:`_gate_efficiency` with the pre-hidden window of the pedestal; without bins in
    that window, the gate itself (1 inside, 0 outside).
    """
    window = gate & (centres_m >= PRE_HIDDEN_WINDOW_M[0]) & (centres_m <= PRE_HIDDEN_WINDOW_M[1])
    if window.sum() < 2:
        return np.ascontiguousarray(gate, dtype=float)
    return np.ascontiguousarray(_gate_efficiency(counts, gate, window))


def _pedestal(y, inv_var, gate, centres_m, counts):
    """Pedestal column, prior and the fitted fraction (None if not estimable)."""
    window = gate & (centres_m >= PRE_HIDDEN_WINDOW_M[0]) & (centres_m <= PRE_HIDDEN_WINDOW_M[1])
    if window.sum() < 2:
        return None, "pedestal: the gate holds no bins in the pre-hidden window"
    ybar = y[:, gate].mean(axis=1)  # (L,) mean difference over the gate
    early = y[:, window].mean(axis=1)  # (L,) mean difference before hidden light
    var_t = variances(inv_var)
    # a flat level is the same in the window's first and last thirds; hidden light
    # there (a surface nearer than the window's end) rises or falls across it
    idx = np.flatnonzero(window)
    third = max(idx.size // 3, 1)
    first, last = idx[:third], idx[-third:]
    step = y[:, last].mean(axis=1) - y[:, first].mean(axis=1)
    step_sd = np.sqrt(var_t[:, first].sum(axis=1) + var_t[:, last].sum(axis=1)) / third
    flat = np.abs(step) <= FLATNESS_SIGMAS * step_sd
    if not (ybar > 0).any():
        return None, "pedestal: the wedges hold no net signal"
    signal = (ybar > 0) & flat
    if not signal.any():
        return None, (
            f"pedestal: every wedge holds hidden light in the pre-hidden window "
            f"{PRE_HIDDEN_WINDOW_M[0]:.2f}-{PRE_HIDDEN_WINDOW_M[1]:.2f} m, so the pedestal "
            "is left out"
        )
    # (N.1) robust regression through the origin, early_k ~ f ybar_k, over the wedges whose
    # window is flat: a hidden surface nearer than the window's end lights its own wedges
    # only; those it lights without a slope are outliers of the fit (Cauchy loss on the
    # noise-normalised residuals, started from the median ratio)
    noise = np.sqrt(var_t[:, window].sum(axis=1)) / window.sum()  # of a window mean
    e, yb, sd = early[signal], ybar[signal], np.maximum(noise[signal], 1e-12)
    f0 = float(np.median(e / yb))
    # 2.385 robust sd: the Cauchy loss's 95 %-efficiency constant (Holland & Welsch 1977);
    # then weighted least squares over the wedges within 3 robust sd of that fit
    # (reweighted least squares, Rousseeuw & Leroy 1987)
    scale = _robust_std((e - f0 * yb) / sd)
    f = f0
    if scale > 0:
        fit = least_squares(
            lambda x: (e - x[0] * yb) / sd, [f0], loss="cauchy", f_scale=2.385 * scale
        )
        r = (e - float(fit.x[0]) * yb) / sd
        inlier = np.abs(r) <= 3.0 * _robust_std(r)
        w = (yb / sd) ** 2 * inlier
        f = float(np.sum(w * e / yb) / np.sum(w)) if w.sum() > 0 else float(fit.x[0])
    if f > 1.0:
        # hidden light is not negative, so a flat level cannot exceed the wedge's mean
        # over the gate (f <= 1): the window holds hidden light in most wedges
        return None, (
            f"pedestal: hidden light arrives before {PRE_HIDDEN_WINDOW_M[1]:.2f} m in most "
            "wedges (no pre-hidden window), so the pedestal is left out"
        )
    f = max(f, 0.0)  # a pedestal is light: not negative
    # Prior std per wedge: the spread of early_k - f ybar_k over wedges, less the noise
    # of a window mean (sum of the window's variances / n^2), floored at that noise.
    spread = _robust_std((early - f * ybar)[signal])  # over the flat wedges
    std = np.sqrt(np.maximum(spread**2 - np.median(noise) ** 2, 0.0) + noise**2)
    col = _gate_efficiency(counts, gate, window)
    est = {
        "fraction": f,
        "fraction_spread": spread / max(float(np.median(np.abs(ybar))), 1e-12),
        "flat_wedges": int(signal.sum()),
    }
    return (col, f * ybar, std, est), None


def _late_light(y, inv_var, gate, centres_m, fixed, irf):
    """Late-light column, prior and its onset/exponent (None if not estimable).

    The column is a ceiling-like return not cut off behind walls,
    ``h(R) = (R_on / R)^p`` for ``R >= R_on`` (0 before), blurred by the IRF, with the
    onset ``R_on`` (the data's ceiling onset) and the exponent ``p`` measured on the
    wedges' summed difference with ``fixed`` (L, T), the other terms' prior means, removed.
    """
    L, T = y.shape
    if L < 2:
        return None, "late light: one wedge only, the shared onset cannot be measured"
    resid = np.where(gate[None, :], y - fixed, 0.0)
    z = resid.sum(axis=0)
    zs = _smooth(z, irf)
    search = gate & (centres_m >= ONSET_SEARCH_M[0]) & (centres_m <= ONSET_SEARCH_M[1])
    if search.sum() < 5:
        return None, "late light: the gate does not cover the ceiling onset"
    # the onset is the largest step of the summed difference between two boxes of
    # ONSET_BOX_M on either side: a wide step statistic ignores the narrow bipolar
    # residue of the visible-side shift (e.g. at 3.04 m in the 2020 rooms)
    step_m = float(centres_m[1] - centres_m[0])
    n = max(2, int(round(ONSET_BOX_M / step_m)))
    idx = np.flatnonzero(search)
    idx = idx[(idx >= n) & (idx + n <= T)]
    if idx.size == 0:
        return None, "late light: the gate does not cover the ceiling onset"
    i_on = int(idx[np.argmax(box_steps(zs, n)[idx - n])])
    r_on = float(centres_m[i_on])
    # exponent from the tail: log-log slope of the summed difference beyond the plateau
    gate_hi = float(centres_m[gate][-1])
    tail = gate & (centres_m > r_on + TAIL_START_M) & (centres_m < gate_hi - 0.3) & (zs > 0)
    if tail.sum() < 5:
        return None, "late light: no tail beyond the ceiling onset inside the gate"
    slope = np.polyfit(np.log(centres_m[tail]), np.log(zs[tail]), 1)[0]
    p = float(np.clip(-slope, *LATE_EXPONENT_BOUNDS))
    # (N.2) the tail beyond the plateau, reached by a linear ramp over the plateau
    r_t = r_on + TAIL_START_M
    ramp = np.clip((centres_m - r_on) / TAIL_START_M, 0.0, 1.0)
    shape = ramp * (r_t / np.maximum(centres_m, r_t)) ** p
    col = np.where(gate, _smooth(shape, irf), 0.0)
    # prior of the amplitudes: per-wedge least squares beyond the plateau, where
    # walls rarely stand; mean = their median, std = their robust spread (wide)
    fit = gate & (centres_m > r_on + 0.4)
    num = (resid[:, fit] * inv_var[:, fit]) @ col[fit]
    den = (inv_var[:, fit] * col[fit] ** 2).sum(axis=1)
    amp = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    # prior centred on no late light; its width is the size of the light the wedges hold
    # beyond the plateau (hypot of the median and the robust spread of the per-wedge
    # least-squares amplitudes). A prior mean at that median (tested) double-counts the
    # single-bounce ceiling's own tail: on simulations without late light it reports
    # late light, and on the 2020 files it fits worse (docs/model.md).
    median = float(np.median(amp))
    std = max(math.hypot(median, _robust_std(amp)), 1e-9)
    est = {"onset_m": r_on, "exponent": p, "amplitude_median": median, "prior_std": std}
    return (col, np.zeros(L), np.full(L, std), est), None


def _visible_shift(counts, gate, bin_width_s, irf):
    """Visible-shift columns ``v'(t)`` per wedge, the prior, and per-spot delays.

    ``v`` is the first spot's histogram (it sees almost no hidden light), smoothed by
    the IRF. Each spot's delay ``delta_s`` is the least-squares coefficient of
    ``m_s - a_s v ~ -a_s delta_s v'`` in a window of +-40 bins about the visible
    feature where ``|v'|`` peaks (hidden light varies slowly there); the wedge's
    column is ``v'`` with amplitude ``-(delta_{k+1} - delta_k)`` (s).
    """
    S = counts.shape[0]
    if S < 3:
        return None, "visible shift: fewer than three spots"
    v = _smooth(counts[0].astype(float), irf)
    dv = np.gradient(v) / bin_width_s  # counts per second
    g = np.flatnonzero(gate)
    if g.size < 100:
        return None, "visible shift: the gate is too short"
    # the strongest visible feature, away from the gate edges
    inner = np.zeros_like(gate)
    inner[g[0] + 40 : g[-1] - 40] = True
    if not np.any(dv[inner] != 0):
        return None, "visible shift: the first spot holds no visible-side light"
    i0 = int(np.flatnonzero(inner)[np.argmax(np.abs(dv[inner]))])
    # the feature must stand out of the noise of v': a synthetic file without visible-side
    # structure (flat light only) has none, and its "delays" would be noise
    noise = _robust_std(dv[inner])
    if not abs(dv[i0]) > MIN_FEATURE_SNR * noise:
        return None, "visible shift: no visible-side feature stands out of the noise"
    win = slice(i0 - 40, i0 + 41)
    X = np.stack([v[win], dv[win], np.ones(81)], axis=1)
    delays, amps = np.zeros(S), np.zeros(S)
    for s in range(S):
        coef = np.linalg.lstsq(X, counts[s, win].astype(float), rcond=None)[0]
        amps[s] = a = coef[0]
        delays[s] = -coef[1] / a if a > 0 else 0.0
    # visible-side light is common to every spot (its amplitude varies by ~5-15 % over a
    # 2020 scan); a feature of the first spot that the others do not share is hidden light
    spread = float(np.median(np.abs(amps - 1.0)))
    if not spread < MAX_FEATURE_AMPLITUDE_SPREAD:
        return None, (
            "visible shift: the first spot's feature is not common to the spots "
            f"(median |amplitude - 1| = {spread:.2f})"
        )
    steps = np.diff(delays)  # (L,) delta_{k+1} - delta_k
    # the steps vary smoothly over the scan: trend by a running median of 5, prior std
    # the robust spread about it (floored at 0.2 ps)
    trend = np.array(
        [np.median(steps[max(0, k - 2) : k + 3]) for k in range(steps.size)], dtype=float
    )
    std = max(_robust_std(steps - trend), 2e-13)
    col = np.where(gate, dv, 0.0)
    est = {
        "delay_s": [float(x) for x in delays - delays[0]],
        "amplitude_spread": spread,
        "feature_range_m": float(_HALF_C * (i0 + 0.5) * bin_width_s),
        "step_std_s": std,
    }
    return (col, -trend, np.full(steps.size, std), est), None


#: The first return of a wedge starts where its smoothed difference (5 bins) first exceeds
#: the pre-hidden window's level by this many standard deviations.
ONSET_SIGMAS = 5.0

#: Height (m) up to which the relay band's plane is integrated (the band lies far below).
BAND_PLANE_HEIGHT_M = 4.0


def band_transient(
    distance_m: float, edges_m: np.ndarray, elevation_deg: float, width_deg: float
) -> np.ndarray:
    """Light of a vertical plane facing the edge in a band of elevation, per range bin.

    The single-bounce weight ``cos_s^2 (z/R)^2 / R^4 dz`` (eq. 3.1 of docs/simulator.md,
    per unit width) of the plane at perpendicular distance ``d`` (its points at height
    ``z``, ``R = sqrt(d^2 + z^2)``, ``cos_s = d / R``), times
    ``exp(-(e - e0)^2 / 2 w^2)`` with ``e = atan(z / d)``, integrated over the heights
    whose range falls in each bin of ``edges_m`` (shape (T + 1,), one-way range), up to
    ``BAND_PLANE_HEIGHT_M``: the difference of its cumulative integral (trapezoids on
    0.25 mm of height) at the bin edges' heights ``sqrt(edge^2 - d^2)``.

    Returns
    -------
    ndarray of shape (T,)
    """
    d = float(distance_m)
    z = np.linspace(0.0, BAND_PLANE_HEIGHT_M, int(BAND_PLANE_HEIGHT_M / 2.5e-4) + 1)
    R2 = d * d + z * z
    elev = np.degrees(np.arctan2(z, d))
    # (d/R)^2 (z/R)^2 / R^4 = d^2 z^2 / R^8
    f = d * d * z * z / (R2 * R2) ** 2 * np.exp(-0.5 * ((elev - elevation_deg) / width_deg) ** 2)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(z))])
    z_edges = np.sqrt(np.clip(np.asarray(edges_m, dtype=float) ** 2 - d * d, 0.0, None))
    return np.diff(np.interp(z_edges, z, cum))


def band_transients(
    distances_m: np.ndarray, edges_m: np.ndarray, elevation_deg: float, width_deg: float
) -> np.ndarray:
    """:func:`band_transient` for many plane distances at once, ndarray (D, T).

    With ``z = d tau`` the weight ``d^2 z^2 / R^8 dz`` becomes ``d^-3 tau^2 / (1 +
    tau^2)^4 dtau`` and the elevation ``atan(tau)`` no longer depends on ``d``: one
    cumulative integral ``F(tau)`` (trapezoids on ``tau`` steps of 1e-4 up to 3, i.e. 72
    deg, where the band's weight is nil) serves every distance, ``h_d(bin) = d^-3 [F(tau_hi)
    - F(tau_lo)]`` with ``tau = sqrt(R^2 / d^2 - 1)`` at the bin edges, capped at
    ``BAND_PLANE_HEIGHT_M / d`` like :func:`band_transient`.
    """
    tau = np.linspace(0.0, 3.0, 30001)
    elev = np.degrees(np.arctan(tau))
    g = (
        tau
        * tau
        / (1.0 + tau * tau) ** 4
        * np.exp(-0.5 * ((elev - elevation_deg) / width_deg) ** 2)
    )
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(tau))])
    d = np.asarray(distances_m, dtype=float)[:, None]
    e = np.asarray(edges_m, dtype=float)[None, :]
    t_edges = np.sqrt(np.clip(e * e / (d * d) - 1.0, 0.0, None))
    t_edges = np.minimum(t_edges, BAND_PLANE_HEIGHT_M / d)
    return np.diff(np.interp(t_edges, tau, cum), axis=1) / d**3


#: Spacing (m) of the relay band's table of columns over the nearest facet's range
#: (:func:`band_table`); the likelihood interpolates linearly between entries.
BAND_TABLE_STEP_M = 0.005

#: Relative floor below which the band table's entries are set to zero (their far tails).
BAND_TABLE_FLOOR = 1e-9


def band_table(
    centres_m: np.ndarray, irf: np.ndarray, eff: np.ndarray, elevation_deg: float, width_deg: float
) -> tuple[np.ndarray, float, float]:
    """The relay band's light of a plane at each distance of a grid (N.7, facet-dependent).

    Entry ``j`` is the band's light per unit width of a plane facing the edge at ``r0 + j
    step`` (:func:`band_transients`, 1/m^3 per bin), blurred by the IRF, times the gate
    efficiency ``eff``; values below ``BAND_TABLE_FLOOR`` of the entry's peak are 0.

    Returns
    -------
    table : ndarray of shape (D, T)
    r0_m, step_m : float
        The grid's first distance and spacing (``BAND_TABLE_STEP_M``), from the axis's
        first bin centre to its last.
    """
    dr = float(centres_m[1] - centres_m[0])
    edges = np.concatenate([centres_m - dr / 2, [centres_m[-1] + dr / 2]])
    r0 = max(float(centres_m[0]), 0.05)
    D = int(math.floor((float(centres_m[-1]) - r0) / BAND_TABLE_STEP_M)) + 1
    dist = r0 + BAND_TABLE_STEP_M * np.arange(D)
    raw = band_transients(dist, edges, elevation_deg, width_deg)
    table = np.stack([_smooth(raw[j], irf) * eff for j in range(D)])
    # the Gaussian's far tails (< 1e-9 of each entry's peak) set to 0, so that every entry
    # is nonzero on a short span only (the likelihood loops over that span)
    table[table < BAND_TABLE_FLOOR * table.max(axis=1, keepdims=True)] = 0.0
    return np.ascontiguousarray(table), r0, BAND_TABLE_STEP_M


def band_spans(table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each table entry's nonzero span ``[lo, hi)`` of bins (int64 arrays of shape (D,);
    ``lo = hi = 0`` for an all-zero entry)."""
    nonzero = table != 0
    any_ = nonzero.any(axis=1)
    lo = np.where(any_, nonzero.argmax(axis=1), 0)
    hi = np.where(any_, table.shape[1] - nonzero[:, ::-1].argmax(axis=1), 0)
    return np.ascontiguousarray(lo, dtype=np.int64), np.ascontiguousarray(hi, dtype=np.int64)


def _relay_band(y, inv_var, gate, centres_m, irf, elevation_deg, width_deg, prior_std, eff):
    """Relay-band columns (docs/model.md, N.7): each wedge's first wall's light in a band
    of elevation, and their prior.

    Column ``k`` is :func:`band_transient` of a plane at the wedge's first-return range
    ``d_k`` (where the smoothed difference first rises ``ONSET_SIGMAS`` above the
    pre-hidden level), blurred by the IRF, times the gate efficiency, scaled so that its
    peak equals the first return's peak above that level (in ``[d_k, d_k + 0.3 m]``):
    the amplitude is the band's light relative to the return's peak. Prior
    ``N(0, prior_std^2)``. A wedge without a first return gets a zero column.
    """
    L, T = y.shape
    window = gate & (centres_m >= PRE_HIDDEN_WINDOW_M[0]) & (centres_m <= PRE_HIDDEN_WINDOW_M[1])
    if window.sum() < 2:
        return None, "relay band: the gate holds no bins in the pre-hidden window"
    var_t = variances(inv_var)
    dr = float(centres_m[1] - centres_m[0])
    edges = np.concatenate([centres_m - dr / 2, [centres_m[-1] + dr / 2]])
    cols = np.zeros((L, T))
    onsets = np.full(L, np.nan)
    for k in range(L):
        smooth = np.convolve(y[k], np.ones(5) / 5, "same")
        level = float(np.median(smooth[window]))
        sd = math.sqrt(float(np.median(var_t[k][window])) / 5)
        after = gate & (centres_m > PRE_HIDDEN_WINDOW_M[1]) & (smooth > level + ONSET_SIGMAS * sd)
        if not after.any():
            continue
        d = float(centres_m[np.argmax(after)])
        col = _smooth(band_transient(d, edges, elevation_deg, width_deg), irf) * eff
        peak_win = gate & (centres_m >= d) & (centres_m <= d + 0.3)
        peak = float(np.max(smooth[peak_win]) - level) if peak_win.any() else 0.0
        if not (col.max() > 0 and peak > 0):
            continue
        cols[k] = col * (peak / col.max())
        onsets[k] = d
    if not np.isfinite(onsets).any():
        return None, "relay band: no wedge has a first return"
    est = {
        "elevation_deg": elevation_deg,
        "width_deg": width_deg,
        "first_return_m": [None if not np.isfinite(x) else float(x) for x in onsets],
    }
    return (cols, np.zeros(L), np.full(L, prior_std), est), None


def build_nuisance(
    counts: np.ndarray,
    y: np.ndarray,
    inv_var: np.ndarray,
    gate: np.ndarray,
    centres_m: np.ndarray,
    bin_width_s: float,
    irf: np.ndarray,
    *,
    pedestal: bool,
    late_light: bool,
    visible_shift: bool,
    relay_band: tuple[float, float, float] | None = None,
) -> NuisanceBasis:
    """Estimate the enabled nuisance columns of one level from its data.

    Parameters
    ----------
    counts : ndarray of shape (L + 1, T)
        The level's spot histograms (after rebinning).
    y, inv_var : ndarray of shape (L, T)
        Differences and their inverse variances (zero outside the gate).
    gate : ndarray of shape (T,), bool
    centres_m : ndarray of shape (T,)
        One-way range of each bin centre (m).
    bin_width_s : float
    irf : ndarray
        Analysis-bin IRF (shape (0,) = none).
    pedestal, late_light, visible_shift : bool
        Which terms to estimate.

    Returns
    -------
    NuisanceBasis
        A term that cannot be estimated on this data is left out with a note.
    """
    L, T = y.shape
    cols, means, stds, names, notes = [], [], [], [], []
    estimates: dict = {}
    fixed = np.zeros((L, T))  # prior-mean contribution of the terms estimated so far

    def add(name, out):
        col, mean, std, est = out
        cols.append(np.broadcast_to(col, (L, T)))
        means.append(mean)
        stds.append(std)
        names.append(name)
        estimates[name] = est
        fixed[:] += mean[:, None] * col

    if pedestal:
        out, note = _pedestal(y, inv_var, gate, centres_m, counts)
        add("pedestal", out) if out is not None else notes.append(note)
    if visible_shift:
        out, note = _visible_shift(counts, gate, bin_width_s, irf)
        add("visible_shift", out) if out is not None else notes.append(note)
    if late_light:
        out, note = _late_light(y, inv_var, gate, centres_m, fixed, irf)
        add("late_light", out) if out is not None else notes.append(note)
    if relay_band is not None:
        eff = gate_efficiency(counts, gate, centres_m)
        out, note = _relay_band(y, inv_var, gate, centres_m, irf, *relay_band, eff)
        add("relay_band", out) if out is not None else notes.append(note)
    J = len(cols)
    basis = np.zeros((L, J, T))
    for j, c in enumerate(cols):
        basis[:, j, :] = c
    return NuisanceBasis(
        basis=basis,
        prior_mean=np.stack(means, axis=1) if J else np.zeros((L, 0)),
        prior_std=np.stack(stds, axis=1) if J else np.zeros((L, 0)),
        names=tuple(names),
        estimates=estimates,
        notes=tuple(notes),
    )


def marginal_terms(
    basis: np.ndarray, prior_mean: np.ndarray, prior_std: np.ndarray, y, inv_var
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Precomputed pieces of the marginal likelihood (docs/model.md, eq. N.3).

    With ``W = diag(inv_var_k)``, ``S = diag(prior_std_k^2)``, ``mu = prior_mean_k``:
    ``A = B'WB + S^-1``, ``b0 = B'Wy + S^-1 mu`` and
    ``const = -1/2 mu'S^-1 mu - 1/2 log|S| - 1/2 log|A|``.

    Returns
    -------
    bw : ndarray (L, J, T)
        ``W B`` (column-wise), so that ``B'W u`` is ``J`` dot products.
    a_inv : ndarray (L, J, J)
        ``A^-1``.
    b0 : ndarray (L, J)
    const : ndarray (L,)
    """
    L, J, T = basis.shape
    bw = np.ascontiguousarray(basis * inv_var[:, None, :])
    a_inv = np.zeros((L, J, J))
    b0 = np.zeros((L, J))
    const = np.zeros(L)
    for k in range(L):
        if J == 0:
            continue
        s2 = prior_std[k] ** 2
        A = basis[k] @ bw[k].T + np.diag(1.0 / s2)
        chol = np.linalg.cholesky(A)
        inv_chol = np.linalg.inv(chol)
        a_inv[k] = inv_chol.T @ inv_chol
        b0[k] = bw[k] @ y[k] + prior_mean[k] / s2
        const[k] = (
            -0.5 * float(np.sum(prior_mean[k] ** 2 / s2))
            - 0.5 * float(np.sum(np.log(s2)))
            - float(np.sum(np.log(np.diag(chol))))
        )
    return bw, a_inv, b0, const
