"""Building and running the resolution levels of the sampler.

Building (settings -> what a chain needs):

* :func:`prepare_levels`: the measurement's levels (a corrupted first wedge left out,
  the coarse level of adjacent spot pairs, then the fine level), each a
  :class:`~erti.inference.posterior.LevelData` and an initial guess;
* :func:`build_posterior`: a level's posterior from its data and the settings;
* :func:`build_moves`: the registered moves (:data:`erti.inference.moves.MOVES`) with
  their weights from the settings;
* :func:`initial_state` and :func:`carry_state`: the start of the first level (one
  matched-filter facet per wedge), and a level's start from the previous level's MAP.

Running (:func:`run_levels` one chain through every level; :func:`run_chains` several
in parallel worker processes): every input is passed explicitly as a picklable
:class:`ChainJob`, so workers may be forked or spawned.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue as queue_module
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from erti.errors import ErtiError
from erti.inference.init import InitialGuess, prepare_level
from erti.inference.moves import MOVES, Move
from erti.inference.posterior import LevelData, Posterior
from erti.inference.prior import CeilingPrior, PriorParams
from erti.inference.sampler import ChainResult, run_chain
from erti.inference.settings import MAX_CHAINS, ReconstructionSettings
from erti.inference.state import State
from erti.inference.tempering import geometric_ladder, run_tempered
from erti.inference.transforms import o_from_orientation, orientation_from_o
from erti.measurement import Measurement
from erti.preprocess import detect_corrupted_first_wedge, difference, rebin_time

__all__ = [
    "ChainJob",
    "ChainOutput",
    "PreparedLevels",
    "build_moves",
    "build_posterior",
    "carry_state",
    "initial_state",
    "prepare_levels",
    "run_chains",
    "run_levels",
    "single_threaded_blas",
]


def single_threaded_blas():
    """Context manager: BLAS on one thread.

    The level preparation multiplies many small matrices (templates x wedges); a
    multi-threaded BLAS spends most of its time synchronising threads there: on
    staircase_30s the preparation took 2.1 CPU-seconds with OpenBLAS's threads and
    0.26 with one (``benchmarks/convergence.py``, docs/inference.md).
    """
    return threadpool_limits(limits=1, user_api="blas")


@dataclass(frozen=True)
class PreparedLevels:
    """The levels of one measurement, coarse to fine.

    Attributes
    ----------
    levels : tuple of (LevelData, InitialGuess)
    measurement : Measurement
        The measurement the levels were built from (corrupted spots left out).
    wedge_offset : int
        Wedges left out at the start (0 or 1): add to a level's wedge index to get
        the original numbering.
    notes : tuple of str
        What was done and why (for the result's diagnostics).
    seconds : float
        Wall time of the preparation.
    cpu_seconds : float
        CPU time of the preparation (this process).
    """

    levels: tuple[tuple[LevelData, InitialGuess], ...]
    measurement: Measurement
    wedge_offset: int
    notes: tuple[str, ...]
    seconds: float
    cpu_seconds: float = math.nan


def prepare_levels(measurement: Measurement, s: ReconstructionSettings) -> PreparedLevels:
    """Leave out a corrupted first wedge and prepare each resolution level.

    The coarse level (``levels == 2`` and at least 6 spots) estimates the ceiling and
    the data scale; the fine level reuses them (its gain half the coarse one: a coarse
    difference spans two fine wedges).
    """
    with single_threaded_blas():
        return _prepare_levels(measurement, s)


def _prepare_levels(measurement: Measurement, s: ReconstructionSettings) -> PreparedLevels:
    t0, c0 = time.perf_counter(), time.process_time()
    meas = measurement
    notes = []
    if s.drop_corrupted_first_wedge and meas.num_spots > 3:
        sig = difference(rebin_time(meas, s.time_rebin) if s.time_rebin > 1 else meas)
        if detect_corrupted_first_wedge(sig):
            meas = meas.replace(counts=meas.counts[1:], spot_angles_rad=meas.spot_angles_rad[1:])
            notes.append("first wedge corrupted by the wall edge: spot 0 left out")
    offset = measurement.num_wedges - meas.num_wedges
    if s.levels == 2 and meas.num_spots >= 6:
        coarse = prepare_level(meas, s, spot_factor=2)
        fine = prepare_level(
            meas,
            s,
            gain=coarse[0].gain / 2.0,
            ceiling=(coarse[1].ceiling_height_m, coarse[1].ceiling_albedo),
        )
        levels = (coarse, fine)
    else:
        levels = (prepare_level(meas, s),)
    levels = tuple((_writable(data), guess) for data, guess in levels)
    return PreparedLevels(
        levels,
        meas,
        offset,
        tuple(notes),
        time.perf_counter() - t0,
        time.process_time() - c0,
    )


def _writable(data: LevelData) -> LevelData:
    """``data`` with read-only arrays copied (e.g. from a measurement with spots left out).

    numba types read-only arrays differently, so they would compile (and cache) a second
    version of the whole sampler loop.
    """
    changes = {
        f: np.array(v)
        for f, v in zip(data._fields, data, strict=True)
        if isinstance(v, np.ndarray) and not v.flags.writeable
    }
    return data._replace(**changes) if changes else data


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
        visible_only=s.visible_facets_only,
        soft_core_cells=max(int(round(s.soft_core_m / step)), 0),
        soft_core_penalty=float(s.soft_core_penalty),
    )
    capacity = min(data.num_cells // hc + 1, 32)
    return Posterior(
        data,
        prior,
        ceiling_prior=CeilingPrior(
            s.ceiling_height_shape,
            s.ceiling_height_scale_m,
            s.ceiling_albedo_shape,
            s.ceiling_albedo_scale,
        ),
        likelihood=s.likelihood,
        capacity=capacity,
    )


def build_moves(post: Posterior, s: ReconstructionSettings) -> tuple[list[Move], list[float]]:
    """The registered moves with positive weight, in the order of ``s.move_weights``."""
    names = [n for n, w in s.move_weights.items() if w > 0]
    return [MOVES[n].from_settings(post, s) for n in names], [
        float(s.move_weights[n]) for n in names
    ]


def initial_state(post: Posterior, guess: InitialGuess) -> State:
    """One matched-filter facet per wedge (where one stands out) and the fitted ceiling.

    Facets start fronto-parallel at 95 % of the ceiling height, their albedo clipped to
    ``[0.05, 20]``. With a column that follows the facets besides the tail (the
    occluded ceiling, docs/model.md N.8, or the facet-following relay band, N.7) they
    start at the height prior's median (``exp(log_height_mean)``) instead: such a column
    lets a tall facet stand for a low object and the wall behind it (it restores the
    hidden ceiling, or its band mimics the object's light), and chains started tall
    stayed there (growing a wall is one easy step, splitting a tall facet is not).
    """
    d = post.data
    log_h0 = math.log(0.95 * guess.ceiling_height_m) if guess.ceiling_height_m > 0 else 0.0
    if d.occl_std > 0 or d.band_std > 0 or not guess.ceiling_height_m > 0:
        log_h0 = float(post.prior.mark_mean[1])
        if guess.ceiling_height_m > 0:
            log_h0 = min(log_h0, math.log(0.95 * guess.ceiling_height_m))
    F = np.zeros((d.num_wedges, post.capacity, 4))
    n = np.zeros(d.num_wedges, np.int64)
    for k in range(d.num_wedges):
        r = guess.facet_range_m[k]
        if not np.isfinite(r):
            continue
        t = float(np.clip(round((r - d.min_range_m) / d.range_step_m), 0, d.num_cells - 1))
        albedo = float(np.clip(guess.facet_albedo[k], 0.05, 20.0))
        F[k, 0] = [t, math.log(albedo), log_h0, 0.0]
        n[k] = 1
    return post.make_state(F, n, guess.ceiling_height_m, guess.ceiling_albedo)


def carry_state(coarse_post: Posterior, coarse: State, fine_post: Posterior) -> State:
    """Carry a state of one level to another: each fine wedge inherits the facets of the
    coarse wedge containing its bisector (range, albedo, height kept; orientation
    re-expressed about the fine bisector, clamped as in :mod:`erti.inference.transforms`)."""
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
            phi = orientation_from_o(row[3], phi_max) + cd.bisectors_rad[j] - b
            F[k, m] = [t, row[1], row[2], o_from_orientation(phi, phi_max)]
            m += 1
        n[k] = m
    return fine_post.make_state(F, n, coarse.ceiling_height_m, coarse.ceiling_albedo)


@dataclass(frozen=True)
class ChainJob:
    """Everything a chain needs, picklable (sent to worker processes as is).

    Attributes
    ----------
    settings : ReconstructionSettings
    levels : tuple of (LevelData, InitialGuess)
        Coarse to fine (:attr:`PreparedLevels.levels`).
    """

    settings: ReconstructionSettings
    levels: tuple[tuple[LevelData, InitialGuess], ...]

    @property
    def moves_per_chain(self) -> int:
        """Moves of one chain over every level."""
        return sum(self.settings.iterations * d.num_wedges for d, _ in self.levels)


@dataclass(frozen=True)
class ChainOutput:
    """One chain's result at every level, with the wall and CPU time of each level (s)."""

    chain: int
    levels: tuple[ChainResult, ...]
    seconds: tuple[float, ...]
    cpu_seconds: tuple[float, ...] = ()


def run_levels(
    job: ChainJob,
    seed: np.random.SeedSequence | int,
    *,
    chain: int = 0,
    progress: Callable[[int], None] | None = None,
) -> ChainOutput:
    """Run one chain through every level of ``job``.

    Each level runs ``iterations * num_wedges`` moves, the first ``burn_in_fraction``
    of them burn-in, recording one sample every ``thin * num_wedges`` moves; the first
    level starts from :func:`initial_state`, each next one from the previous MAP
    (:func:`carry_state`). With ``tempering_rungs > 1`` each level runs replica exchange
    (:func:`erti.inference.tempering.run_tempered`) and keeps the cold replica.

    Parameters
    ----------
    job : ChainJob
    seed : SeedSequence or int
        The chain's random stream.
    chain : int
        The chain's number (carried into the output).
    progress : callable, optional
        Called with the number of moves done since the last call (about every 1000).
    """
    s = job.settings
    rng = np.random.default_rng(seed)
    results, seconds, cpu = [], [], []
    state, prev_post = None, None
    for data, guess in job.levels:
        t0, c0 = time.perf_counter(), time.process_time()
        post = build_posterior(data, s)
        moves, weights = build_moves(post, s)
        state = initial_state(post, guess) if state is None else carry_state(prev_post, state, post)
        num_moves = s.iterations * data.num_wedges
        last = [0]

        def level_progress(done: int, last=last) -> None:
            if progress is not None:
                progress(done - last[0])
                last[0] = done

        burn, thin = int(s.burn_in_fraction * num_moves), s.thin * data.num_wedges
        if s.tempering_rungs > 1:
            tempered = run_tempered(
                post,
                state,
                moves,
                weights,
                num_moves,
                rng,
                betas=geometric_ladder(s.tempering_rungs, s.tempering_max_temperature),
                swap_every=s.tempering_swap_every * data.num_wedges,
                burn_in=burn,
                thin=thin,
                progress=level_progress,
            )
            res = tempered.chain
            res.acceptance["swap"] = [int(v) for v in tempered.swaps.sum(axis=0)]
        else:
            res = run_chain(
                post,
                state,
                moves,
                weights,
                num_moves,
                rng,
                burn_in=burn,
                thin=thin,
                progress=level_progress,
                anneal_temperature=s.anneal_temperature,
                anneal_moves=int(s.anneal_fraction * burn),
            )
        level_progress(num_moves)
        results.append(res)
        seconds.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        state, prev_post = res.map_state, post
    return ChainOutput(chain, tuple(results), tuple(seconds), tuple(cpu))


def _worker(job: ChainJob, chains: Sequence[int], seeds, results, counter) -> None:
    """Worker process: run ``chains`` (with their ``seeds``) and put each output.

    SIGTERM ends the worker at once (the parent terminates workers on interruption) and
    SIGINT is ignored (a Ctrl-C reaches the whole process group; the parent handles it).
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def progress(moves: int) -> None:
        with counter.get_lock():
            counter.value += moves

    try:
        for c, seed in zip(chains, seeds, strict=True):
            results.put(run_levels(job, seed, chain=c, progress=progress))
    except BaseException as exc:  # report, so that the parent does not wait forever
        results.put(exc)


def run_chains(
    job: ChainJob,
    seed: int | None,
    *,
    num_chains: int,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    start_method: str | None = None,
) -> list[ChainOutput]:
    """Run ``num_chains`` chains of ``job``, in parallel worker processes if cores allow.

    Chain ``c`` uses stream ``c`` of ``SeedSequence(seed).spawn(num_chains)``, so the
    result does not depend on the number of workers. If the caller is interrupted
    (KeyboardInterrupt, SystemExit), the workers are terminated before the exception
    propagates.

    Parameters
    ----------
    job : ChainJob
    seed : int or None
    num_chains : int
    workers : int, optional
        Worker processes (default: ``min(num_chains, os.cpu_count())``); 1 runs the
        chains in this process.
    progress : callable, optional
        ``progress(done_moves, total_moves)``, about ten times a second.
    start_method : str, optional
        ``"fork"``, ``"spawn"`` or ``"forkserver"``; default ``"fork"`` where available
        (workers start at once, with the compiled kernels loaded), else ``"spawn"``.

    Returns
    -------
    list of ChainOutput
        In chain order.
    """
    if not 1 <= num_chains <= MAX_CHAINS:
        raise ErtiError(f"chains must be between 1 and {MAX_CHAINS}, got {num_chains}")
    seeds = np.random.SeedSequence(seed).spawn(num_chains)
    total = num_chains * job.moves_per_chain
    if workers is None:
        workers = min(num_chains, os.cpu_count() or 1)
    workers = max(1, min(workers, num_chains))
    if workers == 1:
        done = [0]

        def local(moves: int) -> None:
            done[0] += moves
            if progress is not None:
                progress(min(done[0], total), total)

        outs = [run_levels(job, seeds[c], chain=c, progress=local) for c in range(num_chains)]
        return outs
    if start_method is None:
        start_method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(start_method)
    counter = ctx.Value("q", 0)
    results = ctx.Queue()
    procs = []
    for w in range(workers):
        mine = list(range(w, num_chains, workers))
        p = ctx.Process(
            target=_worker,
            args=(job, mine, [seeds[c] for c in mine], results, counter),
            daemon=True,
        )
        procs.append(p)
    outs: dict[int, ChainOutput] = {}
    try:
        for p in procs:
            p.start()
        while len(outs) < num_chains:
            try:
                item = results.get(timeout=0.1)
            except queue_module.Empty:
                if progress is not None:
                    progress(min(counter.value, total), total)
                if not any(p.is_alive() for p in procs) and results.empty():
                    raise RuntimeError("a chain worker died without a result") from None
                continue
            if isinstance(item, BaseException):
                raise item
            outs[item.chain] = item
        for p in procs:
            p.join()
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            if p.pid is not None:
                p.join(timeout=1.0)
                if p.is_alive():
                    p.kill()
        results.close()
    if progress is not None:
        progress(total, total)
    return [outs[c] for c in range(num_chains)]
