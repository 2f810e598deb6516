"""Faint facets per seed: how many facets of a reconstruction are faint, over seeds.

A facet is faint when its albedo is below ``FAINT_ALBEDO_RATIO`` (0.1) x the median albedo
of its reconstruction (the definition of docs/results.md). Prints, per file and settings
variant, the count for each seed; the figures quoted in docs/results.md ("Faint short
facets") come from

    .venv/bin/python studies/faint_facets.py board_30s big_empty_room_30s empty_room_30s

(seeds 0-3, default settings with and without the interreflection tail). ``--set KEY=VALUE``
(repeatable; VALUE read as JSON) runs one more variant with those settings changed, e.g.
``--set hard_core_m=0.05`` (docs/open-side.md).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from _cli import parse_set, run_study, seed_list  # studies/_cli.py

from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
FAINT_ALBEDO_RATIO = 0.1
VARIANTS = {"default": {}, "no tail": {"interreflection": False}}


def faint_count(result) -> int:
    """Number of facets with albedo < FAINT_ALBEDO_RATIO x the median albedo."""
    albedo = np.array([f.albedo for f in result.facets])
    if albedo.size == 0:
        return 0
    return int(np.sum(albedo < FAINT_ALBEDO_RATIO * np.median(albedo)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", help="file stems, e.g. board_30s")
    ap.add_argument("--seeds", type=seed_list, default="0,1,2,3")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--only-set", action="store_true", help="run the --set variant only")
    args = ap.parse_args(argv)
    seeds = args.seeds
    variants = {} if args.only_set else dict(VARIANTS)
    if args.set:
        variants[" ".join(args.set)] = parse_set(args.set)
    for stem in args.files:
        meas = read_measurement(DATA / f"{stem}.mat")
        for name, changes in variants.items():
            counts = [
                faint_count(reconstruct(meas, preset_settings("default", changes), seed=s))
                for s in seeds
            ]
            print(f"{stem:22s} {name:8s} faint facets per seed {seeds}: {counts}", flush=True)


if __name__ == "__main__":
    run_study(main)
