"""How dwell time changes the map: all 24 real 2020 files x 4 seeds through ``run_batch``.

The six 2020 scenes were each measured with 10, 20, 30 and 60 s of dwell per spot. This
study reconstructs all 24 files with seeds 0-3 at the default settings through
:func:`erti.batch.run_batch` (a LocalCluster; resumable: a rerun only does what is
missing) and measures, per scene and dwell:

* **agreement with the scene's 60 s map**: the fraction of wedges whose nearest facet
  lies within 3 cm of the 60 s map's nearest facet in the same wedge (or where neither
  map has a facet). Each seed ``s`` is compared with the 60 s map of seed ``(s + 1) mod
  4`` (the next seed that has one), so the 60 s row is the seed-to-seed repeatability
  at equal dwell, the best any dwell can reach, and no map is compared with itself;
* the same comparison **in units of the maps' own uncertainty**: the share of the
  wedges with a facet in both maps whose nearest ranges differ by at most 2 combined
  posterior standard deviations (:meth:`erti.live.compare.Agreement.within_uncertainty`;
  95 % if both posteriors are calibrated), and the median posterior std of the nearest
  range, which says what a 3 cm tolerance asks of the data;
* the **ceiling** height: mean over seeds, the spread between seeds and the mean
  posterior std;
* the **goodness of fit**: the reduced chi^2 of :func:`erti.batch.reduced_chi2`;
* the chains' agreement (largest split R-hat), median over seeds;
* for the **staircase**, accuracy against the development truth
  ``truth/staircase.yaml`` next to the data: the step heights on the wedges whose
  bisector first meets each step's front in the truth (:func:`erti.steps.truth_step_groups`,
  :func:`erti.steps.step_heights`) and the fraction of wedges whose nearest surface is
  recovered within 10 cm (:func:`erti.evaluate.evaluate`). The truth file's caveats
  apply: the foam partitions on the right are drawn, not surveyed (every reconstruction
  puts them 20-30 cm further out), the ceiling is uncertain by ~0.1 m.

Run from the repo root: ``.venv/bin/python studies/dwell_study.py`` (96 reconstructions;
about 10 minutes on 2 quiet cores). Writes the table into ``docs/dwell.md`` (between its
``<!-- dwell-table -->`` markers) and ``docs/figures/dwell_*.png``; the batch folder is
``build/dwell`` (not committed). ``--scenes staircase --set iterations=12000`` runs a
variant (some scenes, changed settings) into its own batch folder and prints its table
instead of writing docs/dwell.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
from pathlib import Path

import numpy as np
from _cli import parse_set  # studies/_cli.py
from _markers import write_between  # studies/_markers.py

from erti.batch import Manifest, run_batch
from erti.batch.table import record_from_result
from erti.evaluate import evaluate
from erti.io.atomic import atomic_path
from erti.live.compare import nearest_facets, range_agreement
from erti.reconstruction import Reconstruction, load_reconstruction
from erti.simulate import load_scene_file
from erti.steps import step_heights, truth_step_groups

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("staircase", "empty_room", "board", "mannequin", "mannequins", "big_empty_room")
DWELLS_S = (10, 20, 30, 60)
SEEDS = (0, 1, 2, 3)
AGREE_M = 0.03
Z_MAX = 2.0  # |z| <= 2: 95.4 % of a standard normal
RECOVER_M = 0.10
TRUE_STEPS_M = (0.3, 0.6, 0.9)
MAX_PNG_BYTES = 200_000


def _reference(results, scene: str, seed: int) -> Reconstruction | None:
    """The scene's 60 s map of the next seed after ``seed`` (cyclically) that has one."""
    i = SEEDS.index(seed)
    for step in range(1, len(SEEDS)):
        ref = results.get((scene, 60, SEEDS[(i + step) % len(SEEDS)]))
        if ref is not None:
            return ref
    return None


def _nearest_sd_m(result: Reconstruction) -> float:
    """Median over wedges of the nearest facet's posterior std of its distance (m)."""
    sds = [f.std["distance_m"] for f in nearest_facets(result).values() if f is not None]
    return statistics.median(sds) if sds else math.nan


def _mean_sd(values) -> tuple[float, float]:
    v = [x for x in values if x == x]
    if not v:
        return math.nan, math.nan
    return statistics.fmean(v), (statistics.stdev(v) if len(v) > 1 else 0.0)


def _save(fig, path: Path) -> str:
    for dpi in (100, 85, 70, 55):
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
        if path.stat().st_size <= MAX_PNG_BYTES:
            break
    return path.name


