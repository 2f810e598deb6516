"""The reconstruction pipeline: build the levels, run the chains, assemble the result.

``reconstruct(measurement, settings, seed=...)``:

1. **build** (:func:`erti.inference.levels.prepare_levels`): leave out a first wedge
   corrupted by the wall edge (docs/inference.md, section 1); the coarse level (adjacent spot
   pairs summed, time rebinned) estimates ceiling and data scale and starts from one
   matched-filter facet per wedge; the fine level (full angular resolution) is seeded
   with the coarse MAP;
2. **run** (:func:`erti.inference.levels.run_chains`): each of ``chains`` chains
   (streams from ``SeedSequence(seed).spawn``) runs ``iterations * num_wedges`` moves
   per level, the first ``burn_in_fraction`` of each level burn-in, in parallel worker
   processes;
3. **assemble** (:func:`erti.inference.assemble.assemble`): the MAP over chains,
   post-processed, with per-facet posterior statistics and chain diagnostics.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from erti.inference.assemble import assemble, summarise_fine_level
from erti.inference.levels import ChainJob, build_posterior, prepare_levels, run_chains
from erti.inference.settings import ReconstructionSettings
from erti.limits import check_memory, reconstruction_memory_bytes
from erti.measurement import Measurement
from erti.reconstruction import Reconstruction

__all__ = ["build_posterior", "reconstruct"]


def reconstruct(
    measurement: Measurement,
    settings: ReconstructionSettings | None = None,
    *,
    seed: int | None = 0,
    progress: Callable[[int, int], None] | None = None,
    samples_path: str | os.PathLike | None = None,
    workers: int | None = None,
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
    workers : int, optional
        Worker processes for the chains (default: one per chain, at most one per core).

    Returns
    -------
    Reconstruction
        ``timing`` holds the wall-time split: ``initialisation_s``,
        ``sampling_s`` (the chains, in parallel), ``levels_s`` (per level, the slowest
        chain), ``summary_s``, and the CPU seconds of each (``*_cpu_s``).
    """
    s = settings or ReconstructionSettings()
    # refuse, before any allocation, work beyond the memory budget (docs/limits.md)
    check_memory(
        reconstruction_memory_bytes(measurement, s),
        "reconstructing it with these settings (range grid, templates, samples)",
        str(measurement.provenance.source),
    )
    t_start = time.perf_counter()
    prepared = prepare_levels(measurement, s)
    job = ChainJob(s, prepared.levels)
    t_run = time.perf_counter()
    outputs = run_chains(job, seed, num_chains=s.chains, workers=workers, progress=progress)
    t_summary, c_summary = time.perf_counter(), time.process_time()
    summary = summarise_fine_level(prepared, outputs, s)
    if samples_path is not None:
        from erti.inference.samples import write_samples

        write_samples(
            samples_path,
            summary.chains,
            summary.posterior,
            wedge_offset=prepared.wedge_offset,
            state=summary.state,
        )
    t_end = time.perf_counter()
    timing = {
        "initialisation_s": prepared.seconds,
        "sampling_s": t_summary - t_run,
        "levels_s": [max(o.seconds[i] for o in outputs) for i in range(len(prepared.levels))],
        "summary_s": t_end - t_summary,
        # CPU seconds: on an idle machine with a core per chain, the wall time is about
        # initialisation + the slowest chain's levels + summary
        "initialisation_cpu_s": prepared.cpu_seconds,
        "levels_cpu_s": [
            max(o.cpu_seconds[i] for o in outputs) for i in range(len(prepared.levels))
        ],
        "summary_cpu_s": time.process_time() - c_summary,
    }
    return assemble(
        measurement,
        prepared,
        outputs,
        s,
        seed=seed,
        runtime_s=t_end - t_start,
        summary=summary,
        timing=timing,
    )
