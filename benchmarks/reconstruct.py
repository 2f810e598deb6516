"""Time ``erti.inference.run.reconstruct`` on staircase_30s at the default settings.

Reconstructs ``staircase_30s.mat`` (from ``../shared/data/erti2020`` relative to the repo
root, or ``--data DIR``) with the default settings (the 2020 reference's budget: 3000
moves per wedge per level, 2 levels, 2 chains in parallel), seed 0:

* one **cold** run first (the first call in a fresh process: numba compiles its kernels,
  or loads them from its on-disk cache; ``--fresh-cache`` points numba at an empty cache
  folder so that the cold run includes the full compilation);
* ``--repeats`` **warm** runs (default 3): median, min and max wall time;
* the machine (cores, CPU model, load average, numpy/numba versions), moves per second,
  the staircase step heights found (:mod:`erti.steps`) and the authors' reference time.

``--profile`` also prints where the time goes, measured from outside the pipeline: the
level preparation (:func:`erti.inference.init.prepare_level`) of each level, then one
chain's sampling per level run serially, and the MAP post-processing and posterior
statistics.

Run: ``.venv/bin/python benchmarks/reconstruct.py [--repeats N] [--profile] [--set KEY=VALUE]``
(``--set`` times an option, e.g. ``--set relay_band_follows_facets=true``).
Prints only; never asserts on time.
"""

from __future__ import annotations

import argparse
import atexit
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
#: The brief's figure for the authors' MATLAB code on this file on a 2-core machine (s).
REFERENCE_WALL_S = 300.0


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _machine() -> None:
    import numba
    import numpy

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"machine:  {os.cpu_count()} cores, {_cpu_model()}")
    print(f"          load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (shared machine)")
    print(
        f"software: Python {platform.python_version()}, numpy {numpy.__version__}, "
        f"numba {numba.__version__}"
    )