def analyse(batch_dir: Path, truth, scenes=SCENES) -> dict:
    """Per (scene, dwell): the metrics of the module docstring, over the seeds whose run
    file exists in ``batch_dir/runs`` (so a partly finished batch can be analysed)."""
    results: dict[tuple[str, int, int], Reconstruction] = {}
    rows: dict[tuple[str, int, int], object] = {}
    for scene in scenes:
        for dwell in DWELLS_S:
            for s in SEEDS:
                path = batch_dir / "runs" / f"{scene}_{dwell}s.s{s}.json"
                if path.is_file():
                    res = load_reconstruction(path)
                    results[(scene, dwell, s)] = res
                    rows[(scene, dwell, s)] = record_from_result(
                        res, input="", sha256="", seed=s, sweep="", settings="",
                        output="", resumed=False,
                    )  # fmt: skip
    table = {}
    for scene in scenes:
        for dwell in DWELLS_S:
            agree, within, near_sd = [], [], []
            ceil, ceil_std, chi2, rhat, runtime = [], [], [], [], []
            steps, recovered = [], []
            failed = 0  # runs missing or failed
            for s in SEEDS:
                res = results.get((scene, dwell, s))
                if res is None:
                    failed += 1
                    continue
                ref = _reference(results, scene, s)
                if ref is not None:
                    a = range_agreement(res, ref, tolerance_m=AGREE_M)
                    agree.append(a.fraction)
                    within.append(a.within_uncertainty(Z_MAX))
                near_sd += [_nearest_sd_m(res)]
                row = rows[(scene, dwell, s)]
                ceil.append(row.ceiling_height_m)
                ceil_std.append(row.ceiling_height_std_m)
                chi2.append(row.reduced_chi2)
                rhat.append(row.rhat_max)
                runtime.append(row.runtime_s)
                if scene == "staircase" and truth is not None:
                    groups = truth_step_groups(truth, res)
                    found = step_heights(res, list(groups.values()))
                    steps.append([st.height_m for st in found])
                    recovered.append(evaluate(res, truth, tolerance_m=RECOVER_M).recovered_fraction)
            table[(scene, dwell)] = {
                "agree": _mean_sd(agree),
                "within": _mean_sd(within),
                "near_sd": statistics.median(near_sd) if near_sd else math.nan,
                "ceiling": _mean_sd(ceil),
                "ceiling_post_std": _mean_sd(ceil_std)[0],
                "chi2": _mean_sd(chi2),
                "rhat": statistics.median(rhat) if rhat else math.nan,
                "runtime": statistics.median(runtime) if runtime else math.nan,
                "failed": failed,
                "steps": steps,
                "recovered": _mean_sd(recovered),
            }
    return table


