"""Hidden facets: how many facets no light reaches, and what they do to chain agreement.

A facet is hidden when the nearer facets of its wedge hide all of it (the forward
model's occlusion, docs/model.md M6; :func:`erti.forward.hidden_facets`): it returns no
light, so the data say nothing about it. With the prior's visibility condition off
(``visible_facets_only: false``) the sampler keeps such facets as the prior allows;
with it on (the default) there are none. For each file and seed this runs the chains
of both variants (the fine level's records) and prints the mean number of hidden facets
per sample, the correlation of the log posterior with it, and the rank-normalised split
R-hat (Vehtari et al. 2021) of the number of all facets and of visible facets across the
two chains. The figures quoted in docs/inference.md (section 3 and section 8.5) come from

    .venv/bin/python studies/hidden_facets.py

(the six 30 s files, seeds 0 and 1; about 3 minutes).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from _cli import run_study, seed_list  # studies/_cli.py

from erti.forward import hidden_facets
from erti.inference.diagnostics import rank_rhat
from erti.inference.levels import ChainJob, build_posterior, prepare_levels, run_chains
from erti.inference.settings import preset_settings
from erti.inference.transforms import physical_rows
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
FILES = (
    "big_empty_room_30s",
    "board_30s",
    "empty_room_30s",
    "mannequin_30s",
    "mannequins_30s",
    "staircase_30s",
)


def _hidden_per_sample(chain, data, grid) -> np.ndarray:
    """Number of hidden facets in each recorded sample of one chain's last level."""
    out = []
    for j, (wedges, rows) in enumerate(chain.samples):
        phys = physical_rows(rows, grid, chain.trace_ceiling[j, 0])
        out.append(
            sum(
                int(hidden_facets(phys[wedges == k], data.model_half_angle_rad[k]).sum())
                for k in np.unique(wedges)
            )
        )
    return np.array(out, float)


def run(stem: str, seed: int, visible_only: bool) -> dict:
    """One reconstruction's chains and the hidden-facet statistics of their records."""
    s = preset_settings("default", {"visible_facets_only": visible_only})
    prep = prepare_levels(read_measurement(DATA / f"{stem}.mat"), s)
    outs = run_chains(ChainJob(s, prep.levels), seed, num_chains=s.chains)
    data = prep.levels[-1][0]
    grid = build_posterior(data, s).grid
    chains = [o.levels[-1] for o in outs]
    hidden = np.array([_hidden_per_sample(c, data, grid) for c in chains])
    total = np.array([c.trace_num_facets for c in chains], float)
    lp = np.concatenate([c.trace_log_posterior for c in chains])
    h = hidden.ravel()
    corr = float(np.corrcoef(lp, h)[0, 1]) if h.std() > 0 else float("nan")
    return {
        "hidden": float(h.mean()),
        "corr": corr,
        "rhat_total": rank_rhat(total),
        "rhat_visible": rank_rhat(total - hidden),
        "visible_means": (total - hidden).mean(axis=1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=list(FILES), help="file stems")
    ap.add_argument("--seeds", type=seed_list, default="0,1", help="comma-separated sampler seeds")
    args = ap.parse_args()
    seeds = args.seeds
    print(
        f"{'file':20s} {'seed':>4s} {'condition':>9s} {'hidden':>6s} {'corr':>6s} "
        f"{'R-hat all':>9s} {'R-hat visible':>13s}  visible facets per chain"
    )
    summary: dict[bool, list] = {False: [], True: []}
    for stem in args.files:
        for seed in seeds:
            for visible_only in (False, True):
                r = run(stem, seed, visible_only)
                summary[visible_only].append(r)
                print(
                    f"{stem:20s} {seed:4d} {'on' if visible_only else 'off':>9s} "
                    f"{r['hidden']:6.1f} {r['corr']:6.2f} {r['rhat_total']:9.2f} "
                    f"{r['rhat_visible']:13.2f}  {np.round(r['visible_means'], 1).tolist()}",
                    flush=True,
                )
    for visible_only, rows in summary.items():
        print(
            f"condition {'on ' if visible_only else 'off'}: {len(rows)} runs, hidden facets "
            f"per sample median {np.median([r['hidden'] for r in rows]):.1f}, median R-hat "
            f"of all facets {np.nanmedian([r['rhat_total'] for r in rows]):.2f}, of visible "
            f"facets {np.nanmedian([r['rhat_visible'] for r in rows]):.2f}"
        )


if __name__ == "__main__":
    run_study(main)
