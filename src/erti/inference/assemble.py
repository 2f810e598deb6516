"""From the chains to the result: MAP post-processing, statistics, the Reconstruction.

:func:`assemble` takes the chains' outputs (:class:`erti.inference.levels.ChainOutput`)
and builds the :class:`erti.reconstruction.Reconstruction`: the MAP over chains of the
fine level, post-processed; the per-facet posterior statistics
(:func:`erti.inference.summary.facet_statistics`); the ceiling; the diagnostics
(chain agreement, acceptance, timing).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from erti.forward import facet_light
from erti.geometry import facet_endpoints
from erti.inference.diagnostics import summarise_draws
from erti.inference.levels import (
    ChainOutput,
    PreparedLevels,
    build_posterior,
    single_threaded_blas,
)
from erti.inference.posterior import Posterior
from erti.inference.sampler import ChainResult
from erti.inference.settings import ReconstructionSettings
from erti.inference.state import State
from erti.inference.summary import (
    FacetStatistics,
    coherent_estimates,
    facet_statistics,
    physical_rows,
    postprocess_map,
)
from erti.measurement import Measurement
from erti.reconstruction import (
    EXISTENCE_SPLIT,
    OWN_LIGHT_SIGMAS,
    SHADOW_SIGMAS,
    CeilingEstimate,
    FacetEstimate,
    ModelInfo,
    Reconstruction,
    WedgeInfo,
)

__all__ = [
    "FineLevelSummary",
    "assemble",
    "facet_diagnostics",
    "facet_light_diagnostics",
    "facet_notes",
    "summarise_fine_level",
]

_KEYS = ("distance_m", "height_m", "albedo", "orientation_rad")


@dataclass(frozen=True)
class FineLevelSummary:
    """The fine level's chains summarised.

    Attributes
    ----------
    posterior : Posterior
    chains : list of ChainResult
    best : ChainResult
        The chain with the highest MAP.
    state : State
        Its MAP, post-processed.
    facets : list of FacetStatistics
    fallback : list of int
        Wedges that report MAP values (posterior means did not fit).
    """

    posterior: Posterior
    chains: list[ChainResult]
    best: ChainResult
    state: State
    facets: list[FacetStatistics]
    fallback: list[int]


def _number(x: float) -> float | None:
    """``x``, or ``None`` where it is not finite (so that results survive JSON unchanged)."""
    return float(x) if math.isfinite(x) else None


def facet_diagnostics(f: FacetStatistics) -> dict:
    """R-hat and ESS of a facet's distance and height over its matched samples, and its
    existence probability in each chain.

    Each chain contributes its records that hold a matched facet (in order); chains are
    truncated to the shortest, so a facet missing from most records of one chain gets
    few draws. ``None`` where not computable (fewer than 4 draws, one chain).
    ``existence``: ``{"chain_0": p0, ...}``, the fraction of each chain's records with a
    matched facet (their record-weighted mean is the facet's existence probability).
    ``reaches_ceiling``: ``{"probability": p}``, the fraction of the matched samples in
    which the facet reaches the ceiling (:attr:`FacetStatistics.reaches_ceiling`).
    """
    out: dict = {"rhat": {}, "ess_bulk": {}, "ess_tail": {}}
    for col, key in ((0, "distance_m"), (1, "height_m")):
        draws = [m[~np.isnan(m[:, col]), col] for m in f.matched]
        d = summarise_draws(draws)
        for name, value in zip(("rhat", "ess_bulk", "ess_tail"), d, strict=True):
            out[name][key] = _number(value)
    out["existence"] = {
        f"chain_{c}": float(np.mean(~np.isnan(m[:, 0]))) if m.shape[0] else None
        for c, m in enumerate(f.matched)
    }
    out["reaches_ceiling"] = {"probability": _number(f.reaches_ceiling)}
    return out


def summarise_fine_level(
    prepared: PreparedLevels, outputs: list[ChainOutput], s: ReconstructionSettings
) -> FineLevelSummary:
    """MAP over chains, post-processed, and the per-facet statistics of the fine level."""
    with single_threaded_blas():
        return _summarise_fine_level(prepared, outputs, s)


def _summarise_fine_level(
    prepared: PreparedLevels, outputs: list[ChainOutput], s: ReconstructionSettings
) -> FineLevelSummary:
    post = build_posterior(prepared.levels[-1][0], s)
    chains = [o.levels[-1] for o in outputs]
    best = max(chains, key=lambda c: c.map_log_posterior)
    state = postprocess_map(
        best.map_state, post, min_height_m=s.min_height_m, min_delta_loglik=s.min_delta_loglik
    )
    stats = facet_statistics(state, post, chains, match_radius_m=s.match_radius_m)
    stats, fallback = coherent_estimates(stats, post, state, s.max_mean_loglik_loss)
    return FineLevelSummary(post, chains, best, state, stats, fallback)


def ceiling_support(post: Posterior, state: State) -> float:
    """Log-likelihood the ceiling's light adds to the MAP state.

    ``sum_k [log L_k(state) - log L_k(state with ceiling albedo 0)]``: the facets keep
    their heights (capped at the same ceiling height), only the ceiling's light is
    removed. Below ``min_delta_loglik`` the data hold no ceiling light, the test that
    removes a facet whose removal barely changes the likelihood (docs/inference.md,
    section 6), applied to the ceiling.
    """
    h = float(state.ceiling_height_m)
    without = sum(
        post.wedge_loglik(k, state.F[k, : int(state.n[k])], h, 0.0)
        for k in range(post.data.num_wedges)
    )
    return float(np.sum(state.loglik) - without)


def _facets_note(facets: list[FacetEstimate], flagged, what: str) -> list[str]:
    """One note naming the wedges of the ``flagged`` facets (``what`` says what they are,
    with ``{wedges}`` for the list), or none."""
    wedges = [f.wedge for f in facets if flagged(f)]
    if not wedges:
        return []
    return [f"{len(wedges)} facet(s) " + what.format(wedges=", ".join(map(str, wedges)))]


#: The notes on facets, as (predicate, text) for :func:`_facets_note`.
FACET_NOTES = (
    (
        lambda f: f.existence_split,
        f"held by one chain and not by another (existence differs by >= {EXISTENCE_SPLIT:g} "
        "between chains), in wedges {wedges}: their existence probability measures the "
        "chains' disagreement, not the posterior's uncertainty (docs/inference.md, section 8)",
    ),
    (
        lambda f: f.shadow_only,
        f"seen only by their shadow (own light below {OWN_LIGHT_SIGMAS:g} sigma of a bin, "
        f"shadow above {SHADOW_SIGMAS:g} sigma), in wedges {{wedges}}: they explain light "
        "missing behind them, not light of their own (docs/open-side.md)",
    ),
)


def facet_notes(facets: list[FacetEstimate]) -> list[str]:
    """The notes of :data:`FACET_NOTES` that apply to ``facets``."""
    return [n for flagged, what in FACET_NOTES for n in _facets_note(facets, flagged, what)]


def facet_light_diagnostics(post: Posterior, state: State) -> list[dict[str, float]]:
    """Own light and shadow (counts per analysis bin) of every facet of ``state``, in
    wedge order: ``{"own_counts", "shadow_counts", "bin_noise_counts"}``, the noise
    being the data's standard deviation in the bin of the facet's own light (or of its
    shadow when it has none). :func:`erti.forward.facet_light` on the state's rows.
    """
    d = post.data
    irf = d.irf if d.irf.size else None
    out = []
    for k in range(d.num_wedges):
        rows = physical_rows(state.wedge_rows(k), post, state.ceiling_height_m)
        for i in range(rows.shape[0]):
            light = facet_light(
                rows,
                i,
                (float(state.ceiling_height_m), float(state.ceiling_albedo)),
                float(d.model_half_angle_rad[k]),
                float(d.first_bin_s),
                float(d.bin_width_s),
                int(d.num_bins),
                irf,
            )
            t = light.own_bin if light.own_bin >= 0 else light.shadow_bin
            w = float(d.inv_var[k, t]) if t >= 0 else 0.0
            out.append(
                {
                    "own_counts": float(d.gain) * light.own,
                    "shadow_counts": float(d.gain) * light.shadow,
                    "bin_noise_counts": 1.0 / math.sqrt(w) if w > 0 else math.nan,
                }
            )
    return out


def assemble(
    measurement: Measurement,
    prepared: PreparedLevels,
    outputs: list[ChainOutput],
    s: ReconstructionSettings,
    *,
    seed: int | None,
    runtime_s: float,
    summary: FineLevelSummary | None = None,
    timing: dict | None = None,
) -> Reconstruction:
    """The :class:`Reconstruction` of ``measurement`` from its chains.

    Parameters
    ----------
    measurement : Measurement
        The original measurement (its file name and IRF are recorded).
    prepared : PreparedLevels
    outputs : list of ChainOutput
        One per chain, in chain order.
    s : ReconstructionSettings
    seed : int or None
    runtime_s : float
        Wall time to record.
    summary : FineLevelSummary, optional
        From :func:`summarise_fine_level` (computed if ``None``).
    timing : dict, optional
        Wall-time split to keep in ``Reconstruction.timing``.
    """
    fs = summary or summarise_fine_level(prepared, outputs, s)
    post, chains, state, offset = fs.posterior, fs.chains, fs.state, prepared.wedge_offset
    d = post.data
    wedges = tuple(
        WedgeInfo(
            int(d.wedge_index[k]) + offset,
            float(d.wedge_edges_rad[k, 0]),
            float(d.wedge_edges_rad[k, 1]),
        )
        for k in range(d.num_wedges)
    )
    facets = []
    lights = facet_light_diagnostics(post, state)
    for f, light in zip(fs.facets, lights, strict=True):
        k = f.wedge
        dist, height, albedo, phi = (float(x) for x in f.mean)
        height = min(height, float(state.ceiling_height_m))  # capped at the reported ceiling
        lo, hi = d.wedge_edges_rad[k]
        p0, p1 = facet_endpoints(dist, phi, float(lo), float(hi))
        facets.append(
            FacetEstimate(
                wedge=int(d.wedge_index[k]) + offset,
                distance_m=dist,
                height_m=height,
                albedo=albedo,
                orientation_rad=phi,
                p0=(float(p0[0]), float(p0[1])),
                p1=(float(p1[0]), float(p1[1])),
                existence_probability=float(f.existence),
                std={key: float(v) for key, v in zip(_KEYS, f.std, strict=True)},
                map={key: float(v) for key, v in zip(_KEYS, f.map, strict=True)},
                diagnostics={**facet_diagnostics(f), "light": light},
            )
        )
    ceil = np.concatenate([c.trace_ceiling for c in chains])
    ceiling = CeilingEstimate(
        height_m=float(state.ceiling_height_m),
        albedo=float(state.ceiling_albedo),
        height_std_m=float(ceil[:, 0].std()) if len(ceil) else 0.0,
        albedo_std=float(ceil[:, 1].std()) if len(ceil) else 0.0,
    )
    scalars = {
        "num_facets": summarise_draws([c.trace_num_facets for c in chains]),
        "ceiling_height_m": summarise_draws([c.trace_ceiling[:, 0] for c in chains]),
        "log_posterior": summarise_draws([c.trace_log_posterior for c in chains]),
    }
    acceptance: dict[str, list[int]] = {}
    for c in chains:
        for kind, (acc, tot) in c.acceptance.items():
            a = acceptance.setdefault(kind, [0, 0])
            a[0] += acc
            a[1] += tot
    fit = post.fit_statistics(state)  # goodness of fit, nuisance terms at posterior mean
    ceiling_delta = ceiling_support(post, state)
    nuisance = prepared.levels[-1][1].nuisance
    dependent = (
        *(("interreflection",) if d.tail_std > 0 else ()),
        *(("occluded_ceiling",) if d.occl_std > 0 else ()),
        *(("relay_band",) if d.band_std > 0 else ()),
    )
    terms = (*nuisance.names, *dependent) if nuisance else ()
    irf_fwhm = s.irf_fwhm_s if measurement.irf is None and s.irf_fwhm_s else None
    settings = s.to_dict()
    settings["seed"] = seed
    model = ModelInfo(
        gain=float(d.gain),
        bin_width_s=float(d.bin_width_s),
        first_bin_s=float(d.first_bin_s),
        time_rebin=int(s.time_rebin),
        width_factor=float(s.width_factor),
        irf_fwhm_s=irf_fwhm,
        irf_from_measurement=measurement.irf is not None,
        min_range_m=float(d.min_range_m),
        range_step_m=float(d.range_step_m),
        likelihood=s.likelihood,
        spots_left_out=(0,) if offset else (),
        extra={
            "nuisance": {
                "terms": list(terms),
                **nuisance.estimates,
                **(
                    {"interreflection_length_m": float(s.interreflection_length_m)}
                    if d.tail_std > 0
                    else {}
                ),
                **(
                    {
                        "relay_band": {
                            "elevation_deg": float(s.relay_band_elevation_deg),
                            "width_deg": float(s.relay_band_width_deg),
                            "follows_facets": True,
                            "gain_positive": bool(d.band_positive),
                        }
                    }
                    if d.band_std > 0
                    else {}
                ),
                "posterior_mean": {
                    name: [float(x) for x in fit.nuisance[:, j]] for j, name in enumerate(terms)
                },
            }
        }
        if nuisance is not None
        else {},
    )
    no_ceiling = (
        []
        if ceiling_delta >= s.min_delta_loglik
        else [
            "no ceiling light in the data: removing the ceiling changes the log-likelihood "
            f"by {ceiling_delta:.2f} (< min_delta_loglik {s.min_delta_loglik:g}); "
            "its height is not determined"
        ]
    )
    notes = (
        no_ceiling
        + list(prepared.notes)
        + [f"nuisance term left out: {n}" for n in (nuisance.notes if nuisance is not None else ())]
        + [
            f"wedge {int(d.wedge_index[k]) + offset}: posterior means did not fit, "
            "MAP values reported"
            for k in fs.fallback
        ]
        + facet_notes(facets)
    )
    diagnostics = {
        "rhat": {k: _number(v.rhat) for k, v in scalars.items()},
        "ess_bulk": {k: _number(v.ess_bulk) for k, v in scalars.items()},
        "ess_tail": {k: _number(v.ess_tail) for k, v in scalars.items()},
        "rhat_method": "rank-normalised split R-hat, bulk and tail ESS (Vehtari et al. 2021)",
        "num_chains": len(chains),
        "acceptance": {k: (a / t if t else 0.0) for k, (a, t) in acceptance.items()},
        "map_log_posterior": float(fs.best.map_log_posterior),
        "chains_map_log_posterior": [float(c.map_log_posterior) for c in chains],
        "num_samples": int(sum(len(c.samples) for c in chains)),
        "levels": [
            {
                "num_wedges": int(dd.num_wedges),
                "num_bins": int(dd.num_bins),
                "moves_per_chain": int(s.iterations * dd.num_wedges),
            }
            for dd, _ in prepared.levels
        ],
        "notes": notes,
        "ceiling_delta_loglik": ceiling_delta,
        "ceiling_detected": bool(ceiling_delta >= s.min_delta_loglik),
        "fit": {
            "chi2_per_dof": fit.overall,
            "wedge_chi2_per_dof": [float(x) for x in fit.chi2_per_dof],
            "wedge_chi2": [float(x) for x in fit.chi2],
            "wedge_dof": [float(x) for x in fit.dof],
        },
    }
    return Reconstruction(
        input=os.path.basename(measurement.provenance.source),
        wedges=wedges,
        ceiling=ceiling,
        facets=tuple(facets),
        runtime_s=float(runtime_s),
        settings=settings,
        model=model.to_dict(),
        diagnostics=diagnostics,
        timing=dict(timing or {}),
    )