def _cpu_s() -> float:
    """CPU seconds of this process and its reaped children (the chain workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _total_moves(result) -> int:
    chains = int(result.settings.get("chains", 1))
    return chains * sum(int(lv["moves_per_chain"]) for lv in result.diagnostics["levels"])


def _steps(result, data_dir: Path) -> None:
    from erti.io.reference2020 import read_reference_reconstruction
    from erti.steps import step_heights

    own = step_heights(result)
    print("steps:    erti's low facets (0.8-1.5 m, < 1.5 m tall), split into 3 runs of wedges")
    for s, true_cm in zip(own, (30, 60, 90), strict=False):
        print(
            f"          true {true_cm} cm: {100 * s.height_m:5.1f} cm (median; mean "
            f"{100 * s.mean_height_m:5.1f}) over wedges {s.wedges[0]}-{s.wedges[-1]}, "
            f"at {s.distance_m:.2f} m"
        )
    ref_path = data_dir / "reference_out_staircase_30s.mat"
    if ref_path.is_file():
        ref = read_reference_reconstruction(ref_path)
        ref_steps = step_heights(ref)
        mine = step_heights(result, [s.wedges for s in ref_steps])
        print("          on the authors' step wedges:  erti / authors (paper: 41.1, 54.3, 92.1)")
        for a, b in zip(mine, ref_steps, strict=True):
            print(
                f"          wedges {b.wedges[0]:>2}-{b.wedges[-1]:<2}: {100 * a.height_m:5.1f} cm"
                f" / {100 * b.height_m:5.1f} cm"
            )


def _reference_time(data_dir: Path) -> None:
    ref_path = data_dir / "reference_out_staircase_30s.mat"
    if ref_path.is_file():
        from erti.io.reference2020 import read_reference_reconstruction

        cpu = read_reference_reconstruction(ref_path).runtime_s
        print(
            f"authors:  elapsed_time {cpu:.0f} s CPU in their output file; about "
            f"{REFERENCE_WALL_S:.0f} s wall on a 2-core machine (brief)"
        )
    else:
        print(f"authors:  about {REFERENCE_WALL_S:.0f} s wall on a 2-core machine (brief)")


def _profile(meas, settings) -> None:
    """Time the pipeline's stages with its public functions, one chain serially."""
    from erti.inference.assemble import assemble, summarise_fine_level
    from erti.inference.levels import ChainJob, prepare_levels, run_chains

    s = settings
    t = time.perf_counter()
    prepared = prepare_levels(meas, s)
    rows: list[tuple[str, float]] = [
        ("initialisation (prepare_levels: gate, ceiling fit, matched filter)", prepared.seconds)
    ]
    t = time.perf_counter()
    outputs = run_chains(ChainJob(s, prepared.levels), 0, num_chains=1, workers=1)
    t_chain = time.perf_counter() - t
    for i, (data, _) in enumerate(prepared.levels):
        num_moves = s.iterations * data.num_wedges
        sec = outputs[0].seconds[i]
        rows.append(
            (
                f"level {i} ({data.num_wedges} wedges): sampling, one chain, {num_moves} moves "
                f"({num_moves / sec:,.0f} moves/s)",
                sec,
            )
        )
    t = time.perf_counter()
    summary = summarise_fine_level(prepared, outputs, s)
    assemble(meas, prepared, outputs, s, seed=0, runtime_s=0.0, summary=summary)
    rows.append(("summary (MAP post-processing, posterior statistics)", time.perf_counter() - t))
    rows.append(
        ("chain overhead (building posteriors and moves)", t_chain - sum(outputs[0].seconds))
    )

    total = sum(r[1] for r in rows)
    print("profile:  one chain, stages run serially (the pipeline runs the chains in parallel)")
    for name, sec in rows:
        print(f"          {sec:7.2f} s  {100 * sec / total:5.1f} %  {name}")
    print(f"          {total:7.2f} s  total for one chain")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the 2020 data")
    parser.add_argument("--repeats", type=int, default=3, help="warm runs (default 3)")
    parser.add_argument("--profile", action="store_true", help="print where the time goes")
    parser.add_argument(
        "--fresh-cache",
        action="store_true",
        help="empty numba cache folder, so that the cold run includes the compilation",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        help="KEY=VALUE setting override (repeatable), to time an option",
    )
    args = parser.parse_args(argv)
    path = args.data / "staircase_30s.mat"
    if not path.is_file():
        print(f"error: {path}: no such file (use --data DIR)", file=sys.stderr)
        return 2
    if args.repeats < 1:
        print("error: --repeats must be >= 1", file=sys.stderr)
        return 2
    if args.fresh_cache:
        cache_dir = tempfile.mkdtemp(prefix="erti-numba-")
        atexit.register(shutil.rmtree, cache_dir, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = cache_dir

    t = time.perf_counter()
    from erti.errors import ErtiError
    from erti.inference.run import reconstruct
    from erti.inference.settings import ReconstructionSettings, setting_changes
    from erti.io.read import read_measurement

    t_import = time.perf_counter() - t
    try:
        settings = ReconstructionSettings.from_mapping(setting_changes(args.set), source="--set")
    except ErtiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    t = time.perf_counter()
    meas = read_measurement(path)
    t_read = time.perf_counter() - t

    _machine()
    print(
        f"input:    {path.name}: {meas.num_spots} spots x {meas.num_bins} bins; import "
        f"{t_import:.1f} s, read {t_read:.2f} s"
    )
    print(
        f"settings: {'defaults' if not args.set else 'defaults with ' + ', '.join(args.set)} "
        f"({settings.iterations} moves per wedge per level, "
        f"{settings.levels} levels, {settings.chains} chains in parallel), seed 0"
    )

    t, c = time.perf_counter(), _cpu_s()
    result = reconstruct(meas, settings, seed=0)
    cold, cold_cpu = time.perf_counter() - t, _cpu_s() - c
    cache = "fresh numba cache: includes compilation" if args.fresh_cache else "numba cache as is"
    print(
        f"cold:     {cold:6.1f} s wall, {cold_cpu:.1f} s CPU (first run in this process; {cache})"
    )

    walls, cpus = [], []
    for _ in range(args.repeats):
        t, c = time.perf_counter(), _cpu_s()
        result = reconstruct(meas, settings, seed=0)
        walls.append(time.perf_counter() - t)
        cpus.append(_cpu_s() - c)
    med = statistics.median(walls)
    print(
        f"warm:     {med:6.1f} s wall, median of {args.repeats} (min {min(walls):.1f}, "
        f"max {max(walls):.1f}); {statistics.median(cpus):.1f} s CPU (median)"
    )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"          load average now {load:.2f}: other work on the 2 cores inflates wall time")
    moves = _total_moves(result)
    print(
        f"speed:    {moves:,} moves in total -> {moves / med:,.0f} moves/s "
        f"({moves / med / settings.chains:,.0f} per chain)"
    )
    rhat = max(
        (v for v in result.diagnostics["rhat"].values() if v is not None and v == v),
        default=float("nan"),
    )
    c = result.ceiling
    print(
        f"result:   {len(result.facets)} facets in {len(result.wedges)} wedges, ceiling "
        f"{c.height_m:.2f} +- {c.height_std_m:.2f} m, max rank-normalised R-hat {rhat:.2f}"
    )
    _steps(result, args.data)
    _reference_time(args.data)
    print(f"ratio:    {REFERENCE_WALL_S / med:.0f}x faster than the authors' ~300 s wall")
    if args.profile:
        _profile(meas, settings)
    return 0


if __name__ == "__main__":
    sys.exit(main())
