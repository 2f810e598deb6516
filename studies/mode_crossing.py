"""What separates the two chains, wedge by wedge, and how often one move crosses it.

1. **Counts and swaps.** Runs the two chains of one file and seed at the default
   settings; prints each chain's mean number of facets and the wedges whose mean counts
   differ most; then, for
   every wedge where their fine-level MAP states differ, prints the change of the log
   posterior if one chain's state took the other's facets in that wedge alone (``A->B``:
   chain 0 takes chain 1's; ``B->A`` the reverse), with the prior's part of it and the
   two wedges' facets (range, height, albedo, transformed orientation). A swap that gains
   is a configuration the chain lacks and would prefer; one that loses both ways is tied
   to its neighbours or the ceiling.
2. **Crossings** (``--wedge K --range-m R``). From each chain's final state, runs
   ``--proposals`` tempered wedge proposals (:mod:`erti.inference.moves.tempered_wedge`,
   the default settings' steps with each of ``LADDERS``)
   and counts those of wedge ``K`` whose result holds a facet within 3 cm of ``R``, and
   their acceptance probability summed: how often a tempered transition creates (from
   the chain without it) or keeps (from the chain with it) that facet.

The figures of docs/inference.md, section 8.5 ("What separates the chains", "How often
a tempered transition crosses one of these modes") come from

    .venv/bin/python studies/mode_crossing.py board_30s --seed 0
    .venv/bin/python studies/mode_crossing.py staircase_30s --seed 1 --wedge 7 --range-m 1.14

(about 30 s each, plus 1-2 minutes for the crossings).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

import numpy as np
from _cli import run_study  # studies/_cli.py

from erti.inference.levels import ChainJob, build_posterior, prepare_levels, run_chains
from erti.inference.moves import TemperedWedge
from erti.inference.settings import preset_settings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))

#: Tempered-transition ladders tried for the crossings: (rungs, max temperature, steps).
LADDERS = ((8, 30.0, 2), (8, 300.0, 4), (16, 1000.0, 4))


def _describe(rows: np.ndarray, grid) -> str:
    """Facet rows as ``range m / h height / a albedo / o transformed orientation``."""
    out = []
    for t, a, h, o in rows:
        r = grid.min_range_m + grid.range_step_m * t
        out.append(f"{r:.2f}m/h{math.exp(h):.2f}/a{math.exp(a):.2f}/o{o:+.2f}")
    return " ".join(out)


def counts(post, results) -> None:
    """Print each chain's mean facet count and the wedges whose mean counts differ most."""
    L = post.data.num_wedges
    per = []
    for c, res in enumerate(results):
        cnt = np.zeros((len(res.samples), L))
        for j, (idx, _) in enumerate(res.samples):
            np.add.at(cnt[j], idx, 1)
        per.append(cnt.mean(axis=0))
        n = res.trace_num_facets
        print(f"chain {c}: {n.mean():.1f} facets on average (sd {n.std():.2f})")
    diff = per[0] - per[1]
    top = [k for k in np.argsort(-np.abs(diff))[:5] if abs(diff[k]) >= 0.05]
    print(
        "wedges whose mean facet counts differ most: "
        + ", ".join(f"w{k} {per[0][k]:.2f} vs {per[1][k]:.2f}" for k in top)
    )


def swaps(post, a, b) -> None:
    """Print the per-wedge swap gains between the states ``a`` and ``b``."""
    g = post.grid
    print(
        f"MAP log posterior: chain 0 {post.log_posterior(a):.1f}, chain 1 "
        f"{post.log_posterior(b):.1f}; ceilings {a.ceiling_height_m:.3f} / "
        f"{b.ceiling_height_m:.3f} m"
    )
    differ = []
    for k in range(post.data.num_wedges):
        ra, rb = a.wedge_rows(k), b.wedge_rows(k)
        if ra.shape == rb.shape and np.allclose(ra, rb, atol=0.3):
            continue
        differ.append(k)
        dp_ab, ll_ab = post.evaluate_wedge(a, k, rb)
        dp_ba, ll_ba = post.evaluate_wedge(b, k, ra)
        print(
            f"w{k:2d} A->B {dp_ab + ll_ab - a.loglik[k]:+8.1f} (prior {dp_ab:+6.1f})  "
            f"B->A {dp_ba + ll_ba - b.loglik[k]:+8.1f} (prior {dp_ba:+6.1f}) | "
            f"A: {_describe(ra, g)} | B: {_describe(rb, g)}"
        )
    print(f"wedges whose facets differ: {len(differ)}")


