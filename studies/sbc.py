"""Simulation-based calibration and interval coverage of erti's reconstruction.

For each of ``--rooms`` random rooms (:func:`erti.calibration.random_room`, seeds from
``SeedSequence([seed, room])``) four reconstructions are run:

* arm **model**: data from the inference's own closed-form model and Poisson noise
  (:func:`erti.calibration.model_measurement`), the truth being the room's facet form;
* arm **simulator**: data from erti's simulator (brute-force renderer,
  :func:`erti.simulate.simulate`), the truth being the room;
* each once as measured and once as the **negative control** (counts x 4:
  :func:`erti.calibration.overconfident`), whose likelihood claims half the true noise.

Per reconstruction the ranks of the true ceiling height and of every wedge's true nearest
range among the thinned posterior draws, and whether the 68 % and 95 % intervals contain
them, are appended to a JSON-lines file (``--records``; an interrupted run resumes). Then
docs/calibration.md and docs/figures/sbc_*.png are written.

Run: ``.venv/bin/python studies/sbc.py [--rooms 50] [--preset default|reduced]
[--records sbc_records.jsonl] [--report-only]``

An experiment on one arm with changed settings, printing its coverage without touching
the docs (its own records file)::

    .venv/bin/python studies/sbc.py --records nonuis.jsonl --runs "model:as measured" \
        --set pedestal=false --set interreflection=false --summary-only
"""

from __future__ import annotations

import argparse
import datetime
import json
import subprocess
import time
from pathlib import Path

import numpy as np
from _cli import parse_set  # studies/_cli.py

from erti.calibration import (
    LEVELS,
    RoomCalibration,
    StudySummary,
    calibrate_room,
    facet_truth,
    model_measurement,
    overconfident,
    random_room,
    reconstruct_with_draws,
    room_seeds,
    scene_truth,
    summarise,
)
from erti.inference.settings import ReconstructionSettings
from erti.io.atomic import atomic_path
from erti.simulate import Acquisition, simulate

REPO = Path(__file__).resolve().parents[1]
ARMS = ("model", "simulator")
CONTROLS = ("as measured", "counts x4")
PRESETS = {
    "default": ReconstructionSettings(),
    # a quarter of the budget, for quick looks; the doc says which preset produced it
    "reduced": ReconstructionSettings(iterations=750),
}


def run_one(room: int, arm: str, control: str, seed: int, settings) -> RoomCalibration:
    """Simulate room ``room`` in ``arm``, reconstruct, and calibrate."""
    room_seed, noise_seed, recon_seed, rank_seed = room_seeds(seed, room)
    scene = random_room(room_seed)
    acq = Acquisition()
    if arm == "model":
        meas, facets = model_measurement(scene, acq, rng=noise_seed)
    else:
        meas, facets = simulate(scene, acq, rng=noise_seed), None
    if control == "counts x4":
        meas = overconfident(meas, 4)
    result, draws = reconstruct_with_draws(meas, settings, seed=recon_seed)
    if facets is not None:
        ceiling, nearest = facet_truth(scene, facets, result, settings.min_height_m)
    else:
        ceiling, nearest = scene_truth(scene, result)
    return calibrate_room(result, draws, ceiling, nearest, rng=rank_seed)


def _to_json(rc: RoomCalibration) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in rc._asdict().items()}


def _from_json(d: dict) -> RoomCalibration:
    return RoomCalibration(**{k: (np.array(v) if isinstance(v, list) else v) for k, v in d.items()})


def load_records(path: Path) -> dict[tuple[str, str, int], RoomCalibration]:
    out = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                d = json.loads(line)
                out[(d["arm"], d["control"], d["room"])] = _from_json(d["calibration"])
    return out


