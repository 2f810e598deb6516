"""Reconstruct every 30 s experimental file and the built-in simulations; write docs/results.md.

For each 30 s file of the 2020 data (empty_room, big_empty_room, board, mannequin,
mannequins, staircase) this reconstructs at the default settings with seed 0 (all runs
go through :func:`erti.batch.run_batch`, the engine of ``erti batch``)
and records the number of facets, the ceiling height, the runtime and the chains' worst
rank-normalised R-hat, and draws the plan view and the 3D scene. For staircase_30s it also draws
the fit and the measurement, overlays erti's facets on the authors' own reconstruction
(``reference_out_staircase_30s.mat``), compares them wedge by wedge and measures the
step heights (:mod:`erti.steps`). Then it simulates the four built-in scenes
(``erti simulate NAME --seed 0``), reconstructs them the same way and scores them
against their ground truth (:func:`erti.evaluate.evaluate`).

Run from the repo root: ``.venv/bin/python studies/real_data.py`` (a few minutes on
2 cores). Writes ``docs/results.md`` and ``docs/figures/*.png``; the reconstructions
(JSON) and simulated measurements go to ``build/real_data/`` (not committed).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import functools
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _markers import read_between  # studies/_markers.py

from erti.batch import Manifest, run_batch
from erti.errors import ErtiError
from erti.evaluate import evaluate
from erti.io.atomic import atomic_path
from erti.io.read import read_measurement
from erti.io.reference2020 import read_reference_reconstruction
from erti.live.compare import nearest_facets, range_agreement
from erti.plotting import plot_fit, plot_measurement, plot_plan_view, plot_scene_3d
from erti.reconstruction import FacetEstimate, Reconstruction, load_reconstruction
from erti.simulate import builtin_scenes, load_scene, load_scene_file
from erti.steps import step_heights, truth_step_groups

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")
TRUE_STEPS_CM = (30, 60, 90)
PAPER_STEPS_CM = (41.1, 54.3, 92.1)
MAX_PNG_BYTES = 200_000
#: Wedges whose nearest facets (erti vs the authors) differ by more than this are flagged.
DISAGREE_M = 0.10
#: Staircase wedges shown in the detailed fit figure: open side, the three steps, back, wall.
FIT_WEDGES = (5, 10, 14, 18, 30, 42)
#: A facet is "faint" if its albedo is below this fraction of its file's median albedo.
FAINT_ALBEDO_RATIO = 0.1


# --- running erti ---------------------------------------------------------------------
def _erti(*args: str) -> float:
    """Run the ``erti`` command (this Python); returns its wall time (s)."""
    t = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "erti", *args], capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        raise SystemExit(f"erti {' '.join(args)} failed:\n{proc.stdout}{proc.stderr}")
    return time.perf_counter() - t


def _load(path: Path) -> Reconstruction:
    """``load_reconstruction``, tolerating wedge indices that do not start at 0.

    When ``erti reconstruct`` leaves out a corrupted first spot, its wedges are numbered
    from 1, which ``Reconstruction.from_dict`` (it wants facet wedges below the number of
    wedges) may reject; then the indices are shifted to 0 for validation and back.
    """
    try:
        return load_reconstruction(path)
    except ErtiError:
        d = json.loads(path.read_text(encoding="utf-8"))
        offset = min((w["index"] for w in d.get("wedges", [])), default=0)
        if offset <= 0:
            raise
        for item in (*d["wedges"], *d["facets"]):
            item["index" if "index" in item else "wedge"] -= offset
        res = Reconstruction.from_dict(d, source=str(path))
        return dataclasses.replace(
            res,
            wedges=tuple(dataclasses.replace(w, index=w.index + offset) for w in res.wedges),
            facets=tuple(dataclasses.replace(f, wedge=f.wedge + offset) for f in res.facets),
        )


#: Set by --reuse: keep existing results in the scratch folder instead of rerunning.
REUSE = False


def _batch(inputs: list[Path], out_dir: Path, seed: int, settings: dict | None = None) -> dict:
    """Reconstruct ``inputs`` with ``seed`` through erti's batch engine.

    :func:`erti.batch.run_batch` on a LocalCluster (``erti batch``'s library call; one
    worker, whose reconstruction runs its two chains on the two cores). Returns
    ``{input stem: Reconstruction}`` from the run files ``out_dir/runs/<stem>.s<seed>.json``.
    With ``--reuse`` finished runs are kept (the batch resumes), otherwise redone.
    """
    manifest = Manifest.from_mapping(
        {"inputs": [str(p) for p in inputs], "seeds": [seed], "settings": dict(settings or {})},
        source="studies/real_data.py",
    )
    result = run_batch(manifest, out_dir, force=not REUSE, log=print)
    if result.num_failed:
        raise SystemExit(f"{result.num_failed} reconstruction(s) failed: {out_dir / 'summary.csv'}")
    return {p.stem: _load(out_dir / "runs" / f"{p.stem}.s{seed}.json") for p in map(Path, inputs)}


#: The studies on real data that other scripts write, linked from the end of results.md.
OTHER_STUDIES = """## Other studies on the real data

* **Dwell time** (24 files x seeds, run through `erti batch`): [dwell.md](dwell.md),
  `python studies/dwell_study.py`.
* **Live reconstruction and adaptive dwell** (the six 60 s scenes, thinned binomially):
  [live.md](live.md), `python benchmarks/live.py` and `python studies/adaptive_dwell.py`.
* **Calibration of the reported intervals** (simulation-based calibration on random
  rooms): [calibration.md](calibration.md), `python studies/sbc.py --rooms 50`.
* **What interreflections add** (multi-bounce renders beside the real data's late light
  and pedestal): [multibounce.md](multibounce.md), `python studies/multibounce.py`.
"""


def _copied_section(docs_dir: Path, page: str, marker: str, title: str, intro: str) -> str:
    """The tables another study last wrote into ``docs_dir / page`` between its
    ``<!-- marker:start -->`` and ``<!-- marker:end -->``, under ``title``."""
    table = read_between(docs_dir / page, marker)
    if table is None:
        return f"## {title}\n\nNot run (see [{page}]({page}))."
    return f"## {title}\n\n{intro}\n\n{table}"


def _dwell_section(docs_dir: Path) -> str:
    """The dwell study's table and figures (studies/dwell_study.py, docs/dwell.md)."""
    return _copied_section(
        docs_dir,
        "dwell.md",
        "dwell-table",
        "The same map from every dwell (24 files x 4 seeds, `erti batch`)",
        "Copied from [dwell.md](dwell.md), which `python studies/dwell_study.py` writes (96 "
        "reconstructions through `erti.batch.run_batch`) and where the measures are "
        "defined. Agreement = the share of wedges whose nearest facet lies within 3 cm of "
        "the 60 s map of another seed; the 60 s row is the seed-to-seed repeatability.",
    )


def _adaptive_section(docs_dir: Path) -> str:
    """The adaptive-dwell study's tables (studies/adaptive_dwell.py, docs/live.md)."""
    return _copied_section(
        docs_dir,
        "live.md",
        "adaptive-table",
        "Adaptive dwell against uniform dwell (the six 60 s scenes, thinned binomially)",
        "Copied from [live.md](live.md#adaptive-dwell-python-studiesadaptive_dwellpy), "
        "which `python studies/adaptive_dwell.py` writes and where the policies, the exact "
        "binomial thinning and the reading of these numbers are given. Agreement = the "
        "share of wedges whose nearest-surface range agrees with the live map of the full "
        "60 s data (seed 0) within 10 cm (3 cm); every other map uses sampler seed 1.",
    )