def crossings(post, settings, states, wedge: int, range_m: float, proposals: int, guided_too: bool):
    """Print, per chain and ladder, how often a tempered transition of ``wedge`` holds a
    facet within 3 cm of ``range_m``."""
    g = post.grid
    for c, st in enumerate(states):
        print(f"chain {c}, wedge {wedge}: {_describe(st.wedge_rows(wedge), g)}")
        for guided in (False, True) if guided_too else (False,):
            for rungs, tmax, steps in LADDERS:
                ladder = settings.replace(
                    tempered_wedge_rungs=rungs,
                    tempered_wedge_max_temperature=tmax,
                    tempered_wedge_steps=steps,
                    tempered_wedge_guided=guided,
                )
                tt = TemperedWedge.from_settings(post, ladder)
                rng = np.random.default_rng(1)
                n = hits = 0
                acc_hits = acc = 0.0
                for _ in range(proposals):
                    p = tt.propose(st, rng)
                    if p is None or p.wedge != wedge:
                        continue
                    n += 1
                    dp, ll = post.evaluate_wedge(st, wedge, p.rows)
                    la = dp + ll - st.loglik[wedge] + p.log_ratio
                    a = math.exp(min(la, 0.0)) if np.isfinite(la) else 0.0
                    r = g.min_range_m + g.range_step_m * p.rows[:, 0]
                    has = bool(np.any(np.abs(r - range_m) < 0.03))
                    hits += has
                    acc_hits += a * has
                    acc += a
                print(
                    f"  guided {guided!s:5s} {rungs} rungs to T = {tmax:g}, {steps} steps: "
                    f"{n} proposals of wedge {wedge}; {hits} hold a facet at "
                    f"{range_m:.2f} +- 0.03 m, acceptance-weighted {acc_hits:.2f}; "
                    f"mean acceptance {acc / max(n, 1):.3f}"
                )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", help="file stem, e.g. staircase_30s")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--wedge", type=int, help="wedge of the crossings (fine level)")
    ap.add_argument("--range-m", type=float, help="range of the facet the crossings look for")
    ap.add_argument(
        "--proposals",
        type=int,
        default=8800,
        help="tempered proposals per chain and ladder (over all wedges; ~1/L are the wedge's)",
    )
    ap.add_argument("--guided", action="store_true", help="also with guided births")
    args = ap.parse_args(argv)
    if (args.wedge is None) != (args.range_m is None):
        ap.error("--wedge and --range-m go together")
    if args.seed < 0:
        ap.error("--seed must be >= 0")
    if args.proposals < 1:
        ap.error("--proposals must be >= 1")
    if args.range_m is not None and not (math.isfinite(args.range_m) and args.range_m > 0):
        ap.error("--range-m must be a positive number of metres")
    s = preset_settings("default")
    prep = prepare_levels(read_measurement(DATA / f"{args.file}.mat"), s)
    data, _ = prep.levels[-1]
    if args.wedge is not None and not 0 <= args.wedge < data.num_wedges:
        ap.error(f"--wedge must be in 0..{data.num_wedges - 1}")
    outs = run_chains(ChainJob(s, prep.levels), args.seed, num_chains=2)
    post = build_posterior(data, s)
    counts(post, [o.levels[-1] for o in outs])
    swaps(post, *(o.levels[-1].map_state for o in outs))
    if args.wedge is not None:
        crossings(
            post,
            s,
            [o.levels[-1].final for o in outs],
            args.wedge,
            args.range_m,
            args.proposals,
            args.guided,
        )


if __name__ == "__main__":
    run_study(main)
