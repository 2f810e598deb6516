"""The one seam between the live reconstruction and :mod:`erti.inference`.

Everything :mod:`erti.live` uses from the sampler goes through this module, so that a
change of the inference package's layout (moves, the sampler driver, the result
assembly) is adapted here alone. Nothing here adds behaviour: each function is the
inference package's own piece, called the way :func:`erti.inference.run.reconstruct`
calls it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from erti.inference.assemble import facet_light_diagnostics
from erti.inference.init import _ceiling_fit_score, band_fields, tail_fields, wall_templates
from erti.inference.levels import build_moves, build_posterior
from erti.inference.nuisance import build_nuisance, gate_efficiency, marginal_terms
from erti.inference.posterior import LevelData, Posterior
from erti.inference.sampler import ChainResult, run_chain
from erti.inference.settings import ReconstructionSettings, load_settings
from erti.inference.state import State
from erti.inference.summary import (
    coherent_estimates,
    facet_statistics,
    postprocess_map,
    split_rhat,
)

__all__ = [
    "ChainResult",
    "LevelData",
    "Posterior",
    "ReconstructionSettings",
    "Run",
    "State",
    "ceiling_fit_score",
    "level_data",
    "load_settings",
    "make_posterior",
    "make_state",
    "nuisance_fields",
    "run_moves",
    "split_rhat",
    "summarise",
    "wall_templates",
]


class Run(NamedTuple):
    """What one warm-started sampler run produced.

    Attributes
    ----------
    map_state : State
        Highest-posterior state visited after burn-in (the final state if none).
    samples : list of (ndarray (m,), ndarray (m, 4))
        Wedge indices (local to the run's posterior) and transformed rows per record.
    trace_ceiling : ndarray of shape (num_records, 2)
    trace_log_posterior, trace_num_facets : ndarray of shape (num_records,)
    acceptance : dict
        ``{kind: [accepted, proposed]}``.
    """

    map_state: State
    samples: list
    trace_ceiling: np.ndarray
    trace_log_posterior: np.ndarray
    trace_num_facets: np.ndarray
    acceptance: dict


def relay_band_fields(settings, centres_m, irf, efficiency, gain, half_angle_rad) -> dict:
    """The facet-following relay band's :class:`LevelData` fields, as the batch level setup
    makes them (:func:`erti.inference.init.band_fields`; empty unless it is on)."""
    return band_fields(settings, centres_m, irf, efficiency, gain, half_angle_rad)


def level_data(**fields) -> LevelData:
    """A :class:`LevelData` from its fields (the live data preparation fills them)."""
    return LevelData(**fields)


def make_posterior(data: LevelData, settings: ReconstructionSettings) -> Posterior:
    """The posterior of ``data`` with the settings' prior (as the batch levels build it)."""
    return build_posterior(data, settings)


def make_state(
    post: Posterior, F: np.ndarray, n: np.ndarray, ceiling_height_m: float, ceiling_albedo: float
) -> State:
    """A state of ``post`` with its cached likelihood and prior terms computed."""
    return post.make_state(F, n, ceiling_height_m, ceiling_albedo)


def _moves(post: Posterior, s: ReconstructionSettings, with_ceiling: bool):
    ceiling_moves = [n for n, w in s.move_weights.items() if n.startswith("ceiling") and w > 0]
    if not with_ceiling and ceiling_moves:  # every move that changes the ceiling
        s = s.replace(move_weights={**s.move_weights, **dict.fromkeys(ceiling_moves, 0.0)})
    return build_moves(post, s)


def run_moves(
    post: Posterior,
    state: State,
    settings: ReconstructionSettings,
    num_moves: int,
    rng: np.random.Generator,
    *,
    burn_in: int,
    thin: int,
    with_ceiling: bool,
) -> Run:
    """Run ``num_moves`` moves of the settings' move mix from ``state``.

    ``with_ceiling=False`` leaves the ceiling fixed (a window of a few wedges says
    little about it; the full refreshes move it).
    """
    moves, weights = _moves(post, settings, with_ceiling)
    res = run_chain(post, state, moves, weights, num_moves, rng, burn_in=burn_in, thin=thin)
    return Run(
        map_state=res.map_state,
        samples=res.samples,
        trace_ceiling=res.trace_ceiling,
        trace_log_posterior=res.trace_log_posterior,
        trace_num_facets=res.trace_num_facets,
        acceptance=res.acceptance,
    )


def summarise(
    post: Posterior,
    state: State,
    samples: list,
    trace_ceiling: np.ndarray,
    settings: ReconstructionSettings,
) -> tuple[State, list[dict], list[int]]:
    """Post-process a MAP state and give its facets' posterior statistics.

    The batch reconstruction's own steps (:mod:`erti.inference.summary`): negligible
    facets removed, per-facet existence probability, mean and std from ``samples``,
    the MAP values kept where the means do not fit.

    Returns
    -------
    state : State
        The post-processed MAP.
    stats : list of dict
        Per facet (wedge order): ``wedge`` (local), ``map``, ``mean``, ``std`` (physical
        rows of 4) and ``existence``, as :func:`erti.inference.summary.facet_statistics`,
        and ``light``, the facet's own light and shadow
        (:func:`erti.inference.assemble.facet_light_diagnostics`).
    fallback : list of int
        Wedges (local indices) reported at their MAP values.
    """
    s = settings
    state = postprocess_map(
        state, post, min_height_m=s.min_height_m, min_delta_loglik=s.min_delta_loglik
    )
    chain = ChainResult(
        final=state,
        map_state=state,
        map_log_posterior=post.log_posterior(state),
        trace_log_posterior=np.zeros(len(samples)),
        trace_num_facets=np.zeros(len(samples), np.int64),
        trace_ceiling=np.asarray(trace_ceiling, float).reshape(-1, 2),
        samples=samples,
    )
    stats = facet_statistics(state, post, [chain], match_radius_m=s.match_radius_m)
    stats, fallback = coherent_estimates(stats, post, state, s.max_mean_loglik_loss)
    lights = facet_light_diagnostics(post, state)
    plain = [
        {
            "wedge": f.wedge,
            "map": f.map,
            "mean": f.mean,
            "std": f.std,
            "existence": f.existence,
            "light": light,
        }
        for f, light in zip(stats, lights, strict=True)
    ]
    return state, plain, fallback


def ceiling_fit_score(y, inv_var, half_angle, t0, bw, irf, ranges, z) -> tuple[float, float]:
    """Summed chi^2 reduction of "best wall + ceiling at height ``z``" fits over wedges,
    and the median ceiling amplitude (the batch initialisation's ceiling score)."""
    return _ceiling_fit_score(y, inv_var, half_angle, t0, bw, irf, ranges, z)


def nuisance_fields(counts, y, inv_var, gate, centres_m, bin_width_s, irf, settings) -> dict:
    """The :class:`LevelData` nuisance fields of some wedges, estimated as the batch level
    setup does (:func:`erti.inference.nuisance.build_nuisance` on these wedges' data).

    Parameters
    ----------
    counts : ndarray of shape (L + 1, T)
        The wedges' spot histograms (rebinned; rate-normalised for unequal dwells).
    y, inv_var : ndarray of shape (L, T)
    gate : ndarray of shape (T,), bool
    centres_m : ndarray of shape (T,)
    bin_width_s : float
    irf : ndarray
    settings : ReconstructionSettings

    Returns
    -------
    dict
        ``nuis_basis``, ``nuis_bw``, ``nuis_a_inv``, ``nuis_b0``, ``nuis_const``,
        ``nuis_mean``, ``nuis_std``, the tail's ``tail_decay``, ``tail_mean``, ``tail_std``;
        and ``fixed`` (L, T), the prior-mean nuisance signal
        the initial estimates remove from ``y``.
    """
    s = settings
    nuis = build_nuisance(
        counts,
        y,
        inv_var,
        gate,
        centres_m,
        bin_width_s,
        irf,
        pedestal=s.pedestal,
        late_light=s.late_light,
        visible_shift=s.visible_shift,
        relay_band=s.relay_band_params,
    )
    bw_, a_inv, b0, const = marginal_terms(nuis.basis, nuis.prior_mean, nuis.prior_std, y, inv_var)
    eff = gate_efficiency(counts, gate, centres_m)
    return {
        "nuis_basis": np.ascontiguousarray(nuis.basis),
        "nuis_bw": bw_,
        "nuis_a_inv": a_inv,
        "nuis_b0": b0,
        "nuis_const": const,
        "nuis_mean": np.ascontiguousarray(nuis.prior_mean),
        "nuis_std": np.ascontiguousarray(nuis.prior_std),
        "fixed": np.einsum("lj,ljt->lt", nuis.prior_mean, nuis.basis),
        **tail_fields(bin_width_s, s, eff),
    }