def _max_rhat(result: Reconstruction) -> float:
    values = [v for v in result.diagnostics.get("rhat", {}).values() if v is not None and v == v]
    return max(values) if values else math.nan


@functools.cache
def staircase_truth(data_dir: Path = DEFAULT_DATA):
    """The staircase's development truth, ``truth/staircase.yaml`` of ``data_dir``
    (a :class:`erti.scene.Scene`, read once)."""
    scene, _ = load_scene_file(Path(data_dir) / "truth" / "staircase.yaml")
    return scene


def _faint(result: Reconstruction) -> list:
    """Facets dimmer than FAINT_ALBEDO_RATIO times the file's median facet albedo."""
    if not result.facets:
        return []
    med = float(np.median([f.albedo for f in result.facets]))
    return [f for f in result.facets if f.albedo < FAINT_ALBEDO_RATIO * med]


def _behind(result: Reconstruction, truth) -> tuple[int, int]:
    """True surfaces more than 30 cm behind a wedge's nearest one: (found within 10 cm, all)."""
    from erti.evaluate import surface_distances

    found = total = 0
    for w in result.wedges:
        near, surfaces = surface_distances(truth, w.theta_min_rad, w.theta_max_rad)
        d = np.array([f.distance_m for f in result.facets if f.wedge == w.index])
        for b in surfaces[surfaces > near + 0.3]:
            total += 1
            found += bool(d.size and np.min(np.abs(d - b)) <= 0.1)
    return found, total


# --- the instrument's nuisance terms: before / after ------------------------------------
#: Files of the before/after table: every 30 s file and the staircase's other dwells.
TERM_FILES = tuple(f"{s}_30s" for s in SCENES) + ("staircase_10s", "staircase_20s", "staircase_60s")
#: The configuration "before": the facet model alone (issue 7's starting point).
TERMS_OFF = {
    "pedestal": False,
    "late_light": False,
    "visible_shift": False,
    "interreflection": False,
    "relay_band": False,
}
#: Indices of the drawn (not surveyed) foam partitions in truth/staircase.yaml.
FOAM_WALLS = (2, 3)
FOAM_HEIGHT_M = 2.4384


def _surveyed_nearest(truth, result: Reconstruction) -> dict[int, float]:
    """Wedge -> nearest true surface (m), for wedges whose nearest surface is surveyed."""
    from erti.evaluate import ray_distances

    out = {}
    for w in result.wedges:
        h = ray_distances(truth, np.linspace(w.theta_min_rad, w.theta_max_rad, 64))
        per = h.min(axis=1)
        j = int(np.argmin(per))
        if np.isfinite(per[j]) and j not in FOAM_WALLS:
            out[w.index] = float(per[j])
    return out


#: The staircase truth's room walls (3.75 m, to the drawing's ceiling).
ROOM_WALLS = (0, 1)


def _wall_heights(result: Reconstruction, truth) -> dict[str, list[tuple[float, float]]]:
    """Per group of truth walls (``"room"``: the room's walls, ``"foam"``: the drawn
    partitions), ``(true height, height of the facet there)`` for every wedge whose first
    room wall or partition (over the wedge's rays) is of that group and holds a facet: the
    wedge's facet nearest in range within -0.10..+0.15 m of it (+0.45 m for the
    partitions, which every reconstruction puts 20-30 cm beyond their drawn place)."""
    from erti.evaluate import ray_distances

    out: dict[str, list[tuple[float, float]]] = {"room": [], "foam": []}
    tall = (*ROOM_WALLS, *FOAM_WALLS)
    for w in result.wedges:
        d = ray_distances(truth, np.linspace(w.theta_min_rad, w.theta_max_rad, 64))
        per = np.array([d[j].min() for j in tall])
        i = int(np.argmin(per))
        if not np.isfinite(per[i]):
            continue
        j = tall[i]
        hi = 0.45 if j in FOAM_WALLS else 0.15
        fs = [f for f in result.facets if f.wedge == w.index and -0.10 < f.distance_m - per[i] < hi]
        if fs:
            f = min(fs, key=lambda f: abs(f.distance_m - per[i]))
            out["foam" if j in FOAM_WALLS else "room"].append((truth.walls[j].height_m, f.height_m))
    return out


def _height_cell(pairs: list[tuple[float, float]]) -> str:
    """``median height (within 0.3 m of the truth: n/m)`` of :func:`_wall_heights` pairs."""
    if not pairs:
        return "-"
    h = np.array([p[1] for p in pairs])
    t = np.array([p[0] for p in pairs])
    return f"{np.median(h):.2f} m ({int(np.sum(np.abs(h - t) <= 0.3))}/{len(h)})"


def _truth_scores(result: Reconstruction, truth) -> dict:
    """Nearest-surface agreement (10 cm) on surveyed wedges and the step heights."""
    near = _surveyed_nearest(truth, result)
    got = _nearest_m(result)
    ok = [abs(got[k] - v) <= 0.10 for k, v in near.items() if k in got]
    missing = sum(k not in got for k in near)
    groups = truth_step_groups(truth, result)
    steps = step_heights(result, list(groups.values()))
    return {
        "near_ok": int(sum(ok)),
        "near_total": len(near),
        "near_missing": missing,
        "steps_m": [st.height_m for st in steps],
        "steps_true_m": list(groups.keys()),
    }


def _survey_misses(result: Reconstruction, truth) -> list[tuple[str, float]]:
    """Per surveyed wedge whose nearest facet misses the survey by > 10 cm: a phrase
    (the wedge's azimuths, the surveyed nearest surface, the nearest facet) and the angle
    (deg) between the wedge's nearer edge and the nearer drawn end of that surface."""
    import math

    from erti.evaluate import ray_distances

    near, got = _surveyed_nearest(truth, result), _nearest_m(result)
    out = []
    for w in result.wedges:
        k = w.index
        if k not in near or (k in got and abs(got[k] - near[k]) <= 0.10):
            continue
        theta = np.linspace(w.theta_min_rad, w.theta_max_rad, 64)
        j = int(np.argmin(ray_distances(truth, theta).min(axis=1)))
        lo, hi = math.degrees(w.theta_min_rad), math.degrees(w.theta_max_rad)
        facet = f"nearest facet at {got[k]:.2f} m" if k in got else "no facet"
        note = ""
        if k in got and got[k] < near[k] - 0.10:
            # a facet in front of the surveyed surface: does a drawn surface just beyond
            # the wedge's edges (1 deg) stand at its range?
            wide = np.radians(np.linspace(lo - 1.0, hi + 1.0, 96))
            reach = ray_distances(truth, wide).min(axis=1)
            match = [i for i in range(len(truth.walls)) if abs(reach[i] - got[k]) <= 0.10]
            if match:
                j = match[0]
                note = f" (a drawn surface at {reach[j]:.2f} m within 1 deg of the wedge)"
        wall = truth.walls[j]
        ends = [math.degrees(math.atan2(p[1], p[0])) for p in (wall.p0, wall.p1)]
        gap = min(min(abs(e - lo), abs(e - hi)) for e in ends)
        out.append(
            (
                f"wedge {k} ({lo:.1f}-{hi:.1f} deg): surveyed {near[k]:.2f} m, {facet}"
                f"{note}; that surface's drawn end {gap:.1f} deg from the wedge's edge",
                gap,
            )
        )
    return out


