"""The reconstruction pipeline: levels, chains in parallel, and the result.

``reconstruct(measurement, settings, seed=...)``:

1. leave out a first wedge corrupted by the wall edge (erti-model.md section 2);
2. **coarse level** (adjacent spot pairs summed, time rebinned): estimate ceiling and
   data scale, start from one matched-filter facet per wedge, run
   ``iterations * num_wedges`` moves;
3. **fine level** (full angular resolution), seeded with the coarse MAP, the same
   budget; the first ``burn_in_fraction`` of each level is burn-in;
4. each of ``chains`` independent chains (streams from ``SeedSequence(seed).spawn``)
   runs both levels, in parallel processes;
5. the MAP over chains is post-processed and summarised with per-facet posterior
   statistics and R-hat (:mod:`erti.inference.summary`).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from erti.geometry import facet_endpoints
from erti.inference.init import InitialGuess, prepare_level
from erti.inference.moves import BirthDeath, CeilingMove, DilateErode, Mark, Shift
from erti.inference.posterior import LevelData, Posterior
from erti.inference.prior import PriorParams
from erti.inference.sampler import ChainResult, run_chain
from erti.inference.settings import ReconstructionSettings
from erti.inference.state import State
from erti.inference.summary import (
    coherent_estimates,
    facet_statistics,
    postprocess_map,
    split_rhat,
)
from erti.measurement import Measurement
from erti.preprocess import detect_corrupted_first_wedge, difference, rebin_time
from erti.reconstruction import CeilingEstimate, FacetEstimate, Reconstruction, WedgeInfo

__all__ = ["build_posterior", "reconstruct"]

_MOVE_ORDER = ("birth_death", "dilate_erode", "shift", "mark", "ceiling")


def build_posterior(data: LevelData, s: ReconstructionSettings) -> Posterior:
    """The posterior of one level from its data and the settings' hyperparameters."""
    step = data.range_step_m
    w = max(int(round(s.box_half_range_m / step)), 0)
    hc = max(int(round(s.hard_core_m / step)), 1)
    prior = PriorParams(
        log_beta=math.log(s.facets_per_wedge / data.num_cells),
        eta_per_cell=s.area_interaction / (3 * (2 * w + 1)),
        box_half_cells=w,
        hard_core_cells=hc,
        neighbour_cells=max(int(round(s.neighbour_range_m / step)), 0),
        mark_mean=np.array([s.log_albedo_mean, s.log_height_mean, 0.0]),
        mark_std=np.array([s.log_albedo_std, s.log_height_std, s.orientation_std]),
        mark_step_std=np.array(
            [s.log_albedo_step_std, s.log_height_step_std, s.orientation_step_std]
        ),
        orientation_max_rad=s.orientation_max_rad,
        bisectors_rad=np.ascontiguousarray(data.bisectors_rad),
        num_cells=data.num_cells,
        min_range_m=data.min_range_m,
        range_step_m=data.range_step_m,
    )
    capacity = min(data.num_cells // hc + 1, 32)
    return Posterior(
        data,
        prior,
        ceiling_prior=(
            s.ceiling_height_shape,
            s.ceiling_height_scale_m,
            s.ceiling_albedo_shape,
            s.ceiling_albedo_scale,
        ),
        likelihood=s.likelihood,
        capacity=capacity,
    )


def _moves(post: Posterior, s: ReconstructionSettings):
    step = post.data.range_step_m
    table = {
        "birth_death": BirthDeath(post),
        "dilate_erode": DilateErode(post, int(round(s.dilate_offset_m / step))),
        "shift": Shift(post, s.shift_std_m / step),
        "mark": Mark(s.mark_step_std),
        "ceiling": CeilingMove(s.ceiling_step_std),
    }
    names = [n for n in _MOVE_ORDER if s.move_weights.get(n, 0) > 0]
    return [table[n] for n in names], [s.move_weights[n] for n in names]


def _initial_state(post: Posterior, guess: InitialGuess) -> State:
    d = post.data
    F = np.zeros((d.num_wedges, post.capacity, 4))
    n = np.zeros(d.num_wedges, np.int64)
    for k in range(d.num_wedges):
        r = guess.facet_range_m[k]
        if not np.isfinite(r):
            continue
        t = float(np.clip(round((r - d.min_range_m) / d.range_step_m), 0, d.num_cells - 1))
        albedo = float(np.clip(guess.facet_albedo[k], 0.05, 20.0))
        F[k, 0] = [t, math.log(albedo), math.log(0.95 * guess.ceiling_height_m), 0.0]
        n[k] = 1
    return post.make_state(F, n, guess.ceiling_height_m, guess.ceiling_albedo)


def _seed_fine(coarse_post: Posterior, coarse: State, fine_post: Posterior) -> State:
    """Carry the coarse MAP to the fine wedges: each fine wedge inherits the facets of
    the coarse wedge containing its bisector (range, albedo, height kept; orientation
    re-expressed about the fine bisector)."""
    cd, fd = coarse_post.data, fine_post.data
    phi_max = fine_post.prior.orientation_max_rad
    F = np.zeros((fd.num_wedges, fine_post.capacity, 4))
    n = np.zeros(fd.num_wedges, np.int64)
    for k in range(fd.num_wedges):
        b = fd.bisectors_rad[k]
        inside = np.flatnonzero((cd.wedge_edges_rad[:, 0] <= b) & (b <= cd.wedge_edges_rad[:, 1]))
        j = int(inside[0]) if inside.size else int(np.argmin(np.abs(cd.bisectors_rad - b)))
        rows = coarse.wedge_rows(j)
        m = 0
        for row in rows[: fine_post.capacity]:
            r = cd.min_range_m + row[0] * cd.range_step_m
            t = round((r - fd.min_range_m) / fd.range_step_m)
            if not 0 <= t < fd.num_cells:
                continue
            phi = phi_max * math.tanh(row[3]) + cd.bisectors_rad[j] - b
            phi = float(np.clip(phi, -0.99 * phi_max, 0.99 * phi_max))
            F[k, m] = [t, row[1], row[2], math.atanh(phi / phi_max)]
            m += 1
        n[k] = m
    return fine_post.make_state(F, n, coarse.ceiling_height_m, coarse.ceiling_albedo)


# Module-level slot for data shared with forked worker processes (set before forking).
_JOB: dict = {}


def _run_levels(chain: int, seed_seq: np.random.SeedSequence) -> dict:
    """Run one chain through every level; returns picklable results."""
    s: ReconstructionSettings = _JOB["settings"]
    counter = _JOB.get("counter")
    rng = np.random.default_rng(seed_seq)
    results = []
    state = None
    prev_post = None

    def progress(k: int) -> None:
        if counter is not None:
            with counter.get_lock():
                counter.value += 1000

    for data, guess in _JOB["levels"]:
        post = build_posterior(data, s)
        moves, weights = _moves(post, s)
        if state is None:
            state = _initial_state(post, guess)
        else:
            state = _seed_fine(prev_post, state, post)
        num_moves = s.iterations * data.num_wedges
        burn = int(s.burn_in_fraction * num_moves)
        res = run_chain(
            post,
            state,
            moves,
            weights,
            num_moves,
            rng,
            burn_in=burn,
            thin=s.thin * data.num_wedges,
            progress=progress,
        )
        results.append(res)
        state, prev_post = res.map_state, post
    return {"chain": chain, "levels": results}


def _summary_level(post: Posterior, chains: list[ChainResult], s: ReconstructionSettings):
    best = max(chains, key=lambda c: c.map_log_posterior)
    state = postprocess_map(
        best.map_state, post, min_height_m=s.min_height_m, min_delta_loglik=s.min_delta_loglik
    )
    stats = facet_statistics(state, post, chains, match_radius_m=s.match_radius_m)
    fallback = coherent_estimates(stats, post, state, s.max_mean_loglik_loss)
    return best, state, stats, fallback


def reconstruct(
    measurement: Measurement,
    settings: ReconstructionSettings | None = None,
    *,
    seed: int | None = 0,
    progress: Callable[[int, int], None] | None = None,
    samples_path: str | os.PathLike | None = None,
) -> Reconstruction:
    """Reconstruct the hidden room from an ERTI measurement.

    Parameters
    ----------
    measurement : Measurement
    settings : ReconstructionSettings, optional
        Defaults match the 2020 reference's budget (3000 moves per wedge per level).
    seed : int or None
        Seed of the chains' ``SeedSequence``; the same seed gives the same result.
    progress : callable, optional
        ``progress(done_moves, total_moves)``, called from the main process about
        ten times a second while the chains run.
    samples_path : path-like, optional
        Also write the fine level's posterior samples there (HDF5, see
        :mod:`erti.inference.samples`).

    Returns
    -------
    Reconstruction
    """
    s = settings or ReconstructionSettings()
    t_start = time.perf_counter()
    meas = measurement
    notes = []
    if s.drop_corrupted_first_wedge and meas.num_spots > 3:
        sig = difference(rebin_time(meas, s.time_rebin) if s.time_rebin > 1 else meas)
        if detect_corrupted_first_wedge(sig):
            meas = meas.replace(counts=meas.counts[1:], spot_angles_rad=meas.spot_angles_rad[1:])
            notes.append("first wedge corrupted by the wall edge: spot 0 left out")
    offset = measurement.num_wedges - meas.num_wedges

    levels = []
    use_coarse = s.levels == 2 and meas.num_spots >= 6
    if use_coarse:
        coarse = prepare_level(meas, s, spot_factor=2)
        fine = prepare_level(
            meas,
            s,
            gain=coarse[0].gain / 2.0,
            ceiling=(coarse[1].ceiling_height_m, coarse[1].ceiling_albedo),
        )
        levels = [coarse, fine]
    else:
        levels = [prepare_level(meas, s)]
    total_moves = s.chains * sum(s.iterations * d.num_wedges for d, _ in levels)

    seeds = np.random.SeedSequence(seed).spawn(s.chains)
    _JOB.clear()
    _JOB.update(settings=s, levels=levels)
    workers = min(s.chains, os.cpu_count() or 1)
    try:
        if workers > 1 and "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            counter = ctx.Value("q", 0)
            _JOB["counter"] = counter  # inherited by the forked workers
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = [pool.submit(_run_levels, c, seeds[c]) for c in range(s.chains)]
                while not all(f.done() for f in futures):
                    if progress is not None:
                        progress(min(counter.value, total_moves), total_moves)
                    time.sleep(0.1)
                outs = [f.result() for f in futures]
        else:
            outs = []
            for c in range(s.chains):
                outs.append(_run_levels(c, seeds[c]))
                if progress is not None:
                    progress(
                        sum(s.iterations * d.num_wedges for d, _ in levels) * (c + 1), total_moves
                    )
    finally:
        _JOB.clear()
    if progress is not None:
        progress(total_moves, total_moves)

    fine_data = levels[-1][0]
    post = build_posterior(fine_data, s)
    fine_chains = [o["levels"][-1] for o in outs]
    best, state, stats, fallback = _summary_level(post, fine_chains, s)
    if samples_path is not None:
        from erti.inference.samples import write_samples

        write_samples(samples_path, fine_chains, post, wedge_offset=offset, state=state)
    runtime = time.perf_counter() - t_start
    notes += [
        f"wedge {int(fine_data.wedge_index[k]) + offset}: posterior means did not fit, "
        "MAP values reported"
        for k in fallback
    ]
    return _result(
        measurement,
        meas,
        s,
        seed,
        post,
        fine_chains,
        best,
        state,
        stats,
        levels,
        offset,
        runtime,
        notes,
    )


def _result(
    measurement, meas, s, seed, post, chains, best, state, stats, levels, offset, runtime, notes
) -> Reconstruction:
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
    keys = ("distance_m", "height_m", "albedo", "orientation_rad")
    for f in stats:
        k = f["wedge"]
        dist, height, albedo, phi = (float(x) for x in f["mean"])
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
                existence_probability=float(f["existence"]),
                std={key: float(v) for key, v in zip(keys, f["std"], strict=True)},
                map={key: float(v) for key, v in zip(keys, f["map"], strict=True)},
            )
        )
    ceil = np.concatenate([c.trace_ceiling for c in chains])
    ceiling = CeilingEstimate(
        height_m=float(state.ceiling_height_m),
        albedo=float(state.ceiling_albedo),
        height_std_m=float(ceil[:, 0].std()) if len(ceil) else 0.0,
        albedo_std=float(ceil[:, 1].std()) if len(ceil) else 0.0,
    )
    rhat = {
        "num_facets": split_rhat([c.trace_num_facets for c in chains]),
        "ceiling_height_m": split_rhat([c.trace_ceiling[:, 0] for c in chains]),
        "log_posterior": split_rhat([c.trace_log_posterior for c in chains]),
    }
    acceptance: dict[str, float] = {}
    for c in chains:
        for kind, (acc, tot) in c.acceptance.items():
            a = acceptance.setdefault(kind, [0, 0])
            a[0] += acc
            a[1] += tot
    irf_fwhm = None
    if measurement.irf is None and s.irf_fwhm_s:
        irf_fwhm = s.irf_fwhm_s
    settings = s.to_dict()
    settings["seed"] = seed
    fit = post.fit_statistics(state)  # goodness of fit, nuisance terms at posterior mean
    nuisance = levels[-1][1].nuisance
    notes = list(notes) + [f"nuisance term left out: {n}" for n in nuisance.notes]
    return Reconstruction(
        input=os.path.basename(measurement.provenance.source),
        wedges=wedges,
        ceiling=ceiling,
        facets=tuple(facets),
        runtime_s=float(runtime),
        settings=settings,
        model={
            "gain": float(d.gain),
            "bin_width_s": float(d.bin_width_s),
            "first_bin_s": float(d.first_bin_s),
            "time_rebin": int(s.time_rebin),
            "width_factor": float(s.width_factor),
            "irf_fwhm_s": irf_fwhm,
            "irf_from_measurement": measurement.irf is not None,
            "min_range_m": float(d.min_range_m),
            "range_step_m": float(d.range_step_m),
            "likelihood": s.likelihood,
            "spots_left_out": [0] if offset else [],
            "nuisance": {
                "terms": list(nuisance.names),
                **nuisance.estimates,
                "posterior_mean": {
                    name: [float(x) for x in fit.nuisance[:, j]]
                    for j, name in enumerate(nuisance.names)
                },
            },
        },
        diagnostics={
            "rhat": rhat,
            "acceptance": {k: (a / t if t else 0.0) for k, (a, t) in acceptance.items()},
            "map_log_posterior": float(best.map_log_posterior),
            "chains_map_log_posterior": [float(c.map_log_posterior) for c in chains],
            "num_samples": int(sum(len(c.samples) for c in chains)),
            "levels": [
                {
                    "num_wedges": int(dd.num_wedges),
                    "num_bins": int(dd.num_bins),
                    "moves_per_chain": int(s.iterations * dd.num_wedges),
                }
                for dd, _ in levels
            ],
            "notes": notes,
            "fit": {
                "chi2_per_dof": fit.overall,
                "wedge_chi2_per_dof": [float(x) for x in fit.chi2_per_dof],
                "wedge_chi2": [float(x) for x in fit.chi2],
                "wedge_dof": [float(x) for x in fit.dof],
            },
        },
    )
