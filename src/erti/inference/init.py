"""Preparing one resolution level: data, range grid, data scale, ceiling and candidates.

Follows docs/inference.md, section 1 (the data of a level and the initial guess):

* the **gate**: bins with no counts in any spot lie outside the detector's gate and
  carry no information (zero weight);
* the **ceiling** height by cross-correlating the summed wedge differences with the
  summed ceiling template (noise-whitened), its albedo by weighted least squares;
* **candidate ranges** per wedge by a matched filter on the noise-whitened differences
  (after removing the ceiling's fitted contribution): the score of a range ``r`` is the
  whitened correlation ``<f_r, y_k>_w / sqrt(<f_r, f_r>_w)`` of the data with a
  fronto-parallel facet's response ``f_r``, i.e. the signal-to-noise ratio of the best
  single facet at that range;
* the **data scale** (``gain``, counts per unit transient) as the median over wedges of
  the best single facet's amplitude, so that typical albedos are about 1.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.errors import ErtiError
from erti.forward import gaussian_irf, model_into, wedge_transient, work_size
from erti.inference.nuisance import (
    NuisanceBasis,
    band_spans,
    band_table,
    box_steps,
    build_nuisance,
    gate_efficiency,
    marginal_terms,
    variances,
)
from erti.inference.posterior import LevelData
from erti.inference.settings import ReconstructionSettings
from erti.measurement import Measurement
from erti.preprocess import difference, rebin_spots, rebin_time

__all__ = ["InitialGuess", "prepare_level"]

_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S


class InitialGuess(NamedTuple):
    """The initial ceiling and one facet per wedge from the matched filter.

    Attributes
    ----------
    ceiling_height_m, ceiling_albedo : float
    facet_range_m : ndarray of shape (L,)
        Best single-facet range per wedge (NaN where no facet stands out).
    facet_albedo : ndarray of shape (L,)
        Its least-squares albedo (relative to ``gain``).
    nuisance : NuisanceBasis or None
        The level's linear nuisance terms with their setup estimates and notes.
    """

    ceiling_height_m: float
    ceiling_albedo: float
    facet_range_m: np.ndarray
    facet_albedo: np.ndarray
    nuisance: NuisanceBasis | None = None


def _gate(counts: np.ndarray) -> np.ndarray:
    """Bins inside the detector gate.

    A bin is inside when all spots together recorded more than 0.1 % of the median
    positive bin total there: stray counts before the gate opens do not count.
    """
    total = counts.sum(axis=0)
    positive = total[total > 0]
    if positive.size == 0:
        return total > 0
    return total > 1e-3 * float(np.median(positive))


@numba.njit(cache=True)
def _wall_templates(ranges, height_m, half_angle, t0, bw, num_bins, irf, work):
    """Responses (R, T) of unit-albedo fronto-parallel walls at ``ranges`` (m)."""
    out = np.zeros((ranges.shape[0], num_bins))
    facet = np.zeros((1, 4))
    for i in range(ranges.shape[0]):
        facet[0, 0] = ranges[i]
        facet[0, 1] = height_m
        facet[0, 2] = 1.0
        facet[0, 3] = 0.0
        model_into(out[i], facet, 1, 1.0, 0.0, half_angle, t0, bw, irf, work)
    return out


def wall_templates(ranges, height_m, half_angle, t0, bw, num_bins, irf) -> np.ndarray:
    """ndarray of shape (len(ranges), num_bins): unit-albedo wall responses (1/m^2)."""
    work = np.zeros(work_size(num_bins, 2))
    return _wall_templates(
        np.ascontiguousarray(ranges, dtype=float),
        float(height_m),
        float(half_angle),
        float(t0),
        float(bw),
        int(num_bins),
        irf,
        work,
    )


def _ceiling_fit_score(y, inv_var, half_angle, t0, bw, irf, ranges, z):
    """Total chi^2 reduction of the best "one full-height wall + ceiling" fit per wedge.

    For ceiling height ``z``, each wedge is fitted by non-negative weighted least squares
    with a fronto-parallel wall of height ``z`` at the best of ``ranges`` plus the ceiling
    (each wedge its own amplitudes); returns the summed chi^2 reduction and the median
    ceiling amplitude (counts per unit transient).
    """
    T = y.shape[1]
    F = wall_templates(ranges, z, half_angle, t0, bw, T, irf)
    c = wedge_transient(
        np.zeros((0, 4)), (z, 1.0), half_angle, t0, bw, T, irf if irf.size else None
    )
    # normal equations of every (range, wedge) pair at once: rows = ranges, columns = wedges
    yw = y * inv_var
    a = (F * F) @ inv_var.T
    b = F @ (c * inv_var).T
    fy = F @ yw.T
    cc = (c * c) @ inv_var.T
    cy = yw @ c
    det = a * cc - b * b
    safe = np.where(det > 0, det, 1.0)
    A = (cc * fy - b * cy) / safe
    C = (a * cy - b * fy) / safe
    both = (det > 0) & (A > 0) & (C > 0)
    red = np.where(both, (cc * fy**2 - 2 * b * fy * cy + a * cy**2) / safe, 0.0)
    single = np.where((a > 0) & (fy > 0), fy**2 / np.where(a > 0, a, 1.0), 0.0)
    best = np.maximum(red, single)
    j = np.argmax(best, axis=0)
    cols = np.arange(y.shape[0])
    total = float(best[j, cols].sum())
    amps = np.where(both[j, cols] & (red[j, cols] > single[j, cols]), C[j, cols], 0.0)
    return total, float(np.median(amps))


def _fit_ceiling(
    y, inv_var, half_angle, t0, bw, irf, centres_m, gate_idx, r_min, r_max, around=None
):
    """Ceiling height (m) and amplitude: a grid search, then a finer one about the best.

    ``around`` (m), if given, is the measured onset of the light shared by all wedges
    (:mod:`erti.inference.nuisance`): a ceiling at height ``z_c`` first returns light at
    range ``z_c``, so the coarse search is limited to ``around +- 0.3 m``.

    The ceiling is the one contribution every wedge shares with the same timing; walls
    differ from wedge to wedge. Fitting each wedge by its best single wall plus the
    ceiling and summing the fit improvements over wedges singles the ceiling height out
    (a plain cross-correlation of the summed signal is dominated by the walls).
    """
    lo_i, hi_i = gate_idx[0], gate_idx[-1]
    ranges = centres_m[lo_i:hi_i:3]
    ranges = ranges[(ranges >= r_min) & (ranges <= r_max)]
    z_lo, z_hi = max(1.2, r_min + 0.2), max(min(6.0, r_max - 0.3), 1.5)
    if around is not None and z_lo < around < z_hi:
        z_lo, z_hi = max(z_lo, around - 0.3), min(z_hi, around + 0.3)
    coarse = np.arange(z_lo, z_hi + 1e-9, 0.15)
    scores = [_ceiling_fit_score(y, inv_var, half_angle, t0, bw, irf, ranges, z)[0] for z in coarse]
    z0 = float(coarse[int(np.argmax(scores))])
    fine = np.arange(max(z_lo, z0 - 0.12), min(z_hi, z0 + 0.12) + 1e-9, 0.02)
    # the score peaks within ~5 cm of a low ceiling, between the coarse grid's points:
    # also search about the sharpest steps of the wedges' summed difference (a ceiling
    # first returns light at range z_c in every wedge at once)
    for zs in _onset_candidates(y, inv_var, centres_m, gate_idx, z_lo, z_hi):
        fine = np.concatenate([fine, np.arange(zs - 0.06, zs + 0.06 + 1e-9, 0.02)])
    fine = np.unique(np.round(fine[(fine >= z_lo) & (fine <= z_hi)], 6))
    results = [_ceiling_fit_score(y, inv_var, half_angle, t0, bw, irf, ranges, z) for z in fine]
    j = int(np.argmax([r[0] for r in results]))
    return float(fine[j]), max(results[j][1], 0.0)


#: Box width (m) of the step statistic that proposes ceiling heights, and how many steps.
CEILING_ONSET_BOX_M = 0.05
NUM_ONSET_CANDIDATES = 3


def _onset_candidates(y, inv_var, centres_m, gate_idx, z_lo, z_hi) -> list[float]:
    """Ranges (m) of the sharpest rises of the wedges' summed difference in ``[z_lo, z_hi]``.

    The statistic at bin ``t`` is :func:`erti.inference.nuisance.box_steps` of the summed
    difference over boxes of ``CEILING_ONSET_BOX_M``, divided by its noise; the
    ``NUM_ONSET_CANDIDATES`` largest local maxima are returned.
    """
    lo_i, hi_i = gate_idx[0], gate_idx[-1] + 1
    total = y[:, lo_i:hi_i].sum(axis=0)
    total_var = variances(inv_var)[:, lo_i:hi_i].sum(axis=0)
    r = centres_m[lo_i:hi_i]
    n = max(int(round(CEILING_ONSET_BOX_M / max(float(np.median(np.diff(r))), 1e-9))), 1)
    if r.size < 2 * n + 3:
        return []
    cv = np.concatenate([[0.0], np.cumsum(total_var)])
    t = np.arange(n, r.size - n + 1)
    sd = np.sqrt(cv[t + n] - cv[t - n]) / n  # of the difference of the two box means
    stat = np.where(sd > 0, box_steps(total, n) / np.where(sd > 0, sd, 1.0), 0.0)
    peak = (
        np.flatnonzero((stat[1:-1] >= stat[:-2]) & (stat[1:-1] > stat[2:]) & (stat[1:-1] > 0)) + 1
    )
    rt = r[t]
    peak = peak[(rt[peak] >= z_lo) & (rt[peak] <= z_hi)]
    best = peak[np.argsort(-stat[peak])[:NUM_ONSET_CANDIDATES]]
    return [float(rt[i]) for i in best]


def tail_fields(bin_width_s: float, settings, efficiency: np.ndarray) -> dict:
    """The :class:`LevelData` fields of the interreflection tail (docs/model.md, N.6).

    Parameters
    ----------
    bin_width_s : float
        Analysis bin width (s).
    settings : ReconstructionSettings
    efficiency : ndarray of shape (T,)
        The gate's relative efficiency (:func:`erti.inference.nuisance.gate_efficiency`).

    Returns
    -------
    dict
        ``tail_decay`` (the kernel's factor per bin, ``exp(-c bin_width_s / 2 / length)``),
        ``tail_mean`` (0), ``tail_std`` (0 when the term is off) and ``tail_efficiency``;
        the occluded ceiling's prior ``occl_mean``, ``occl_std`` (0 when off; N.8).
    """
    length = settings.interreflection_length_m
    return {
        "tail_decay": math.exp(-SPEED_OF_LIGHT_M_PER_S * bin_width_s / 2.0 / length),
        "tail_mean": 0.0,
        "tail_std": float(settings.interreflection_prior_std) if settings.interreflection else 0.0,
        "tail_efficiency": np.ascontiguousarray(efficiency, dtype=float),
        "occl_mean": float(settings.occluded_ceiling_prior_mean),
        "occl_std": float(settings.occluded_ceiling_prior_std)
        if settings.occluded_ceiling
        else 0.0,
    }


def band_fields(settings, centres_m, irf, efficiency, gain, half_angle_rad) -> dict:
    """The :class:`LevelData` fields of the facet-following relay band (docs/model.md, N.7).

    Empty (the band off, or a fixed column) unless ``settings.relay_band`` and
    ``settings.relay_band_follows_facets``: then the table of the band's light over the
    facet's distance (:func:`erti.inference.nuisance.band_table`), the band's centre and
    width (rad), each wedge's scale ``gain * 2 g_k`` (its width at unit distance: a
    facet at ``d`` adds ``scale * albedo * d * table(d)`` times its share of the band),
    each table entry's nonzero span and the prior ``N(0, relay_band_gain_prior_std^2)``
    (truncated to ``>= 0`` with ``relay_band_gain_positive``).
    """
    s = settings
    if not (s.relay_band and s.relay_band_follows_facets):
        return {}
    table, r0, step = band_table(
        centres_m, irf, efficiency, s.relay_band_elevation_deg, s.relay_band_width_deg
    )
    if table.shape[0] < 2:  # an axis shorter than two table steps: nothing to follow
        return {}
    lo, hi = band_spans(table)
    return {
        "band_table": table,
        "band_lo": lo,
        "band_hi": hi,
        "band_r0": float(r0),
        "band_step": float(step),
        "band_e0": math.radians(s.relay_band_elevation_deg),
        "band_w": math.radians(s.relay_band_width_deg),
        "band_scale": np.ascontiguousarray(2.0 * float(gain) * np.asarray(half_angle_rad)),
        "band_mean": 0.0,
        "band_std": float(s.relay_band_gain_prior_std),
        "band_positive": bool(s.relay_band_gain_positive),
    }


def prepare_level(
    meas: Measurement,
    settings: ReconstructionSettings,
    *,
    spot_factor: int = 1,
    gain: float | None = None,
    ceiling: tuple[float, float] | None = None,
) -> tuple[LevelData, InitialGuess]:
    """Everything one resolution level of the sampler needs.

    Parameters
    ----------
    meas : Measurement
        The full measurement (corrupted spots already removed).
    settings : ReconstructionSettings
    spot_factor : int
        Adjacent spots summed (2 for the coarse level).
    gain : float, optional
        Data scale to reuse (the fine level reuses the coarse level's, so that albedos
        mean the same at both); estimated if ``None``.
    ceiling : (height_m, albedo), optional
        Ceiling to start from; estimated if ``None``.

    Returns
    -------
    LevelData, InitialGuess
    """
    m = rebin_spots(meas, spot_factor) if spot_factor > 1 else meas
    if settings.time_rebin > 1:
        m = rebin_time(m, settings.time_rebin)
    if m.num_spots < 2:
        raise ErtiError(f"{meas.provenance.source}: too few spots for {spot_factor}x rebinning")
    sig = difference(m)
    L, T = sig.num_wedges, sig.num_bins
    bw, t0 = sig.bin_width_s, sig.first_bin_s
    gate = _gate(m.counts)
    if not gate.any():
        raise ErtiError(f"{meas.provenance.source}: the measurement holds no photons")
    inv_var = np.where(gate[None, :], 1.0 / sig.variance, 0.0)

    if sig.irf is not None:
        irf = np.ascontiguousarray(sig.irf, dtype=float)
    elif settings.irf_fwhm_s:
        irf = gaussian_irf(settings.irf_fwhm_s, bw)
    else:
        irf = np.zeros(0)

    edges = sig.wedge_edges_rad
    half = 0.5 * (edges[:, 1] - edges[:, 0]) * settings.width_factor
    bisectors = 0.5 * (edges[:, 0] + edges[:, 1])

    centres_m = sig.bin_centers_range_m()
    gate_idx = np.flatnonzero(gate)
    r_gate_lo, r_gate_hi = centres_m[gate_idx[0]], centres_m[gate_idx[-1]]
    step = settings.range_step_m or _HALF_C * meas.bin_width_s
    r_min = settings.min_range_m if settings.min_range_m is not None else max(0.05, r_gate_lo)
    r_max = settings.max_range_m if settings.max_range_m is not None else r_gate_hi
    if not r_max > r_min:
        raise ErtiError(f"range window is empty: min {r_min:.3f} m, max {r_max:.3f} m")
    G = int(math.floor((r_max - r_min) / step)) + 1

    y = np.ascontiguousarray(sig.y)
    g_ref = float(np.median(half))

    # --- linear nuisance terms (marginalised in the likelihood); the initial estimates
    # below work on the data with their prior means removed
    nuis = build_nuisance(
        m.counts,
        y,
        inv_var,
        gate,
        centres_m,
        bw,
        irf,
        pedestal=settings.pedestal,
        late_light=settings.late_light,
        visible_shift=settings.visible_shift,
        relay_band=settings.relay_band_params,
    )
    nuis_fixed = np.einsum("lj,ljt->lt", nuis.prior_mean, nuis.basis)
    eff = gate_efficiency(m.counts, gate, centres_m)
    y_init = y - nuis_fixed

    # --- ceiling height: the one shape shared by every wedge (see _fit_ceiling)
    if ceiling is None:
        onset = nuis.estimates.get("late_light", {}).get("onset_m")
        ceil_h, ceil_amp = _fit_ceiling(
            y_init, inv_var, g_ref, t0, bw, irf, centres_m, gate_idx, r_min, r_max, onset
        )
    else:
        ceil_h, ceil_amp = ceiling[0], math.nan

    # --- matched filter on the whitened differences (ceiling removed)
    c_unit = np.array(
        [
            wedge_transient(
                np.zeros((0, 4)), (ceil_h, 1.0), g, t0, bw, T, irf if irf.size else None
            )
            for g in half
        ]
    )
    if ceiling is not None and gain is not None:
        ceil_amp = ceiling[1] * gain
    resid = y_init - ceil_amp * c_unit
    in_window = (centres_m >= r_min) & (centres_m <= r_max)
    score_r = centres_m[in_window]
    tall = 0.95 * ceil_h
    templates = {}
    for g in np.unique(np.round(half, 12)):
        templates[g] = wall_templates(score_r, tall, g, t0, bw, T, irf)
    scores = np.zeros((L, score_r.size))
    amps = np.zeros((L, score_r.size))
    for k in range(L):
        Tm = templates[np.round(half[k], 12)]
        num = Tm @ (resid[k] * inv_var[k])
        den = (Tm * Tm) @ inv_var[k]
        ok = den > 0
        scores[k, ok] = num[ok] / np.sqrt(den[ok])
        amps[k, ok] = num[ok] / den[ok]
    best_j = np.argmax(scores, axis=1)
    best_s = scores[np.arange(L), best_j]
    strong = best_s > 5.0
    if gain is None:
        gain = float(np.median(amps[np.arange(L), best_j][strong])) if strong.any() else 1.0
        gain = gain if gain > 0 else 1.0
    ceil_albedo = ceiling[1] if ceiling is not None else max(ceil_amp / gain, 1e-3)
    facet_range = np.where(strong, score_r[best_j], np.nan)
    facet_albedo = np.where(strong, amps[np.arange(L), best_j] / gain, np.nan)

    # --- birth-range distribution on the fine range grid
    cell_r = r_min + step * np.arange(G)
    j_of_cell = np.clip(np.searchsorted(score_r, cell_r), 0, score_r.size - 1)
    q = np.maximum(scores, 0.0)[:, j_of_cell] ** 2
    q_sum = q.sum(axis=1, keepdims=True)
    q = np.where(q_sum > 0, q / np.where(q_sum > 0, q_sum, 1.0), 1.0 / G)
    q = (1.0 - settings.candidate_floor) * q + settings.candidate_floor / G
    log_q = np.log(q / q.sum(axis=1, keepdims=True))

    bw_, a_inv, b0, const = marginal_terms(
        nuis.basis, nuis.prior_mean, nuis.prior_std, y, np.ascontiguousarray(inv_var)
    )
    data = LevelData(
        y=y,
        inv_var=np.ascontiguousarray(inv_var),
        lower=np.ascontiguousarray(sig.lower),
        upper=np.ascontiguousarray(sig.upper),
        wedge_edges_rad=np.ascontiguousarray(edges),
        wedge_index=np.asarray(sig.wedge_index),
        model_half_angle_rad=np.ascontiguousarray(half),
        bisectors_rad=np.ascontiguousarray(bisectors),
        first_bin_s=float(t0),
        bin_width_s=float(bw),
        irf=irf,
        gain=float(gain),
        min_range_m=float(r_min),
        range_step_m=float(step),
        num_cells=G,
        log_candidates=np.ascontiguousarray(log_q),
        nuis_basis=np.ascontiguousarray(nuis.basis),
        nuis_bw=bw_,
        nuis_a_inv=a_inv,
        nuis_b0=b0,
        nuis_const=const,
        nuis_mean=np.ascontiguousarray(nuis.prior_mean),
        nuis_std=np.ascontiguousarray(nuis.prior_std),
        **tail_fields(bw, settings, eff),
        **band_fields(settings, centres_m, irf, eff, gain, half),
    )
    guess = InitialGuess(float(ceil_h), float(ceil_albedo), facet_range, facet_albedo, nuis)
    return data, guess