def _nearest_m(result: Reconstruction) -> dict[int, float]:
    """Wedge -> range of its nearest facet (m)."""
    return {k: f.distance_m for k, f in _nearest(result).items()}


def _wall_reach(result: Reconstruction) -> float:
    """Median over wedges of the farthest facet's height over the ceiling height."""
    if result.ceiling is None or not result.facets:
        return math.nan
    far: dict[int, FacetEstimate] = {}
    for f in result.facets:
        if f.wedge not in far or f.distance_m > far[f.wedge].distance_m:
            far[f.wedge] = f
    return float(np.median([f.height_m / result.ceiling.height_m for f in far.values()]))


def _terms_runs(data_dir: Path, work_dir: Path, seed: int, after: dict) -> dict:
    """Reconstruct every TERM_FILES file with the nuisance terms off; pair each with its
    reconstruction at the defaults (``after``, by file stem)."""
    paths = [data_dir / f"{name}.mat" for name in TERM_FILES]
    before = _batch(paths, work_dir / "batch_terms_off", seed, TERMS_OFF)
    runs = {}
    for name in TERM_FILES:
        runs[name] = (before[name], after[name])
        b, a = runs[name]
        print(
            f"terms {name:20s} chi2/dof {b.diagnostics['fit']['chi2_per_dof']:.3f} -> "
            f"{a.diagnostics['fit']['chi2_per_dof']:.3f}",
            flush=True,
        )
    return runs


def _chi2_cells(result: Reconstruction) -> tuple[str, str]:
    fit = result.diagnostics.get("fit", {})
    w = fit.get("wedge_chi2_per_dof") or [math.nan]
    k = int(np.nanargmax(w))
    return f"{fit.get('chi2_per_dof', math.nan):.3f}", f"{w[k]:.2f} (w{result.wedges[k].index})"


def _terms_section(runs: dict, ref: Reconstruction, truth) -> list[str]:
    """The before/after section of docs/results.md."""
    L: list[str] = []
    add = L.append
    add("## The instrument's nuisance terms: before and after")
    add("")
    add(
        "Issue 7: the real files hold light the facet model has no term for "
        '(docs/model.md, "Nuisance terms"). *Before* = the facet model alone '
        f"(`{json.dumps(TERMS_OFF)}`), *after* = the default settings (which terms are on by "
        "default, and why, is in docs/model.md). Same seed, same budget. chi2/dof with the "
        "nuisance terms at their posterior means (`diagnostics.fit` of the result); faint = "
        f"albedo < {FAINT_ALBEDO_RATIO} x the file's median; wall reach = median over wedges "
        "of the farthest facet's height / ceiling (1 = walls reported reaching the ceiling)."
    )
    add("")
    add(
        "| file | chi2/dof before | after | worst wedge before | after | ceiling before (m) "
        "| after | faint before | after | wall reach before | after | pedestal fraction |"
    )
    add("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, (b, a) in runs.items():
        cb, wb = _chi2_cells(b)
        ca, wa = _chi2_cells(a)
        ped = a.model.get("nuisance", {}).get("pedestal", {}).get("fraction", math.nan)
        add(
            f"| {name} | {cb} | {ca} | {wb} | {wa} | {b.ceiling.height_m:.3f} | "
            f"{a.ceiling.height_m:.3f} | {len(_faint(b))} | {len(_faint(a))} | "
            f"{_wall_reach(b):.2f} | {_wall_reach(a):.2f} | {ped:.3f} |"
        )
    add("")
    add(
        "**Staircase against its development truth** (`truth/staircase.yaml`, read with "
        "`erti.simulate.load_scene_file`; wedges whose nearest surface is a drawn foam "
        "partition left out; the truth's ceiling is the drawing's 3.75 m, uncertain by "
        "~0.1 m):"
    )
    add("")
    add("| reconstruction | nearest surface within 10 cm | no facet | steps (cm; truth 30/60/90) |")
    add("|---|---|---|---|")
    rows = [("authors' 2020 code (staircase_30s)", ref)]
    for name in ("staircase_10s", "staircase_20s", "staircase_30s", "staircase_60s"):
        if name in runs:
            rows.append((f"erti before, {name}", runs[name][0]))
            rows.append((f"erti after, {name}", runs[name][1]))
    for label, res in rows:
        t = _truth_scores(res, truth)
        frac = t["near_ok"] / max(t["near_total"], 1)
        steps = ", ".join(_fmt(100 * h, ".0f") for h in t["steps_m"])
        add(
            f"| {label} | {t['near_ok']}/{t['near_total']} ({100 * frac:.0f} %) | "
            f"{t['near_missing']} | {steps} |"
        )
    add("")
    add(
        "**Wall heights against the drawing**: per wedge whose first tall surface in the "
        "truth is a room wall (3.75 m, i.e. to the ceiling, whose light starts at "
        "~3.85 m) or a foam partition (2.44 m, drawn), the height of the reconstruction's "
        "facet there (`_wall_heights` in studies/real_data.py); median over those wedges, "
        "in brackets the wedges within 0.3 m of the drawing's height. Not every wall "
        "reaches the ceiling: the partitions stop 1.3 m short of it."
    )
    add("")
    add("| reconstruction | room walls (3.75 m) | foam partitions (2.44 m) |")
    add("|---|---|---|")
    for label, res in rows:
        wh = _wall_heights(res, truth)
        add(f"| {label} | {_height_cell(wh['room'])} | {_height_cell(wh['foam'])} |")
    if "staircase_30s" in runs:
        counts = []
        for label, res in (("erti", runs["staircase_30s"][1]), ("the authors", ref)):
            misses = _survey_misses(res, truth)
            counts.append((label, sum(g <= 1.0 for _, g in misses), len(misses)))
            if misses:
                add("")
                add(
                    f"Wedges where {label} (staircase_30s) miss the survey: "
                    + "; ".join(m for m, _ in misses)
                    + "."
                )
        width = float(
            np.degrees(np.median([w.theta_max_rad - w.theta_min_rad for w in ref.wedges]))
        )
        add("")
        possessive = {"erti": "erti's", "the authors": "the authors'"}
        add(
            " and ".join(f"{n} of {possessive[label]} {total}" for label, n, total in counts)
            + " misses lie within 1 degree of a drawn end of the surface they concern (the "
            f"wedges are {width:.1f} degrees wide). One degree is 2 cm at the steps' 1.1 m "
            "and the wedge edges are the spots' nominal angles, so such a miss tests the "
            "placement of the wedge edges and of the drawn ends as much as the "
            "reconstruction."
        )
    add("")
    dwells = [n for n in ("staircase_10s", "staircase_20s", "staircase_30s") if n in runs]
    if "staircase_60s" in runs and dwells:
        add(
            "**The same map from every dwell**: nearest facet range per wedge against the "
            "60 s reconstruction (`erti.live.compare.range_agreement`: agreement within "
            "3 cm; *within 2 sd*: the wedges with a facet in both whose nearest ranges "
            "differ by at most twice their combined posterior std, 95 % if both posteriors "
            "are calibrated):"
        )
        add("")
        add("| dwell | before | after | within 2 sd before | after |")
        add("|---|---|---|---|---|")
        for name in dwells:
            cells, within = [], []
            for i in (0, 1):
                a = range_agreement(runs[name][i], runs["staircase_60s"][i], tolerance_m=0.03)
                agree = round(a.fraction * a.num_wedges)
                cells.append(f"{agree}/{a.num_wedges} ({100 * a.fraction:.0f} %)")
                within.append(f"{100 * a.within_uncertainty(2.0):.0f} %")
            add(f"| {name} vs 60 s | {cells[0]} | {cells[1]} | {within[0]} | {within[1]} |")
        add("")
    add(
        "**Where the remaining excess lies** (at the defaults, seed 0; `.venv/bin/python "
        "studies/nuisance_evidence.py FILES --variants default --windows --by-wedge`). By "
        "wedge: the open side's wedges 0-7 still hold 32-38 % of the excess chi^2 in the "
        "empty rooms, board and mannequins and 64 % in mannequin (13-20 % in the staircase "
        "files), though the relay band (docs/model.md, N.7) took most of their light; in the "
        "staircase the two wedges where one step meets the next (13 and 16) hold 24-28 % "
        "(two fronts at nearly one range, which the prior's 0.4 m hard core keeps apart: "
        "refitted with a second front at the nearest facet's range, `python "
        "studies/partial_width.py`, staircase_60s wedge 16 goes from chi^2 per bin 1.67 to "
        "1.21 and board wedge 10 from 1.33 to 1.09, while a facet narrower than its wedge "
        "explains 1-4 % of the excess; a smaller hard core fits all nine files better but "
        'loses L-room wedges in simulation: docs/model.md, "Facets narrower than their '
        "wedge\"); in board and mannequins the objects' wedges (board 10-14, "
        "mannequins 11-14) much of the rest. By range: 14-58 % of each file's excess "
        "(`sum (z^2 - 1)` of the normalised residuals) lies within -0.1..+0.4 m of its "
        "wedges' nearest facets (board 49 %, mannequins 37 %, staircase_30s 31 %, "
        "staircase_60s 37 %, empty_room 30 %, big_empty_room 50 %), a half-metre that holds "
        "~8 % of the gated bins: what remains is the shape of the first returns, where a "
        "board's edge, a rounded mannequin or two step fronts in one wedge meet a model of "
        "vertical planes across whole wedges; the part coherent across wedges stays "
        "within +-140 in every range window (measured before the band). That shape is each "
        "wedge's own, not one the wedges share (`.venv/bin/python studies/first_return.py`, "
        "the residuals aligned on each wedge's nearest facet): one profile common to all "
        "wedges would remove 1-17 % of the first returns' excess (staircase_60s 1 %, board "
        "3 %, mannequins 14 %; mannequin 62 % of its small 55), and one profile with a free "
        "size per wedge at most 7-32 % (the leading singular value of the wedges-by-lags "
        "residuals less its value for noise). So no term that reshapes every return alike "
        "(the response's width or tail, a reflectance law, the wedge's angular weighting) "
        "can take more than about a third of it: at most 309 of staircase_60s's 2591 "
        "(chi^2/dof -0.012). Along the walls' bodies, read by elevation on the wall (`--"
        "elevation`: wedges with one facet at least 2.5 m tall), one mean residual per 7.5 "
        "deg of elevation removes 7-160 of the excess (0.5-7 % of a file's; empty_room 71, "
        "staircase_60s 58, mannequins 160): a reflectance other than Lambert's is not what "
        "is missing either."
    )
    add("")
    return L


# --- figures --------------------------------------------------------------------------
def _save(fig, path: Path) -> str:
    """Save a PNG under MAX_PNG_BYTES (lowering the resolution if needed); returns its name."""
    for dpi in (100, 85, 70, 55, 45):
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
        if path.stat().st_size <= MAX_PNG_BYTES:
            break
    return path.name


def _overlay_figure(ours: Reconstruction, ref: Reconstruction):
    """erti's plan view with the authors' facets drawn over it (orange)."""
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    fig = plot_plan_view(ours)
    ax = fig.axes[0]
    segments = [[f.p0, f.p1] for f in ref.facets]
    ax.add_collection(
        LineCollection(segments, colors="tab:orange", linewidths=1.2, linestyles="--", zorder=7)
    )
    leg = ax.get_legend()
    handles = list(leg.legend_handles)
    labels = [t.get_text() for t in leg.get_texts()]
    handles.append(Line2D([], [], color="tab:orange", ls="--", lw=1.2))
    labels.append("authors' reconstruction")
    labels[labels.index("facet (+-1 std band)")] = "erti facet (+-1 std band)"
    ax.legend(handles, labels, loc="upper right", fontsize="small", framealpha=0.9)
    ax.set_title(
        f"staircase_30s: erti ({len(ours.facets)} facets, colour = height) and the "
        f"authors ({len(ref.facets)}, orange)",
        fontsize="medium",
    )
    reach = max(float(np.hypot(*p)) for f in (*ours.facets, *ref.facets) for p in (f.p0, f.p1))
    reach = 1.1 * max(reach, 1.0)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-0.05 * reach, reach)
    return fig