#: The interpretation of the tables, written after looking at them (kept in the script so
#: that the page is regenerated whole; revise it when the numbers change).
READING = [
    "* **Which code.** These records were produced with the defaults of the revision",
    "  named above: pedestal, interreflection-tail and relay-band nuisance terms on,",
    "  ceiling step 0.004, the annealed burn-in (`anneal_temperature: 10`,",
    "  docs/inference.md section 8.5), the pedestal fraction robust to objects nearer",
    "  than 0.9 m (docs/model.md N.1), the ceiling search about the data's onsets",
    "  (docs/inference.md section 1) and the prior's visibility condition (no facet",
    "  hidden entirely by nearer ones; docs/inference.md section 3). Before the pedestal",
    "  and ceiling-search changes (revision 2b518c4), 9 of the",
    "  50 rooms started their chains 0.4-3.2 m from the true ceiling (a near object",
    "  read as a pedestal 2-18x the wedges' light, or a low ceiling's narrow score",
    "  peak missed) and never found it: ceiling 78 % / 82 %, nearest range 60 % / 82 %",
    "  (model arm). Now every room starts within 3 cm of its ceiling",
    "  (`tests/inference/test_init.py`).",
    "* **Ceiling: too wide, and why.** The posterior intervals over-cover (model",
    "  arm 90 % / 100 %, simulator 96 % / 100 %) and the ranks are humped (KS p 0.0037",
    "  and 0.012): the truth sits nearer the posterior's centre than its width says.",
    "  The spread of the ranks, `sd(Phi^-1(rank))`, is 0.50 (model) and 0.55",
    "  (simulator) where an exact posterior gives 1. The cause is a known approximation",
    "  of the likelihood: it treats successive differences `y_k = c_(k+1) - c_k` as",
    "  independent, but they share a histogram, and the ceiling moves every wedge's",
    "  light alike, so its information telescopes (`sum_k y_k = c_L - c_0`). The",
    "  sandwich of that misspecified likelihood predicts, with the facets held at the",
    "  truth, an error sd of 0.23-0.40 (median 0.30) x the posterior sd",
    "  (`python studies/difference_correlation.py --records RECORDS` checks its algebra",
    "  against dense matrices and prints these figures); the facets' trade-offs with",
    "  the ceiling widen the real errors towards the spread observed. The control",
    "  agrees: claiming half the noise raises the spread to 0.75 (model) and",
    "  0.87 (simulator), closer to 1, which is why the control does not fail for",
    "  the ceiling's posterior (78 % / 96 % and 78 % / 94 %). The same approximation is",
    "  harmless for one wedge's own light (with every",
    "  wedge free, a wedge amplitude's marginal variance is `v_k + v_(k+1)` under both",
    "  likelihoods). The exact Gaussian likelihood of the differences is known in",
    "  closed form (docs/inference.md section 3) but couples adjacent wedges (their",
    "  amplitudes' posterior correlation -0.5), which single-wedge moves would mix",
    "  slowly; it is not built. The ceiling's reported interval (MAP +- z std) covers",
    "  64 % / 96 % (model) and 62 % / 96 % (simulator): near nominal, but only because",
    "  a too-wide std meets a MAP that is a noisier estimate than the posterior mean.",
    "* **Nuisance terms are not the cause.** The model arm with the pedestal and the",
    "  interreflection tail off (`--runs 'model:as measured' --set pedestal=false --set",
    "  interreflection=false --summary-only`): ceiling 96 % / 100 %, ranks KS p 0.011;",
    "  nearest range 63 % / 87 %, the same as with them (measured at revision d0ec601,",
    "  before the visibility condition and the relay band).",
    "* **Nearest range: limited by mixing.** 65 % / 89 % (model) and 64 % / 88 %",
    "  (simulator; 63 % / 87 % before the visibility condition, 60 % / 82 % before the",
    "  pedestal change), reported 62 % / 86 %. The 95 % interval covers 93 % (model) and",
    "  91 % (simulator) of the wedges whose trace has an ESS of 10-100 and 85 % of",
    "  those below 10 (the median max R-hat per room is 1.46 (model) and 1.43",
    "  (simulator), 1.16 before the visibility condition, which removed the hidden",
    "  facets that had made the chains look alike; docs/inference.md section 8.5)",
    "  (the median ESS is ~12 of 1500 draws): the misses are wedges whose two chains sit",
    "  in different modes, so the interval is the spread within a mode. The pooled ranks",
    "  slope down (the posterior's nearest facet lies behind the true one more often",
    "  than in front); the one-wedge-per-room ranks, with little power, pass in the",
    "  model arm (chi2 p 0.17, KS p 0.014) and just fail in the simulator arm (chi2 p",
    "  0.0089, KS p 0.026).",
    "* **Negative control** (counts x4: a likelihood claiming half the true noise): on",
    "  the nearest range it fails as it must, in both arms (68 %: 45 % and 44 %; 95 %:",
    "  68 % and 66 %; pooled ranks chi2 p 2e-91 and 2e-88); on the ceiling its posterior",
    "  coverage falls from 90-96 % to 78 % (68 %) and from 100 % to 94-96 % (95 %), so",
    "  it does not fall below nominal, for the reason above; its reported 95 % interval",
    "  does in the model arm (84 %).",
    "* **Target** (68 % and 95 % within +- 5 points over >= 50 rooms): **not met**. The",
    "  nearest range under-covers (68 %: 64-65 %, at the band's edge; 95 %: 88-89 %)",
    "  because of the chains' mode-sticking (docs/inference.md, section 8.5); the",
    "  ceiling over-covers because the likelihood of independent differences understates",
    "  what the data say about it (conservative, not over-confident).",
]


