"""Adaptive dwell against uniform dwell on the six 60 s scenes of the 2020 data.

For each 60 s file (empty_room, big_empty_room, board, mannequin, mannequins, staircase):

* **reference**: the live reconstruction (``erti live --replay FILE_60s.mat``, seed 0)
  of the full 60 s data;
* **uniform** dwell ``tau`` in {10, 30, 60} s per spot: every spot's counts thinned
  binomially with ``p = tau / 60`` (an exact Poisson sample of a ``tau`` dwell,
  :mod:`erti.live.thinning`), replayed live with sampler seed 1;
* **adaptive** dwell (:mod:`erti.live.adaptive`, ``erti live --replay FILE --adaptive
  --max-dwell-s 60``): 5 s steps up to 60 s, the first spot 30 s, for two settings of
  the stopping rule; then **uniform at the same total time** (each spot the adaptive run's mean
  dwell).

Accuracy of each map: the share of wedges whose nearest-surface range agrees with the
reference within 10 cm, and within 3 cm (both empty counts as agreeing;
:func:`erti.live.compare.range_agreement`); the "uniform 60 s" row (the reference's data,
another sampler seed) is the floor set by the sampler's own variability. On the
staircase also the recovered fraction against the development
truth (``truth/staircase.yaml``, :func:`erti.evaluate.evaluate`, 10 cm tolerance).
Thinning draws from seed 2, the same for every policy.

Run from the repo root: ``.venv/bin/python studies/adaptive_dwell.py [--scenes a,b]``.
Prints a Markdown table, writes ``build/adaptive_dwell.json`` and, for all six scenes,
the summary and per-scene tables into docs/live.md between its ``adaptive-table``
markers (``--report-only`` rewrites them from the JSON without running anything).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _markers import write_between  # studies/_markers.py

from erti.evaluate import evaluate
from erti.io.read import read_measurement
from erti.live import LiveReconstruction, LiveSettings
from erti.live.adaptive import AdaptivePolicy, replay_adaptive
from erti.live.compare import range_agreement
from erti.live.session import replay
from erti.live.thinning import thin_measurement
from erti.simulate import load_scene_file

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")
UNIFORM_S = (10.0, 30.0, 60.0)
#: (min_probability, max_range_std_m) of the adaptive policies compared
POLICIES = ((0.9, 0.02), (0.8, 0.03))
THIN_SEED = 2


def _live(meas, seed):
    with tempfile.TemporaryDirectory() as tmp:
        return replay(
            meas, Path(tmp) / "m.json", settings=LiveSettings.from_measurement(meas), seed=seed
        )


def _adaptive(meas, policy, seed):
    live = LiveReconstruction(LiveSettings.from_measurement(meas), seed=seed)
    dwells = replay_adaptive(meas, live, policy, rng=THIN_SEED)
    live.finish()
    return live.snapshot(), dwells


def _record(rows, name, ref, truth, policy, result, dwells) -> None:
    agree = range_agreement(result, ref, tolerance_m=0.10).fraction
    agree3 = range_agreement(result, ref, tolerance_m=0.03).fraction
    rec = evaluate(result, truth).recovered_fraction if name == "staircase" else None
    row = {
        "scene": name,
        "policy": policy,
        "total_dwell_s": float(np.sum(dwells)),
        "mean_dwell_s": float(np.mean(dwells)),
        "agreement_10cm": agree,
        "agreement_3cm": agree3,
        "dwells_s": [float(x) for x in dwells],
        "truth_recovered": rec,
    }
    rows.append(row)
    truth_text = "" if rec is None else f"{100 * rec:.1f} %"
    print(
        f"| {name} | {policy} | {row['total_dwell_s']:.0f} | {row['mean_dwell_s']:.1f} "
        f"| {100 * agree:.1f} % | {100 * agree3:.1f} % | {truth_text} |",
        flush=True,
    )


def _role(rows_of_scene: list[dict]) -> list[str]:
    """The role of each row of one scene: uniform 10/30/60, adaptive A/B, same total A/B."""
    roles, adaptive = [], 0
    for row in rows_of_scene:
        policy = row["policy"]
        if policy.startswith("reference"):
            roles.append("reference")
        elif policy.startswith("adaptive"):
            adaptive += 1
            roles.append("adaptive " + "AB"[adaptive - 1])
        elif policy.endswith("(same total)"):
            roles.append("uniform, same total as " + "AB"[adaptive - 1])
        else:
            roles.append(policy)
    return roles


def tables(rows: list[dict]) -> list[str]:
    """Markdown: the summary over scenes (dwell summed, agreement averaged) and per scene."""
    by_role: dict[str, list[dict]] = {}
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    for name in scenes:
        mine = [r for r in rows if r["scene"] == name]
        for role, row in zip(_role(mine), mine, strict=True):
            by_role.setdefault(role, []).append(row)
    out = [
        f"Summary over the {len(scenes)} scenes (total dwell summed over scenes; agreement "
        "averaged):",
        "",
        "| policy | total dwell (s) | mean dwell per spot (s) | agreement (10 cm) | "
        "agreement (3 cm) |",
        "|---|---|---|---|---|",
    ]
    for role, group in by_role.items():
        if role == "reference":
            continue
        total = sum(r["total_dwell_s"] for r in group)
        spots = sum(len(r["dwells_s"]) for r in group)
        label = role + (" (sampler-seed floor)" if role == "uniform 60 s" else "")
        out.append(
            f"| {label} | {total:.0f} | {total / spots:.1f} | "
            f"{100 * np.mean([r['agreement_10cm'] for r in group]):.1f} % | "
            f"{100 * np.mean([r['agreement_3cm'] for r in group]):.1f} % |"
        )
    out += [
        "",
        "Per scene:",
        "",
        "| scene | policy | total dwell (s) | mean dwell per spot (s) | agreement with 60 s map "
        "(10 cm) | (3 cm) | truth recovered |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rec = r.get("truth_recovered")
        rec_text = "" if rec is None else f"{100 * rec:.1f} %"
        if r["policy"].startswith("reference"):
            out.append(f"| {r['scene']} | {r['policy']} | | 60.0 | 100 % | 100 % | {rec_text} |")
            continue
        out.append(
            f"| {r['scene']} | {r['policy']} | {r['total_dwell_s']:.0f} | "
            f"{r['mean_dwell_s']:.1f} | {100 * r['agreement_10cm']:.1f} % | "
            f"{100 * r['agreement_3cm']:.1f} % | {rec_text} |"
        )
    return out


def write_doc(path: Path, lines: list[str]) -> None:
    """The study's tables between the page's ``adaptive-table`` markers."""
    write_between(path, "adaptive-table", lines, "Live")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--out", default=str(REPO_ROOT / "build" / "adaptive_dwell.json"))
    ap.add_argument(
        "--report-only", action="store_true", help="rewrite docs/live.md's tables from --out"
    )
    args = ap.parse_args()
    doc = REPO_ROOT / "docs" / "live.md"
    if args.report_only:
        write_doc(doc, tables(json.loads(Path(args.out).read_text())))
        print(f"wrote the tables of {doc}")
        return
    truth, _ = load_scene_file(Path(args.data) / "truth" / "staircase.yaml")
    rows = []
    print(f"load average at start: {os.getloadavg()}", flush=True)
    print(
        "| scene | policy | total dwell (s) | mean dwell per spot (s) | agreement with "
        "60 s map (10 cm) | (3 cm) | truth recovered |"
    )
    print("|---|---|---|---|---|---|---|", flush=True)
    for name in args.scenes.split(","):
        t0 = time.perf_counter()
        meas = read_measurement(Path(args.data) / f"{name}_60s.mat")
        ref = _live(meas, seed=0)

        if name == "staircase":
            rows.append(
                {
                    "scene": name,
                    "policy": "reference (live 60 s, seed 0)",
                    "truth_recovered": evaluate(ref, truth).recovered_fraction,
                }
            )
            print(
                f"| {name} | reference (live 60 s, seed 0) | {60 * meas.num_spots} | 60.0 "
                f"| 100 % | 100 % | {100 * rows[-1]['truth_recovered']:.1f} % |",
                flush=True,
            )
        for tau in UNIFORM_S:
            m = meas if tau == meas.dwell_s else thin_measurement(meas, tau, rng=THIN_SEED)
            _record(
                rows,
                name,
                ref,
                truth,
                f"uniform {tau:g} s",
                _live(m, seed=1),
                [tau] * meas.num_spots,
            )
        for prob, std in POLICIES:
            policy = AdaptivePolicy(
                max_dwell_s=60.0, step_s=5.0, min_probability=prob, max_range_std_m=std
            )
            result, dwells = _adaptive(meas, policy, seed=1)
            _record(
                rows,
                name,
                ref,
                truth,
                f"adaptive (p >= {prob:g}, range std <= {100 * std:g} cm)",
                result,
                dwells,
            )
            tau = round(float(np.mean(dwells)), 1)
            m = thin_measurement(meas, tau, rng=THIN_SEED)
            _record(
                rows,
                name,
                ref,
                truth,
                f"uniform {tau:g} s (same total)",
                _live(m, seed=1),
                [tau] * meas.num_spots,
            )
        print(f"<!-- {name}: {time.perf_counter() - t0:.0f} s -->", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=1) + "\n")
    print(f"load average at the end: {os.getloadavg()}")
    if set(args.scenes.split(",")) == set(SCENES):
        write_doc(doc, tables(rows))
        print(f"wrote the tables of {doc}")


if __name__ == "__main__":
    main()