def _fit_detail_figure(result: Reconstruction, meas, wedges: tuple[int, ...]):
    """A readable version of the fit for a few wedges: data, +-1 sigma, model, facets."""
    from matplotlib.figure import Figure

    from erti.plotting.fit import model_transients, wedge_signals_for

    sig = wedge_signals_for(result, meas)
    y, sd = np.asarray(sig.y), np.sqrt(np.clip(np.asarray(sig.variance), 0, None))
    r = np.asarray(sig.bin_centers_range_m())
    model = float(result.model["gain"]) * model_transients(
        result, sig.first_bin_s, sig.bin_width_s, y.shape[1]
    )
    shown = r <= 5.5
    pos = {w.index: k for k, w in enumerate(result.wedges)}
    wedges = tuple(w for w in wedges if w in pos)
    fig = Figure(figsize=(9.0, 1.9 * math.ceil(len(wedges) / 2) + 0.6), layout="constrained")
    axes = fig.subplots(math.ceil(len(wedges) / 2), 2, sharex=True, squeeze=False)
    for ax, w in zip(axes.flat, wedges, strict=False):
        k = pos[w]
        ax.fill_between(r[shown], (y[k] - sd[k])[shown], (y[k] + sd[k])[shown], color="0.82", lw=0)
        ax.plot(r[shown], y[k][shown], color="0.25", lw=0.6, label="data (±1σ)")
        ax.plot(r[shown], model[k][shown], color="tab:red", lw=1.1, label="erti model")
        for f in result.facets:
            if f.wedge == w:
                ax.axvline(f.distance_m, color="tab:blue", lw=0.8, ls=":")
                ax.text(
                    f.distance_m,
                    0.97,
                    f" {100 * f.height_m:.0f} cm",
                    color="tab:blue",
                    fontsize=7,
                    va="top",
                    transform=ax.get_xaxis_transform(),
                )
        az = math.degrees(0.5 * (result.wedges[k].theta_min_rad + result.wedges[k].theta_max_rad))
        ax.set_title(f"wedge {w} (azimuth {az:.0f}°)", fontsize=9, loc="left")
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(wedges) :]:
        fig.delaxes(ax)
    axes.flat[0].legend(fontsize=7, loc="upper right")
    fig.supxlabel("range c t / 2 (m)", fontsize=9)
    fig.supylabel("counts per 64 ps bin (difference)", fontsize=9)
    return fig


# --- tables ---------------------------------------------------------------------------
def _fmt(x: float, spec: str = ".2f") -> str:
    return "–" if x is None or not math.isfinite(x) else format(x, spec)


def _nearest(result: Reconstruction) -> dict:
    """Wedge -> its nearest facet (wedges without facets left out)."""
    return {k: f for k, f in nearest_facets(result).items() if f is not None}