def rank_figure(rooms: list[RoomCalibration], title: str, path: Path, rng_seed: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(rng_seed)
    ceiling = np.array([r.ceiling_rank for r in rooms])
    pick = np.array([r.nearest_rank[rng.integers(r.nearest_rank.size)] for r in rooms])
    pooled = np.concatenate([r.nearest_rank for r in rooms])
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    for ax, u, name in zip(
        axes,
        (ceiling, pick, pooled),
        ("ceiling height", "nearest range (one wedge per room)", "nearest range (all wedges)"),
        strict=True,
    ):
        bins = max(2, min(20, u.size // 5))
        ax.hist(u, bins=bins, range=(0, 1), color="0.55", edgecolor="white")
        expected = u.size / bins
        band = 1.96 * np.sqrt(expected * (1 - 1 / bins))
        ax.axhspan(expected - band, expected + band, color="tab:blue", alpha=0.15, lw=0)
        ax.axhline(expected, color="tab:blue", lw=1)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("fractional rank of the truth")
    axes[0].set_ylabel("rooms / wedges")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def _cov(c) -> str:
    return f"{100 * c.fraction:.0f} % ({c.num_covered}/{c.num_intervals})"


def _p(x: float) -> str:
    return f"{x:.2g}" if x >= 1e-4 else f"{x:.0e}"


def write_doc(
    summaries: dict[tuple[str, str], StudySummary],
    records: dict,
    preset: str,
    num_rooms: int,
    elapsed_s: float,
    seed: int,
    code_revision: str | None = None,
) -> None:
    rev = (
        code_revision
        or subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO
        ).stdout.strip()
    )
    s = PRESETS[preset]
    lines = [
        "# Calibration of the posterior: SBC and interval coverage",
        "",
        "<!-- Generated by studies/sbc.py; do not edit by hand, rerun the script. -->",
        "",
        "Does a reported 68 % interval contain the truth 68 % of the time? This page checks",
        "erti's posterior by simulation-based calibration (SBC; Talts, Betancourt, Simpson,",
        "Vehtari, Gelman 2018, *Validating Bayesian inference algorithms with",
        "simulation-based calibration*) and by the coverage of its intervals, on random",
        "rooms whose truth is known. Code: `erti.calibration`; regenerate with",
        "",
        "```sh",
        f"python studies/sbc.py --rooms {num_rooms} --preset {preset} --seed {seed}",
        "```",
        "",
        f"Generated {datetime.date.today().isoformat()} from erti revision {rev} in "
        f"{elapsed_s / 60:.0f} min of reconstructions (2 shared cores). Settings: "
        + (
            "the **defaults** (3000 moves per wedge per level, 2 chains, thin 2)."
            if preset == "default"
            else f"**reduced** (`iterations={s.iterations}`, otherwise the defaults); "
            "the coverage claims below hold for these settings only."
        ),
        "",
    ]
    short = [
        f"{a}, {c}: {sm.num_rooms} rooms"
        for (a, c), sm in summaries.items()
        if sm.num_rooms < num_rooms
    ]
    if short:
        lines += [
            "**Incomplete rows** (the run was stopped before they reached "
            f"{num_rooms} rooms): " + "; ".join(short) + ".",
            "",
        ]
    lines += [
        "## What is checked, and what SBC can promise here",
        "",
        "SBC's theorem: if the truth is drawn from the prior, the data from the likelihood,",
        "and `L` independent draws from the exact posterior, the rank of the truth among",
        "them is uniform on `0..L`. erti's pipeline does not meet its premises exactly, so",
        "two arms are run and reported separately:",
        "",
        "* **model** arm: the room is turned into the facet configuration the model can",
        "  represent (per wedge, every surface the bisector ray hits becomes a facet",
        "  spanning the wedge, orientation capped at 1.2 rad, inside the prior's 1.3 rad",
        "  bound and 0.4 m hard core: `erti.calibration.facetize`), rendered with the",
        "  inference's own closed-form model plus Poisson noise",
        "  (`erti.calibration.model_measurement`). The likelihood is then the inference's,",
        "  up to its own approximations (Gaussian differences with variances estimated from",
        "  the counts; the model evaluated on 64 ps analysis bins). The ceiling height is",
        "  drawn from the inference's own Gamma(4, 1 m) prior (truncated to 2-6 m, the",
        "  heights the 50 ns window and the objects allow); the facets are **not** drawn",
        "  from the point-process prior (whose support, range grid and albedo scale are",
        "  set from the data: the detector gate and the estimated gain), so rank",
        "  uniformity is not exact: it is expected only where the likelihood dominates the",
        "  prior (the ceiling's posterior is millimetres wide against a prior metres wide;",
        "  a wall's range is fixed to millimetres by its leading edge). A failure here is",
        "  a failure of the sampler (or of that dominance), not of the physics.",
        "* **simulator** arm: the same rooms measured with erti's simulator (brute-force",
        "  renderer, `erti.simulate`), truth = the room itself. This adds every model",
        "  mismatch (corners inside a wedge, cylinders, discretisation of the renderer)",
        "  and is a coverage study, not an SBC: nothing promises uniform ranks.",
        "* **negative control** (`counts x4`, `erti.calibration.overconfident`): every",
        "  count multiplied by 4. The differences and their noise scale by 4, the",
        "  variances estimated from the counts only by 4, so the likelihood claims half",
        "  the true noise standard deviation; the gain is estimated from the data, so",
        "  nothing else changes. Its ranks must pile up at 0 and 1 and its coverage drop.",
        "",
        "**Quantities.** The ceiling height, and per wedge the *nearest range*: the",
        "distance from the edge base to the nearest point, within the wedge, of the",
        f"nearest surface at least `min_height_m` ({s.min_height_m} m) tall. For a",
        "posterior draw it is the smallest `distance_m` of the draw's facets of that",
        "height in the wedge (a facet's `distance_m` is its nearest point in the wedge); a",
        "draw without such a facet has nearest range `+inf` (nothing is hit), an ordinary",
        "value for ranks and quantiles.",
        "",
        "**Ranks.** Per quantity the post-burn-in draws of both chains are thinned to about",
        "their effective sample size (rank-normalised bulk ESS, Vehtari et al. 2021;",
        "a chain whose draws never change counts as one draw), as Talts et al. recommend:",
        "correlated draws give U-shaped rank histograms even for an exact sampler. The",
        "rank `r` of the truth among the `L` kept draws becomes `u = (r + V)/(L + 1)`,",
        "`V ~ U(0, 1)`, uniform on (0, 1) under SBC whatever `L` is. Uniformity is tested",
        "by Pearson's chi-square on equal bins (at least 5 expected per bin) and the exact",
        "KS test, on **independent** ranks: one per room for the ceiling, and for the",
        "nearest range one wedge per room drawn at random. The pooled ranks of all wedges",
        "are correlated within a room (shared gain, ceiling, walls): their p-values are",
        "shown but are descriptive only.",
        "",
        "**Coverage.** *Posterior interval*: the equal-tailed 68 % / 95 % interval of all",
        "the draws. *Reported*: what `erti reconstruct` prints, the ceiling's MAP height",
        "+- z x its posterior std and the nearest facet's posterior-mean distance +- z x",
        "its std (z = 0.994, 1.960); a wedge where the reconstruction reports no facet is",
        "not covered. Coverage of the nearest range is pooled over all (room, wedge), so",
        "its binomial error is an underestimate. The target is nominal +- 5 points.",
        "",
        "## Results",
        "",
        "### Ceiling height",
        "",
        "| arm | data | rooms | 68 % posterior interval | 95 % posterior interval "
        "| 68 % reported | 95 % reported | ranks: chi2 p | ranks: KS p | median ESS |",
        "|:---|:---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for (arm, control), sm in summaries.items():
        cu = sm.ceiling_uniformity
        lines.append(
            f"| {arm} | {control} | {sm.num_rooms} | "
            f"{_cov(sm.ceiling_coverage[0])} | {_cov(sm.ceiling_coverage[1])} | "
            f"{_cov(sm.ceiling_reported_coverage[0])} | "
            f"{_cov(sm.ceiling_reported_coverage[1])} | "
            f"{_p(cu.chi2_p_value)} | {_p(cu.ks_p_value)} | {sm.median_ceiling_ess:.1f} |"
        )
    lines += [
        "",
        "### Nearest range per wedge",
        "",
        "| arm | data | rooms x wedges | 68 % posterior interval | 95 % posterior interval "
        "| 68 % reported | 95 % reported | ranks, 1 wedge/room: chi2 p, KS p "
        "| ranks, all wedges: chi2 p, KS p | median ESS | stuck traces |",
        "|:---|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for (arm, control), sm in summaries.items():
        nu, npu = sm.nearest_uniformity, sm.nearest_pooled_uniformity
        lines.append(
            f"| {arm} | {control} | {sm.nearest_coverage[0].num_intervals} | "
            f"{_cov(sm.nearest_coverage[0])} | {_cov(sm.nearest_coverage[1])} | "
            f"{_cov(sm.nearest_reported_coverage[0])} | "
            f"{_cov(sm.nearest_reported_coverage[1])} | "
            f"{_p(nu.chi2_p_value)}, {_p(nu.ks_p_value)} | "
            f"{_p(npu.chi2_p_value)}, {_p(npu.ks_p_value)} | "
            f"{sm.median_nearest_ess:.1f} | {100 * sm.stuck_fraction:.0f} % |"
        )
    lines += [
        "",
        "*stuck traces*: (room, wedge) nearest-range traces that never changed over the",
        "post-burn-in draws of both chains. Chi-square with "
        f"{min(20, max(2, num_rooms // 5))} bins for one rank per room.",
        "",
        "### Mixing and coverage",
        "",
        "The chains' agreement per arm (median over rooms of the worst split R-hat the",
        "reconstruction reports, of the facet count, ceiling and log posterior), and the",
        "coverage of the nearest range's 95 % posterior interval by the effective sample",
        "size of that wedge's trace:",
        "",
        "| arm | data | median max R-hat | 95 % coverage, ESS < 10 | ESS 10-100 | ESS >= 100 |",
        "|:---|:---|---:|---:|---:|---:|",
    ]
    for arm, control in summaries:
        rooms = [r for (a, c, _), r in sorted(records.items()) if (a, c) == (arm, control)]
        rooms = rooms[:num_rooms]
        rhat = float(np.nanmedian([r.max_rhat for r in rooms]))
        ess = np.concatenate([r.nearest_ess for r in rooms])
        hit = np.concatenate([r.nearest_covered[:, 1] for r in rooms])
        cells = []
        for lo, hi in ((0, 10), (10, 100), (100, np.inf)):
            sel = (np.nan_to_num(ess, nan=1.0) >= lo) & (np.nan_to_num(ess, nan=1.0) < hi)
            cells.append(f"{100 * hit[sel].mean():.0f} % (n = {sel.sum()})" if sel.any() else "-")
        lines.append(f"| {arm} | {control} | {rhat:.2f} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "### Verdict against the target (nominal +- 5 points)",
        "",
    ]
    for (arm, control), sm in summaries.items():
        checks = []
        for name, cov in (
            ("ceiling posterior", sm.ceiling_coverage),
            ("ceiling reported", sm.ceiling_reported_coverage),
            ("nearest posterior", sm.nearest_coverage),
            ("nearest reported", sm.nearest_reported_coverage),
        ):
            for c, lv in zip(cov, LEVELS, strict=True):
                ok = abs(c.fraction - lv) <= 0.05
                checks.append(
                    f"{name} {100 * lv:.0f} %: {100 * c.fraction:.0f} % "
                    + ("(within)" if ok else "(**outside**)")
                )
        unif = [
            ("ceiling ranks", sm.ceiling_uniformity),
            ("nearest ranks", sm.nearest_uniformity),
        ]
        verdict = ", ".join(
            f"{n} {'uniform' if min(t.chi2_p_value, t.ks_p_value) >= 0.01 else '**not uniform**'}"
            " (min p " + _p(min(t.chi2_p_value, t.ks_p_value)) + ")"
            for n, t in unif
        )
        lines.append(f"* **{arm}, {control}**: " + "; ".join(checks) + f". {verdict}.")
    lines += ["", "### Reading the results", ""] + READING + ["", "## Rank histograms", ""]
    for arm, control in summaries:
        tag = f"sbc_{arm}_{'control' if control != 'as measured' else 'measured'}.png"
        lines += [f"**{arm}, {control}**", "", f"![ranks {arm} {control}](figures/{tag})", ""]
    lines += [
        "Grey: histogram of the fractional ranks; blue line and band: the expected count",
        "per bin under uniformity and its pointwise 95 % band. A U shape means the",
        "posterior is too narrow (or the chains stuck), a hump too wide, a slope biased.",
        "",
        "## The room generator (`erti.calibration.RoomPrior`)",
        "",
        "Three floor-to-ceiling walls: the left wall at `x = -U(1, 2.5)` m, a back wall",
        "from the left wall's end at `y = U(1.5, 4)` m to the right wall's at an",
        "independent `y = U(1.5, 4)` m (so slanted), the right wall at `x = U(1, 3)` m;",
        "ceiling height Gamma(4, 1 m) truncated to [2, 6] m; every albedo U(0.6, 1).",
        "Uniformly 0-2 objects, each a cylinder (radius U(0.1, 0.3) m) or a panel (width",
        "U(0.4, 1) m, facing the edge, tilted by U(-0.4, 0.4) rad), centred at distance",
        "U(0.7, 2.5) m and azimuth U(0.2 pi, 0.95 pi), height U(0.3, 1.8) m (at most 0.9 x",
        "the ceiling), at least 0.5 m from the walls and from each other (redrawn up to 50",
        "times, else dropped). Acquisition: erti's calibrated 2020-like defaults (45",
        "spots, 30 s dwell, 16 ps bins, 100 ps IRF).",
        "",
        "## Tests of the machinery (`tests/test_calibration.py`)",
        "",
        "* exact draws from a conjugate normal posterior give uniform ranks (chi-square and",
        "  KS p > 1e-3 over 1000 simulations); a posterior half or twice as wide, or",
        "  shifted by half its std, fails (p < 1e-6); the coverage of exact and too-narrow",
        "  intervals matches the analytic normal value;",
        "* the ESS of AR(1) chains matches `N (1 - rho)/(1 + rho)` within 10 %; unthinned",
        "  draws of a slowly mixing exact chain (rho = 0.999) give non-uniform ranks, the",
        "  thinned ones uniform ranks (Talts et al.'s section 5.1 effect and its cure);",
        "* the room generator keeps its clearances and its truncated Gamma ceiling (KS);",
        "  the facet form crosses each bisector where erti.evaluate's ray casting finds the",
        "  true surfaces; the HDF5 adapter's nearest ranges on a hand-written file;",
        "* slow: the whole pipeline on 24 small rooms (12 wedges, 1000 moves per wedge",
        "  per level), honest and with counts x 16; the control's 95 % coverage must fall",
        "  below 75 % and clearly below the honest one (Fisher p < 1e-3). About 40 s warm",
        "  on 2 cores, plus numba compilation when cold.",
        "",
    ]
    path = REPO / "docs" / "calibration.md"
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", choices=sorted(PRESETS), default="default")
    ap.add_argument("--records", type=Path, default=Path("sbc_records.jsonl"))
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument(
        "--runs",
        help='only these "arm:control" runs, comma-separated (e.g. "model:as measured")',
    )
    ap.add_argument("--set", action="append", default=[], help="KEY=VALUE setting override")
    ap.add_argument(
        "--summary-only",
        action="store_true",
        help="print the coverage and rank tests; do not write docs/ (for experiments)",
    )
    ap.add_argument(
        "--code-revision",
        help="revision that produced the records, for the page (default: git HEAD)",
    )
    args = ap.parse_args(argv)
    settings = PRESETS[args.preset].replace(**parse_set(args.set))
    records = load_records(args.records)
    if not args.report_only:
        # the three runs SBC needs first, room by room; the simulator's control last
        passes = [
            [("model", "as measured"), ("model", "counts x4"), ("simulator", "as measured")],
            [("simulator", "counts x4")],
        ]
        if args.runs:
            wanted = {tuple(r.split(":", 1)) for r in args.runs.split(",")}
            known = {(a, c) for a in ARMS for c in CONTROLS}
            if wanted - known:
                bad = sorted(wanted - known)[0]
                raise SystemExit(
                    f"error: --runs {':'.join(bad)!r}: expected ARM:CONTROL with ARM in "
                    f"{', '.join(ARMS)} and CONTROL in {', '.join(CONTROLS)}"
                )
            passes = [[r for r in runs if r in wanted] for runs in passes]
        with args.records.open("a", encoding="utf-8") as out:
            for runs in passes:
                for room in range(args.rooms):
                    for arm, control in runs:
                        key = (arm, control, room)
                        if key in records:
                            continue
                        t = time.perf_counter()
                        rc = run_one(room, arm, control, args.seed, settings)
                        records[key] = rc
                        entry = {"arm": arm, "control": control, "room": room}
                        entry["calibration"] = _to_json(rc)
                        out.write(json.dumps(entry) + "\n")
                        out.flush()
                        print(
                            f"room {room:3d} {arm:9s} {control:11s} "
                            f"ceiling rank {rc.ceiling_rank:.2f} "
                            f"cover68 {rc.nearest_covered[:, 0].mean():.2f} "
                            f"({time.perf_counter() - t:.1f} s)",
                            flush=True,
                        )
    elapsed = sum(r.runtime_s for (a, c, i), r in records.items() if i < args.rooms and a in ARMS)
    summaries = {}
    for arm in ARMS:
        for control in CONTROLS:
            rooms = [
                records[(arm, control, i)]
                for i in range(args.rooms)
                if (arm, control, i) in records
            ]
            if len(rooms) < 2:
                continue
            summaries[(arm, control)] = summarise(rooms, rng=args.seed)
            if args.summary_only:
                sm = summaries[(arm, control)]
                print(
                    f"{arm}, {control} ({sm.num_rooms} rooms): ceiling posterior "
                    + " / ".join(_cov(c) for c in sm.ceiling_coverage)
                    + ", reported "
                    + " / ".join(_cov(c) for c in sm.ceiling_reported_coverage)
                    + f", ranks KS p {_p(sm.ceiling_uniformity.ks_p_value)}; nearest posterior "
                    + " / ".join(_cov(c) for c in sm.nearest_coverage)
                    + ", reported "
                    + " / ".join(_cov(c) for c in sm.nearest_reported_coverage)
                )
                continue
            tag = "control" if control != "as measured" else "measured"
            rank_figure(
                rooms,
                f"{arm} arm, {control} ({len(rooms)} rooms)",
                REPO / "docs" / "figures" / f"sbc_{arm}_{tag}.png",
                args.seed,
            )
    if args.summary_only:
        return
    write_doc(summaries, records, args.preset, args.rooms, elapsed, args.seed, args.code_revision)
    print(f"wrote {REPO / 'docs' / 'calibration.md'}")


if __name__ == "__main__":
    main()