def markdown(table) -> list[str]:
    L = [
        "| scene | dwell (s) | agreement with 60 s (3 cm) | within 2 posterior sd of 60 s "
        "| nearest-range posterior sd (cm, median) | ceiling (m) mean ± sd over seeds "
        "| ceiling posterior sd (m) | reduced chi² | max split R-hat (median) | runtime (s) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (scene, dwell), m in table.items():
        fail = f" ({4 - m['failed']} of 4 seeds)" if m["failed"] else ""
        L.append(
            f"| {scene} | {dwell}{fail} | {m['agree'][0]:.0%} ± {m['agree'][1]:.0%} "
            f"| {m['within'][0]:.0%} ± {m['within'][1]:.0%} | {100 * m['near_sd']:.1f} "
            f"| {m['ceiling'][0]:.3f} ± {m['ceiling'][1]:.3f} | {m['ceiling_post_std']:.3f} "
            f"| {m['chi2'][0]:.2f} ± {m['chi2'][1]:.2f} | {m['rhat']:.2f} | {m['runtime']:.1f} |"
        )
    L += [
        "",
        "Staircase against the development truth (mean ± sd over the seeds analysed; step heights "
        "are the median low-facet height on the wedges whose bisector first meets each "
        "step's front in the truth; in brackets: seeds whose map has a low facet there):",
        "",
        "| dwell (s) | step 30 cm | step 60 cm | step 90 cm | nearest surface within 10 cm |",
        "|---|---|---|---|---|",
    ]
    for dwell in DWELLS_S:
        m = table[("staircase", dwell)]
        cells = []
        for i in range(len(TRUE_STEPS_M)):
            h = [s[i] for s in m["steps"] if i < len(s) and s[i] == s[i]]
            mu, sd = _mean_sd(h)
            n = len(m["steps"])
            cells.append(
                f"{100 * mu:.1f} ± {100 * sd:.1f} cm ({len(h)}/{n})" if h else f"none (0/{n})"
            )
        rec = m["recovered"]
        L.append(f"| {dwell} | {' | '.join(cells)} | {rec[0]:.0%} ± {rec[1]:.0%} |")
    return L


def figures(table, fig_dir: Path) -> list[str]:
    from matplotlib.figure import Figure

    names = []
    fig = Figure(figsize=(10, 3.4), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for scene in SCENES:
        x = np.array(DWELLS_S)
        agree = np.array([table[(scene, d)]["agree"] for d in DWELLS_S])
        chi2 = np.array([table[(scene, d)]["chi2"] for d in DWELLS_S])
        ceil = np.array([table[(scene, d)]["ceiling"] for d in DWELLS_S])
        ax1.errorbar(x, 100 * agree[:, 0], 100 * agree[:, 1], marker="o", capsize=2, label=scene)
        ax2.errorbar(x, chi2[:, 0], chi2[:, 1], marker="o", capsize=2, label=scene)
        ax3.errorbar(x, ceil[:, 0], ceil[:, 1], marker="o", capsize=2, label=scene)
    ax1.set(xlabel="dwell per spot (s)", ylabel="wedges agreeing with 60 s (%)",
            title="agreement with the 60 s map (3 cm)")  # fmt: skip
    ax2.set(xlabel="dwell per spot (s)", ylabel="reduced chi²", title="goodness of fit")
    ax3.set(xlabel="dwell per spot (s)", ylabel="ceiling height (m)", title="ceiling")
    for ax in (ax1, ax2, ax3):
        ax.set_xticks(DWELLS_S)
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    names.append(_save(fig, fig_dir / "dwell_maps.png"))

    fig = Figure(figsize=(5, 3.4), layout="constrained")
    ax = fig.subplots()
    for i, true_m in enumerate(TRUE_STEPS_M):
        stats = []
        for d in DWELLS_S:
            h = [s[i] for s in table[("staircase", d)]["steps"] if i < len(s)]
            stats.append(_mean_sd(h))
        stats = np.array(stats)
        ax.errorbar(DWELLS_S, 100 * stats[:, 0], 100 * stats[:, 1], marker="o", capsize=2,
                    color=f"C{i}", label=f"step {100 * true_m:.0f} cm")  # fmt: skip
        ax.axhline(100 * true_m, color=f"C{i}", ls=":", lw=1)
    ax.set(xlabel="dwell per spot (s)", ylabel="step height (cm)",
           title="staircase steps (dotted: truth), 4 seeds")  # fmt: skip
    ax.set_xticks(DWELLS_S)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    names.append(_save(fig, fig_dir / "dwell_staircase.png"))
    return names


def write_doc(doc: Path, lines: list[str]) -> None:
    """The study's table and figures between the page's ``dwell-table`` markers."""
    write_between(doc, "dwell-table", lines, "Dwell")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=Path(os.environ.get("ERTI_DATA", DEFAULT_DATA))
    )
    parser.add_argument("--out", type=Path, default=REPO_ROOT / "build" / "dwell")
    parser.add_argument("--workers", type=int, default=None, help="LocalCluster workers")
    parser.add_argument("--scheduler", default=None, help="a running Dask scheduler instead")
    parser.add_argument(
        "--analyse-only",
        action="store_true",
        help="do not run anything: analyse the run files already in the batch folder",
    )
    parser.add_argument(
        "--smoke", action="store_true", help="quick check of the script: staircase only, 30 moves"
    )
    parser.add_argument(
        "--scenes",
        type=lambda t: tuple(t.split(",")),
        default=None,
        help=f"comma-separated scenes (default all: {','.join(SCENES)})",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting changed from the defaults (repeatable); with --set or --scenes the "
        "table is printed, not written into docs/dwell.md, and the batch folder is "
        "OUT-variant",
    )
    args = parser.parse_args()
    changes = parse_set(args.set)
    unknown = sorted(set(args.scenes or ()) - set(SCENES))
    if unknown:
        raise SystemExit(
            f"error: --scenes: unknown scene {unknown[0]!r} (known: {', '.join(SCENES)})"
        )
    variant = bool(changes) or args.scenes is not None
    scenes = ("staircase",) if args.smoke else (args.scenes or SCENES)
    files = [str(args.data / f"{s}_{d}s.mat") for s in scenes for d in DWELLS_S]
    manifest = Manifest.from_mapping(
        {
            "inputs": files,
            "seeds": list(SEEDS),
            "settings": {"iterations": 30} if args.smoke else changes,
        },
        source="dwell study",
    )
    if args.smoke:
        args.out = args.out.with_name(args.out.name + "-smoke")
    elif variant:
        tag = "-".join(f"{k}{v}" for k, v in sorted(changes.items())) or "default"
        args.out = args.out.with_name(f"{args.out.name}-{tag}-{'_'.join(scenes)}")
    if not args.analyse_only:
        # seeds 0-1 of every file first, then 2-3: a batch stopped half way still covers
        # every scene and dwell (run_batch resumes what the first pass did)
        for seeds in (SEEDS[:2], SEEDS):
            part = dataclasses.replace(manifest, seeds=tuple(seeds))
            result = run_batch(
                part, args.out, scheduler=args.scheduler, n_workers=args.workers,
                progress=True, log=print,
            )  # fmt: skip
            print(f"batch (seeds {list(seeds)}): {result.num_ran} run now, "
                  f"{result.num_resumed} kept, {result.num_failed} failed")  # fmt: skip
    truth_path = args.data / "truth" / "staircase.yaml"
    truth = load_scene_file(truth_path)[0] if truth_path.is_file() else None
    table = analyse(args.out, truth, scenes)
    lines = markdown(table)
    print("\n".join(lines))
    if args.smoke or variant:
        return
    figs = figures(table, REPO_ROOT / "docs" / "figures")
    lines += [""] + [f"![{n}](figures/{n})" for n in figs]
    done = len(list((args.out / "runs").glob("*.json")))
    lines += ["", f"{done} of {len(files) * len(SEEDS)} runs analysed."]
    write_doc(REPO_ROOT / "docs" / "dwell.md", lines)
    print(f"wrote docs/dwell.md and {', '.join(figs)}")


if __name__ == "__main__":
    main()