def _wedge_table(ours: Reconstruction, ref: Reconstruction) -> tuple[list[str], list[int]]:
    mine, theirs = _nearest(ours), _nearest(ref)
    count_ours = {w.index: 0 for w in ours.wedges}
    count_ref = {w.index: 0 for w in ref.wedges}
    for f in ours.facets:
        count_ours[f.wedge] += 1
    for f in ref.facets:
        count_ref[f.wedge] += 1
    rows = [
        "| wedge | azimuth (deg) | erti nearest (m) | authors nearest (m) | difference (cm) "
        "| erti height (m) | authors height (m) | facets erti / authors |",
        "|---:|---:|---:|---:|---:|---:|---:|:---:|",
    ]
    flagged = []
    for w in ours.wedges:
        k = w.index
        a, b = mine.get(k), theirs.get(k)
        diff = (a.distance_m - b.distance_m) if a and b else math.nan
        flag = ""
        if not (a and b) or abs(diff) > DISAGREE_M:
            flagged.append(k)
            flag = " **"
        az = math.degrees(0.5 * (w.theta_min_rad + w.theta_max_rad))
        rows.append(
            f"| {k}{flag} | {az:.0f} | "
            + (f"{a.distance_m:.2f} ± {a.std['distance_m']:.2f}" if a else "–")
            + f" | {_fmt(b.distance_m) if b else '–'} | {_fmt(100 * diff, '+.0f')} | "
            f"{_fmt(a.height_m) if a else '–'} | {_fmt(b.height_m) if b else '–'} | "
            f"{count_ours.get(k, 0)} / {count_ref.get(k, 0)} |"
        )
    return rows, flagged


def _step_table(ours: Reconstruction, ref: Reconstruction) -> tuple[list[str], dict]:
    ref_steps = step_heights(ref)
    groups = [s.wedges for s in ref_steps]
    on_ref = step_heights(ours, groups)
    own = step_heights(ours)
    rows = [
        "| true step | paper (2020) | authors' file: wedges, height | erti on the same wedges "
        "| erti's own split: wedges, height |",
        "|---:|---:|:---|:---|:---|",
    ]

    def cell(s) -> str:
        if s is None:
            return "–"
        return (
            f"{s.wedges[0]}–{s.wedges[-1]}: **{_fmt(100 * s.height_m, '.1f')} cm** "
            f"(mean {_fmt(100 * s.mean_height_m, '.1f')})"
        )

    for i, (true_cm, paper_cm) in enumerate(zip(TRUE_STEPS_CM, PAPER_STEPS_CM, strict=True)):
        r = ref_steps[i] if i < len(ref_steps) else None
        m = on_ref[i] if i < len(on_ref) else None
        o = own[i] if i < len(own) else None
        rows.append(f"| {true_cm} cm | {paper_cm} cm | {cell(r)} | {cell(m)} | {cell(o)} |")
    summary = {
        "authors": [s.height_m for s in ref_steps],
        "erti_on_authors_wedges": [s.height_m for s in on_ref],
        "erti_own": [s.height_m for s in own],
        "own_wedges": [s.wedges for s in own],
        "authors_wedges": groups,
    }
    return rows, summary


