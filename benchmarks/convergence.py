"""Chain agreement, effective sample size and wall time per 2020 file and preset.

For every ``*_30s.mat`` of the 2020 data (``../shared/data/erti2020`` relative to the
repo root, or ``--data DIR``) and every preset asked for (``--presets default,fast``),
runs ``erti.inference.run.reconstruct`` (seed 0) after one warm-up run (numba's cache
loaded, kernels compiled) and prints, per file:

* the rank-normalised split R-hat and the bulk ESS of the facet count, the ceiling
  height and the log posterior (Vehtari et al. 2021; :mod:`erti.inference.diagnostics`);
* the wall time split: initialisation (gate, ceiling fit, matched filter), each level's
  sampling (slowest chain), summary, total; and the CPU seconds of the whole run
  (this process and its chain workers), which the load of a shared machine inflates
  less than wall time;
* ``idle``: the wall time this run would take on an idle machine with a core per chain,
  estimated from CPU seconds (initialisation + the slowest chain's CPU time per level +
  summary); on the shared 2-core machine the measured wall time is inflated by the
  other jobs, the CPU time much less;
* the smallest bulk ESS of the three per second of wall time and per idle-second.

``--set KEY=VALUE`` (repeatable) overrides a setting on top of the preset, to compare
sampler options (e.g. ``--set chains=4``). ``--seeds 0,1,2,3`` runs every file with each
seed and ends with the medians over the runs of the worst R-hat, the smallest bulk ESS
and the wall time (docs/inference.md, section 8.5). Prints only; never asserts on time.

Run: ``.venv/bin/python benchmarks/convergence.py [--presets default,fast] [--files staircase]
[--seeds 0,1] [--set KEY=VALUE]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
QUANTITIES = ("num_facets", "ceiling_height_m", "log_posterior")


def _cpu_s() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the 2020 data")
    parser.add_argument("--presets", default="default,fast", help="comma-separated presets")
    parser.add_argument("--files", default="", help="comma-separated name filters (default all)")
    parser.add_argument("--set", action="append", default=[], help="KEY=VALUE setting override")
    parser.add_argument(
        "--seeds", default="0", help="comma-separated seeds; with several, a summary line"
    )
    args = parser.parse_args(argv)
    try:
        seeds = [int(x) for x in args.seeds.split(",")]
    except ValueError:
        print(f"error: --seeds {args.seeds!r}: expected integers like 0,1,2", file=sys.stderr)
        return 2
    paths = sorted(p for p in args.data.glob("*_30s.mat") if not p.name.startswith("reference"))
    if args.files:
        wanted = args.files.split(",")
        paths = [p for p in paths if any(w in p.stem for w in wanted)]
    if not paths:
        print(f"error: no *_30s.mat files in {args.data}", file=sys.stderr)
        return 2

    from erti.errors import ErtiError
    from erti.inference.run import reconstruct
    from erti.inference.settings import preset_settings, setting_changes
    from erti.io.read import read_measurement

    try:
        overrides = setting_changes(args.set)
    except ErtiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {os.cpu_count()} cores, load average {load:.1f} (shared machine)")
    if overrides:
        print(f"overrides: {overrides}")
    header = (
        f"{'file':22s} {'preset':8s} {'R-hat n/ceil/lp':>17s} {'bulk ESS n/ceil/lp':>19s} "
        f"{'init':>5s} {'levels':>11s} {'summ':>5s} {'wall':>5s} {'cpu':>5s} "
        f"{'idle':>5s} {'ESS/s':>6s} {'ESS/idle-s':>10s}"
    )
    for preset in args.presets.split(","):
        try:
            settings = preset_settings(preset, overrides)
        except ErtiError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        reconstruct(read_measurement(paths[0]), settings, seed=seeds[0])  # warm-up
        print(header)
        worst, smallest, walls = [], [], []
        for path, seed in ((p, s) for p in paths for s in seeds):
            meas = read_measurement(path)
            t, c = time.perf_counter(), _cpu_s()
            res = reconstruct(meas, settings, seed=seed)
            wall, cpu = time.perf_counter() - t, _cpu_s() - c
            d, tm = res.diagnostics, res.timing
            nan = float("nan")
            rhat = [nan if d["rhat"][q] is None else d["rhat"][q] for q in QUANTITIES]
            ess = [nan if d["ess_bulk"][q] is None else d["ess_bulk"][q] for q in QUANTITIES]
            least = min(e for e in ess if e == e) if any(e == e for e in ess) else float("nan")
            levels = "+".join(f"{s:.1f}" for s in tm["levels_s"])
            idle = tm["initialisation_cpu_s"] + sum(tm["levels_cpu_s"]) + tm["summary_cpu_s"]
            worst.append(max((r for r in rhat if r == r), default=nan))
            smallest.append(least)
            walls.append(wall)
            name = path.stem if len(seeds) == 1 else f"{path.stem} s{seed}"
            print(
                f"{name:22s} {preset:8s} "
                f"{' '.join(f'{r:5.2f}' for r in rhat):>17s} "
                f"{' '.join(f'{e:6.0f}' for e in ess):>19s} "
                f"{tm['initialisation_s']:5.2f} {levels:>11s} {tm['summary_s']:5.2f} "
                f"{wall:5.1f} {cpu:5.1f} {idle:5.1f} {least / wall:6.1f} {least / idle:10.1f}",
                flush=True,
            )
        if len(worst) > 1:
            print(
                f"summary {preset}: {len(worst)} runs, median max R-hat "
                f"{statistics.median(worst):.2f}, median min bulk ESS "
                f"{statistics.median(smallest):.1f}, median wall {statistics.median(walls):.1f} s"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