# --- the study ------------------------------------------------------------------------
def _git_revision() -> str:
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "src"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return rev + (" + uncommitted changes in src/" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def run(data_dir: Path, docs_dir: Path, work_dir: Path, seed: int) -> None:
    """Reconstruct everything, draw the figures and write ``docs_dir / results.md``."""
    fig_dir = docs_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    work_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    # warm-up: numba compiles (or loads its cache) here, not in the first scene's runtime
    if not REUSE:
        _erti(
            "reconstruct",
            str(data_dir / "staircase_30s.mat"),
            "-o",
            str(work_dir / "warm_up.json"),
            "--preset",
            "fast",
            "--quiet",
        )

    real_paths = [data_dir / f"{name}_30s.mat" for name in SCENES]
    real_paths += [data_dir / f"{name}.mat" for name in TERM_FILES if not name.endswith("_30s")]
    for path in real_paths:
        if not path.is_file():
            raise SystemExit(f"{path}: no such file (use --data DIR)")
    sim_paths = []
    for name in builtin_scenes():
        h5 = work_dir / f"sim_{name}.h5"
        if not (REUSE and h5.is_file()):
            _erti("simulate", name, "-o", str(h5), "--seed", str(seed))
        sim_paths.append(h5)
    # every reconstruction at the defaults in one batch (erti batch's engine, issue 11)
    done = _batch(real_paths + sim_paths, work_dir / "batch", seed)

    real = []
    results: dict[str, Reconstruction] = {}
    for name in SCENES:
        path = data_dir / f"{name}_30s.mat"
        res = results[name] = done[path.stem]
        print(f"{name:15s} {len(res.facets):3d} facets  {res.runtime_s:5.1f} s", flush=True)
        meas = read_measurement(path)
        plan = _save(plot_plan_view(res), fig_dir / f"plan_{name}_30s.png")
        scene = _save(plot_scene_3d(res), fig_dir / f"scene3d_{name}_30s.png")
        real.append((name, meas, res, res.runtime_s, plan, scene))

    stair = results["staircase"]
    stair_meas = next(m for n, m, *_ in real if n == "staircase")
    ref = read_reference_reconstruction(data_dir / "reference_out_staircase_30s.mat")
    fit_png = _save(plot_fit(stair, stair_meas), fig_dir / "fit_staircase_30s.png")
    detail_png = _save(
        _fit_detail_figure(stair, stair_meas, FIT_WEDGES), fig_dir / "fit_detail_staircase_30s.png"
    )
    meas_png = _save(plot_measurement(stair_meas), fig_dir / "measurement_staircase_30s.png")
    overlay_png = _save(_overlay_figure(stair, ref), fig_dir / "overlay_staircase_30s.png")

    sims = []
    for name, h5 in zip(builtin_scenes(), sim_paths, strict=True):
        res = done[h5.stem]
        truth, _ = load_scene(name)
        acc = evaluate(res, truth, tolerance_m=0.1)
        steps = None
        if name == "staircase":
            groups = truth_step_groups(truth, res)
            steps = list(zip(groups, step_heights(res, list(groups.values())), strict=True))
        png = _save(plot_plan_view(res, truth=truth), fig_dir / f"plan_sim_{name}.png")
        sims.append((name, truth, res, acc, steps, res.runtime_s, png))
        print(f"sim {name:11s} {len(res.facets):3d} facets  {res.runtime_s:5.1f} s", flush=True)

    truth = staircase_truth(data_dir)
    assert all(abs(truth.walls[j].height_m - FOAM_HEIGHT_M) < 1e-9 for j in FOAM_WALLS)
    terms = _terms_section(_terms_runs(data_dir, work_dir, seed, done), ref, truth)
    total = time.perf_counter() - t_start
    pngs = (fit_png, detail_png, meas_png, overlay_png)
    text = _page(real, stair, ref, sims, pngs, total, seed, truth)
    text = text.rstrip("\n") + "\n\n" + "\n".join(terms) + "\n\n" + _dwell_section(docs_dir)
    text += "\n\n" + _adaptive_section(docs_dir)
    text += "\n\n" + OTHER_STUDIES
    with atomic_path(docs_dir / "results.md") as tmp:
        tmp.write_text(text, encoding="utf-8")
    summary = {
        name: {
            "facets": len(res.facets),
            "ceiling_m": res.ceiling.height_m if res.ceiling else None,
            "runtime_s": res.runtime_s,
            "max_rhat": _max_rhat(res),
        }
        for name, _, res, *_ in real
    }
    with atomic_path(work_dir / "summary.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {docs_dir / 'results.md'} and {len(list(fig_dir.glob('*.png')))} figures")
    print(f"total {total:.0f} s")


def _page(real, stair, ref, sims, pngs, total_s, seed, stair_truth) -> str:
    fit_png, detail_png, meas_png, overlay_png = pngs
    L: list[str] = []
    add = L.append
    today = datetime.date.today().isoformat()
    add("# Results: erti on the 2020 data and on simulations")
    add("")
    add("<!-- Generated by studies/real_data.py; do not edit by hand, rerun the script. -->")
    add("")
    add(
        "This page shows what `erti reconstruct` makes of the real 2020 measurements (Rapp et "
        "al., Nat. Commun. 11, 5929) at its **default settings** (the 2020 reference's budget: "
        "3000 moves per wedge per level, two resolution levels, two chains in parallel), "
        f"seed {seed}, how it compares with the authors' own reconstruction of the staircase, "
        "and how accurate it is on simulated rooms whose truth is known. Every number and "
        "figure below is regenerated by the first command; the second times the staircase "
        "reconstruction."
    )
    add("")
    add("```sh")
    add("python studies/real_data.py          # this page and docs/figures/ (a few minutes)")
    add("python benchmarks/reconstruct.py     # timing of staircase_30s (cold, warm, profile)")
    add("```")
    add("")
    add(
        f"Generated {today} from erti revision {_git_revision()}, in {total_s:.0f} s "
        f"(machine: {os.cpu_count()} cores, shared). Runtimes are wall times of the "
        "reconstruction itself (`runtime_s` in the result), which vary with the load of the "
        "machine."
    )
    add("")

    # --- real data summary
    add("## The 30 s experimental files")
    add("")
    add(
        "| scene | spots | wedges used | facets (p ≥ 0.9) | faint facets | ceiling (m) "
        "| runtime (s) | max R-hat | notes |"
    )
    add("|:---|---:|---:|---:|---:|---:|---:|---:|:---|")
    for name, meas, res, _wall, _p, _s in real:
        c = res.ceiling
        sure = sum(f.existence_probability >= 0.9 for f in res.facets)
        ceiling = f"{c.height_m:.2f} ± {c.height_std_m:.2f}" if c else "–"
        raw = res.diagnostics.get("notes", [])
        fallback = [n for n in raw if "posterior means did not fit" in n]
        notes = []
        for n in raw:
            if n in fallback:
                continue
            if "held by one chain and not by another" in n:
                n = f"{n.split()[0]} facets in one chain only"
            elif "seen only by their shadow" in n:
                n = f"{n.split()[0]} facets seen only by their shadow (docs/open-side.md)"
            notes.append(n)
        if fallback:
            notes.append(
                f"MAP values reported in {len(fallback)} wedges (posterior means fit worse)"
            )
        notes = "; ".join(notes)
        rhat = _max_rhat(res)
        add(
            f"| {name} | {meas.num_spots} | {len(res.wedges)} | {len(res.facets)} ({sure}) "
            f"| {len(_faint(res))} | {ceiling} | {res.runtime_s:.1f} | {_fmt(rhat)} | {notes} |"
        )
    add("")
    add(
        "*p ≥ 0.9*: facets with posterior existence probability at least 0.9. *Faint*: "
        f"albedo below {FAINT_ALBEDO_RATIO:g} × the file's median facet albedo (see the "
        "notes at the end). "
        "*Ceiling* is the MAP ceiling height ± the posterior standard deviation over both "
        "chains' samples; *max R-hat* is the worst of the rank-normalised split R-hat "
        "(Vehtari et al. 2021) of the number "
        "of facets, the ceiling height and the log posterior across the two chains (1 means "
        "the chains agree; above ~1.1 they explored different regions, so the ± values "
        "understate the real uncertainty)."
    )
    add("")

    # --- staircase
    ref_c = ref.ceiling
    add("## Staircase (staircase_30s) in detail")
    add("")
    add(
        "The hidden room holds a staircase of three steps, 30, 60 and 90 cm tall, about "
        "1.1 m from the edge. The authors' reconstruction of the same file "
        "(`reference_out_staircase_30s.mat`, their MATLAB code with its defaults) is read "
        "with `erti.io.reference2020.read_reference_reconstruction`; it is a result, not "
        "ground truth."
    )
    add("")
    add(
        f"* **Ceiling**: erti {stair.ceiling.height_m:.2f} ± {stair.ceiling.height_std_m:.2f} m"
        f", authors {ref_c.height_m:.2f} m (no uncertainty in their file)."
    )
    add(
        f"* **Facets**: erti {len(stair.facets)}, authors {len(ref.facets)}, in "
        f"{len(stair.wedges)} wedges."
    )
    add(
        f"* **Runtime**: erti {stair.runtime_s:.1f} s wall (2 chains on 2 cores); the authors' "
        f"file records {ref.runtime_s:.0f} s CPU (`elapsed_time`), about 300 s wall on a "
        "2-core machine."
    )
    add("")
    add("### Step heights")
    add("")
    step_rows, steps = _step_table(stair, ref)
    add(
        "How the steps are found (`erti.steps`): a wedge's *low facet* is its nearest facet "
        "between 0.8 and 1.5 m from the edge and less than 1.5 m tall. The wedges with a "
        "low facet, in wedge order, are split into three runs of consecutive wedges (at "
        "least two each) by choosing the split points that minimise the summed absolute "
        "deviation of the heights from their run's median (exhaustive search). A step's "
        "height is the median of its wedges' low-facet heights (the mean is in brackets). "
        "The split is done on the authors' reconstruction (their low facets, wedges "
        f"{steps['authors_wedges'][0][0]}–{steps['authors_wedges'][-1][-1]}), and erti is "
        "measured on the same wedges, so both answer the same question; erti's own split "
        "of its own low facets is in the last column."
    )
    add("")
    L.extend(step_rows)
    add("")
    add(
        "The paper's 41.1, 54.3, 92.1 cm are from the authors' run for the paper; their "
        "published output file, split by the rule above, gives the numbers in the third "
        "column (the two differ a little; the split rule here is ours, not theirs)."
    )
    add("")
    add("### Plan view: erti and the authors")
    add("")
    add(f"![erti and the authors' facets, staircase_30s](figures/{overlay_png})")
    add("")
    add(
        "Coloured segments: erti's facets (colour = height, opacity = existence probability, "
        "faint band = ±1 posterior std of the range). Orange dashed: the authors' facets. "
        "The authors' file does not record the sign of each facet's orientation, so their "
        "segments are drawn with a positive (counter-clockwise) rotation; their tilt may be "
        "mirrored, their range is not affected."
    )
    add("")
    add("### Wedge by wedge")
    add("")
    wedge_rows, flagged = _wedge_table(stair, ref)
    add(
        "Nearest facet per wedge (erti: posterior mean ± std; authors: their MAP). Wedge 0 "
        "is at azimuth ~180° (the open side, −x), the last wedge next to the occluding "
        f"wall. `**` marks wedges where the two nearest facets differ by more than "
        f"{100 * DISAGREE_M:.0f} cm or only one reconstruction has a facet "
        f"({len(flagged)} of {len(stair.wedges)}: {', '.join(map(str, flagged)) or 'none'})."
    )
    add("")
    add("<details><summary>Table (44 rows)</summary>")
    add("")
    L.extend(wedge_rows)
    add("")
    add("</details>")
    add("")
    add("### Figures of the erti reconstruction")
    add("")
    add("![erti plan view, staircase_30s](figures/plan_staircase_30s.png)")
    add("")
    add("![erti 3D scene, staircase_30s](figures/scene3d_staircase_30s.png)")
    add("")
    add(
        "The fit: each panel is one wedge's difference signal `y_k = m_{k+1} - m_k` "
        "(64 ps bins) with its ±1σ noise band, and the model of erti's facets and ceiling."
    )
    add("")
    add(f"![fit, staircase_30s](figures/{fit_png})")
    add("")
    add(
        "The same for six wedges, readable: the open side (wedge 5), the three steps "
        "(10, 14, 18), the back wall (30) and next to the occluding wall (42). Dotted lines: "
        "erti's facets, labelled with their heights."
    )
    add("")
    add(f"![fit of six wedges, staircase_30s](figures/{detail_png})")
    add("")
    add("The measurement: counts per spot and bin (log scale).")
    add("")
    add(f"![measurement, staircase_30s](figures/{meas_png})")
    add("")

    # --- other real scenes
    add("## The other scenes")
    add("")
    for name, _meas, res, _wall, plan, scene in real:
        if name == "staircase":
            continue
        add(f"### {name}_30s")
        add("")
        add(
            f"{len(res.facets)} facets in {len(res.wedges)} wedges, ceiling "
            f"{res.ceiling.height_m:.2f} m, {res.runtime_s:.1f} s."
        )
        add("")
        add(f"![plan view, {name}_30s](figures/{plan}) ")
        add(f"![3D scene, {name}_30s](figures/{scene})")
        add("")

    # --- simulations
    add("## Simulated scenes (known truth)")
    add("")
    add(
        "Each built-in scene is simulated at the calibrated 2020-like acquisition "
        f"(`erti simulate NAME --seed {seed}`: brute-force renderer, 45 spots, 30 s, Poisson "
        "noise) and reconstructed the same way. Scores from `erti.evaluate.evaluate` with a "
        "10 cm tolerance: a wedge's nearest true surface is *recovered* if the wedge's "
        "nearest facet lies within 10 cm of it; a facet is *spurious* if no true surface "
        "of its wedge lies within 10 cm. *Surfaces behind found*: true surfaces more than "
        "30 cm behind a wedge's nearest one (a wall behind a step or the cylinder, a step's "
        "side) that have a facet within 10 cm; some of them are entirely hidden, so not "
        "all can be found."
    )
    add("")
    add(
        "| scene | facets | recovered (≤ 10 cm) | spurious | median abs. range error (cm) "
        "| surfaces behind found | ceiling erti / truth (m) | runtime (s) | max R-hat |"
    )
    add("|:---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, truth, res, acc, _steps, _wall, _png in sims:
        err = acc.range_errors_m[np.isfinite(acc.range_errors_m)]
        med = 100 * float(np.median(np.abs(err))) if err.size else math.nan
        tc = truth.ceiling.height_m if truth.ceiling else math.nan
        add(
            f"| {name} | {acc.num_facets} | {100 * acc.recovered_fraction:.0f} % "
            f"| {100 * acc.spurious_fraction:.0f} % | {_fmt(med, '.1f')} "
            f"| {' / '.join(map(str, _behind(res, truth)))} "
            f"| {res.ceiling.height_m:.2f} / {tc:.2f} | {res.runtime_s:.1f} "
            f"| {_fmt(_max_rhat(res))} |"
        )
    add("")
    for name, _truth, _res, _acc, sim_steps, _wall, _png in sims:
        if not sim_steps:
            continue
        add(
            f"Simulated {name}: step heights. The wedges of each step are those whose "
            "bisector first hits that step's front in the truth (`erti.steps."
            "truth_step_groups`); the height is the median of erti's low facets there."
        )
        add("")
        add("| true step | wedges | erti (median) | erti (mean) | wedges with a low facet |")
        add("|---:|:---|---:|---:|---:|")
        for h, s in sim_steps:
            add(
                f"| {100 * h:.0f} cm | {s.wedges[0]}–{s.wedges[-1]} | "
                f"{_fmt(100 * s.height_m, '.1f')} cm | {_fmt(100 * s.mean_height_m, '.1f')} cm "
                f"| {s.num_facets} of {len(s.wedges)} |"
            )
        add("")
    for name, *_rest, png in sims:
        add(f"![simulated {name}: plan view with the truth in red](figures/{png})")
        add("")

    # --- notes
    add("## What does not work well")
    add("")
    L.extend(_notes(real, stair, ref, flagged, steps, sims, stair_truth))
    add("")
    return "\n".join(L)


def _notes(real, stair, ref, flagged, steps, sims, stair_truth) -> list[str]:
    """Observations; the numbers are recomputed on every run (see also the figures)."""
    out = []
    bad = [(n, _max_rhat(r)) for n, _m, r, *_ in real if _max_rhat(r) > 1.1]
    if bad:
        out.append(
            "* **The two chains often disagree.** Max R-hat above 1.1 for "
            + ", ".join(f"{n} ({v:.2f})" for n, v in bad)
            + ". The chains settle in different local modes (runs of walls with other "
            "orientation/albedo trade-offs, far walls 0.3-0.5 m apart, an extra short facet "
            "in front of a wall that one chain finds and the other not), so the ± values in "
            "the tables are within-mode spreads and understate the real uncertainty. The "
            "annealed burn-in lowered the median max R-hat from 1.57 to 1.30; 2-4x longer "
            "runs and the mode-crossing moves tried did not close the gap. Before the "
            "prior's visibility condition these R-hat values looked better (median 1.24 "
            "against 1.87 now) because facets hidden behind the walls, which the data "
            "cannot see, came and went alike in both chains; the number of visible facets "
            "disagreed as much then as now (docs/inference.md, section 8.5)."
        )
    faint = []
    for n, _m, r, *_ in real:
        fs = _faint(r)
        if fs:
            ws = sorted({f.wedge for f in fs})
            d = [f.distance_m for f in fs]
            h = [f.height_m for f in fs]
            faint.append(
                f"{n}: {len(fs)} in wedges {ws[0]}–{ws[-1]}, {min(d):.1f}–{max(d):.1f} m "
                f"away, {min(h):.1f}–{max(h):.1f} m tall"
            )
    if faint:
        out.append(
            "* **Faint short facets near the edge on the open side.** Several files get "
            f"facets with an albedo below {FAINT_ALBEDO_RATIO:g} × their median — "
            + "; ".join(faint)
            + ". In an empty room they cannot be objects. They are shadows "
            "(docs/open-side.md, `studies/open_side.py`): on the open side their own light "
            "is 4-56 counts per bin, the light they take from the wall behind them "
            "232-1053. There "
            "the wall's first return starts later and sharper, and peaks higher, "
            "than any plain wall standing on the floor can make it (as if something bright "
            "stood in front of the wall's lower part and something dark below it), and a "
            "black short facet's shadow is the model's nearest way to that shape. The "
            "posterior prefers it: in the runs of seeds 0-3 that find it, the chain that "
            "holds it has the better MAP log posterior of its run (by 20-346), and in three "
            "of the four files the best of the file's eight chains holds it. It is usually "
            "found by one chain of two (existence probability ~0.5), and the faint facet "
            "becomes the wedge's nearest surface in place of the wall. They show as faint "
            "purple segments in the plan views. Their number depends on the seed, with "
            "or without the interreflection tail (seeds 0-3, "
            "`.venv/bin/python studies/faint_facets.py board_30s big_empty_room_30s "
            "empty_room_30s`): board_30s 12, 0, 2, 2 with the tail and 3, 0, 3, 5 without; "
            "big_empty_room_30s 0, 0, 0, 8 and 0, 3, 0, 10; empty_room_30s 0 in all eight "
            "runs. The prior's visibility condition (docs/inference.md, section 3) lets the "
            "sampler find this mode more often: over seeds 0-7 of board_30s and "
            "big_empty_room_30s, 58 faint facets with it and 31 without. "
            "A single seed's count of 0 (as this page showed before the tail) was luck."
        )
    mine, theirs = _nearest(stair), _nearest(ref)
    diffs = [
        (k, mine[k].distance_m - theirs[k].distance_m) for k in flagged if k in mine and k in theirs
    ]
    if flagged:
        text = (
            f"* **Staircase: erti and the authors disagree on the nearest surface in "
            f"{len(flagged)} of {len(stair.wedges)} wedges**"
        )
        if diffs:
            text += ": " + ", ".join(f"wedge {k} ({100 * d:+.0f} cm)" for k, d in diffs)
        text += "."
        faint = _faint(stair)
        extra = [
            k
            for k in flagged
            if k in mine
            and mine[k].height_m < 1.5
            and (k not in theirs or theirs[k].height_m >= 1.5)
        ]
        if extra:
            text += (
                " In wedges "
                + ", ".join(map(str, extra))
                + " the difference is an extra short facet of erti's in front of the wall "
                "(heights "
                + ", ".join(f"{100 * mine[k].height_m:.0f}" for k in extra)
                + " cm, albedos "
                + ", ".join(f"{mine[k].albedo:.2f}" for k in extra)
                + ", existence probabilities "
                + ", ".join(f"{mine[k].existence_probability:.2f}" for k in extra)
                + "); erti's wall behind it is where the authors' is (see the overlay). "
                + (
                    "Where those facets are faint they are the artefact above; "
                    if any(mine[k] in faint for k in extra)
                    else "Such a facet can be the end of a step reaching into the wedge; "
                )
                + "they also pull erti's own step split towards the open side (last column "
                "of the step table), which is why the table measures erti on the authors' "
                "step wedges."
            )
        rest = [(k, d) for k, d in diffs if k not in extra]
        if rest:
            lo, hi = min(100 * d for _, d in rest), max(100 * d for _, d in rest)
            text += (
                " In wedges "
                + ", ".join(str(k) for k, _ in rest)
                + f" the nearest facets differ by {lo:+.0f} to {hi:+.0f} cm (erti minus "
                "authors)."
            )
        out.append(text)
    # the wall behind the steps: the second surface in the authors' step wedges
    behind = []
    for g in steps["authors_wedges"]:
        for k in g:
            a = sorted(f.distance_m for f in stair.facets if f.wedge == k)
            b = sorted(f.distance_m for f in ref.facets if f.wedge == k)
            if len(a) > 1 and len(b) > 1 and abs(a[1] - b[1]) > 0.2:
                behind.append(f"{k} ({a[1]:.2f} vs {b[1]:.2f} m)")
    if behind:
        out.append(
            "* **Behind the steps** the two reconstructions put the back wall at different "
            "ranges (erti vs authors, second facet of the wedge): "
            + ", ".join(behind)
            + ". The lower part of that wall is hidden by the steps, so it returns little "
            "light; erti models this partial occlusion, the 2020 code does not, and "
            "neither is ground truth."
        )
    capped = sum(abs(f.height_m - ref.ceiling.height_m) < 0.02 for f in ref.facets)
    farthest: dict[int, object] = {}
    for f in stair.facets:
        if f.wedge not in farthest or f.distance_m > farthest[f.wedge].distance_m:
            farthest[f.wedge] = f
    reach = np.array([f.reaches_ceiling_probability for f in farthest.values()])
    reach = reach[np.isfinite(reach)]
    ours, theirs = (_wall_heights(r, stair_truth) for r in (stair, ref))
    if ours["room"] and ours["foam"]:
        out.append(
            "* **Wall heights: the room's walls stop a little short of the ceiling.** On the "
            "staircase's truth (the wall-height table of the nuisance-terms section below) "
            "erti's facets (staircase_30s) on the room's "
            f"walls (3.75 m in the drawing, to its ceiling) are {_height_cell(ours['room'])} "
            "tall (median, in brackets within 0.3 m), the authors' "
            f"{_height_cell(theirs['room'])}; "
            "on the foam partitions (2.44 m, short of the ceiling by 1.3 m) erti's are "
            f"{_height_cell(ours['foam'])}, the authors' {_height_cell(theirs['foam'])}: the "
            f"2020 code puts {capped} of its {len(ref.facets)} facets exactly at its ceiling "
            "height, partitions included. The posterior probability that a wedge's "
            "farthest facet reaches the ceiling (`reaches_ceiling_probability`) is at least "
            f"0.5 in {int(np.sum(reach >= 0.5))} of {reach.size} wedges (median "
            f"{np.median(reach):.2f}). A wall's top is decided only weakly (the top of a "
            "wall and the ceiling near it return light at nearly the same time), and the "
            "data hold light after the top of a wall reaching the ceiling that a single "
            "bounce cannot make; the occluded-ceiling term that would let such walls reach "
            "it (docs/model.md, N.8) raises the partitions as well (to ~3.1 m), so it is off."
        )
    missed = []
    for name, truth, res, _acc, *_ in sims:
        found, total = _behind(res, truth)
        if total and found < total:
            missed.append(f"{name} {total - found} of {total}")
    if missed:
        out.append(
            "* **Simulations: surfaces behind a nearer one are often missed** ("
            + ", ".join(missed)
            + " have no facet within 10 cm): the upper part of the back wall behind the "
            "cylinder, the steps' sides, a wall seen past a corner. Their light is weak and "
            "arrives with the nearer surface's tail; some are entirely hidden."
        )
    people = []
    for n, _m, r, *_ in real:
        if n.startswith("mannequin"):
            h = [f.height_m for f in r.facets if f.distance_m < 2.0 and f.height_m < 2.0]
            h_sure = [
                f.height_m
                for f in r.facets
                if f.distance_m < 2.0 and f.height_m < 2.0 and f not in _faint(r)
            ]
            if h_sure:
                people.append(f"{n} {min(h_sure):.1f}–{max(h_sure):.1f} m")
            elif h:
                people.append(f"{n} {min(h):.1f}–{max(h):.1f} m")
    text = (
        "* Albedos are relative to a data scale estimated per file, so they are not "
        "comparable between files, nor with the authors' albedos."
    )
    if people:
        text += (
            " The mannequins' facets (nearer than 2 m, not faint) are "
            + ", ".join(people)
            + " tall, less than a standing adult; a mannequin is narrow and rounded, not a "
            "wall, and we have no ground truth to say how wrong that is."
        )
    out.append(text)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="folder of the 2020 data")
    parser.add_argument("--docs", type=Path, default=REPO_ROOT / "docs", help="output docs folder")
    parser.add_argument(
        "--work", type=Path, default=REPO_ROOT / "build" / "real_data", help="scratch folder"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="reuse reconstructions already in the scratch folder (only redraw the page)",
    )
    args = parser.parse_args(argv)
    global REUSE
    REUSE = args.reuse
    run(args.data, args.docs, args.work, args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
