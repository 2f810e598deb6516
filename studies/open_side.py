"""What the faint facets on the open side explain: a shadow, not light of their own.

The 2020 reconstructions sometimes put short, nearly black facets (albedo below 0.1 x the
median) 0.7-1.4 m from the edge in the first wedges (the open side, azimuth ~155-180 deg),
in rooms that are empty there. This study shows what they do to the model and what they
cost the map, on every seed given:

1. **Own light and shadow.** For each faint facet the change of its wedge's single-bounce
   model (counts per bin) when it is removed, as every reconstruction reports it
   (``diagnostics["light"]`` of each facet, :func:`erti.forward.facet_light` at the MAP):
   its own light (the largest increase it causes) and the shadow it casts on the wall
   behind (the largest decrease).
2. **The two chains.** The MAP log posterior of each chain, and whether the faint facets
   come from one chain only (existence probability ~0.5 = one of two chains).
3. **What it costs** on the staircase, whose left wall (the open side's wall,
   ``x = -1.609 m`` in ``truth/staircase.yaml``) is surveyed: the signed range error of
   the nearest facet in wedges 0-7 and the nearest-surface score (within 10 cm).
4. **Where the data disagree with a plain wall** (``--wall-fits``): per wedge, the best
   single Lambertian wall (free range and orientation, plus a constant) fitted to the
   first 1.3 m of the wedge's first return, with the relay spots' elevation factor
   ``(z/R)^2`` of the model (docs/model.md, Convention) against ``(z/R)^1``, a return
   brighter low down. A wedge prefers the second by more than 10 in chi^2 only where
   the first return is sharper and brighter just after its onset than a wall can make it.
5. A figure: the data and the fits of two seeds, with and without faint facets.

Writes docs/open-side.md (tables between markers) and docs/figures/open_side_*.png.

    .venv/bin/python studies/open_side.py [--seeds 0,1,2,3] [--wall-fits]

(about 2 minutes for the default files and seeds on 2 cores; ``--wall-fits`` adds ~4.)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _markers import write_between  # studies/_markers.py

from erti import preprocess
from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.io.atomic import atomic_path
from erti.io.read import read_measurement
from erti.irf import gaussian_irf
from erti.plotting.fit import model_transients, nuisance_part, wedge_signals_for

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
DOCS = REPO_ROOT / "docs"
FILES = ("staircase_30s", "big_empty_room_30s", "empty_room_30s", "board_30s")
FAINT_ALBEDO_RATIO = 0.1
#: The open side's wedges examined (wedge 0 at azimuth ~180 deg).
OPEN_SIDE = range(0, 8)
#: The surveyed left wall of truth/staircase.yaml: the plane x = LEFT_WALL_X_M.
LEFT_WALL_X_M = -1.609
#: A wedge "prefers" the brighter-low-down wall when its chi^2 is lower by this much.
PREFER_DCHI2 = 10.0


@dataclasses.dataclass
class Run:
    stem: str
    seed: int
    result: object
    faint: list  # (facet, own light, shadow) in counts
    chains_map: list
    y: np.ndarray
    r: np.ndarray
    model: np.ndarray  # facets + ceiling + nuisance terms, counts


def _analyse(stem: str, seed: int) -> Run:
    meas = read_measurement(DATA / f"{stem}.mat")
    res = reconstruct(meas, preset_settings("default"), seed=seed)
    sig = wedge_signals_for(res, meas)
    y, r = np.asarray(sig.y, float), np.asarray(sig.bin_centers_range_m())
    T, gain = y.shape[1], float(res.model["gain"])
    full = gain * model_transients(res, sig.first_bin_s, sig.bin_width_s, T, sig.irf)
    nuis = nuisance_part(res, meas, full)
    albedo = np.array([f.albedo for f in res.facets])
    median = float(np.median(albedo))
    faint = [
        (
            f,
            f.albedo / median,
            f.diagnostics["light"]["own_counts"],
            f.diagnostics["light"]["shadow_counts"],
        )
        for f in res.facets
        if f.albedo < FAINT_ALBEDO_RATIO * median
    ]
    return Run(
        stem,
        seed,
        res,
        faint,
        list(res.diagnostics["chains_map_log_posterior"]),
        y,
        r,
        full + (nuis if nuis is not None else 0.0),
    )


def _holders(faint) -> str:
    """Which chains hold the faint facets: ``chain 0``, ``chain 1``, ``both`` (or ``-``)."""
    held = set()
    for f, *_ in faint:
        per_chain = f.diagnostics.get("existence", {})
        held |= {name for name, p in per_chain.items() if p >= 0.5}
    if not held:
        return "-"
    return "both" if len(held) > 1 else sorted(held)[0].replace("_", " ")


def _left_wall_errors(res) -> dict[int, float]:
    """Wedge -> nearest facet's range minus the left wall's range in the wedge (m)."""
    out = {}
    for w in res.wedges:
        if w.index not in OPEN_SIDE:
            continue
        fs = [f for f in res.facets if f.wedge == w.index and f.height_m >= 0.1]
        if not fs:
            continue
        # nearest point of the plane x = LEFT_WALL_X_M within the wedge's azimuths
        theta = np.linspace(w.theta_min_rad, w.theta_max_rad, 64)
        c = -np.cos(theta)
        wall = float(np.min(-LEFT_WALL_X_M / c[c > 0])) if np.any(c > 0) else np.inf
        out[w.index] = min(f.distance_m for f in fs) - wall
    return out


def _wall_fits(stem: str, wedges) -> list[tuple[int, float, float, float]]:
    """(wedge, onset, chi2 with (z/R)^2, chi2 with (z/R)^1) of the best plain wall."""
    meas = preprocess.rebin_time(read_measurement(DATA / f"{stem}.mat"), 4)
    sig = preprocess.difference(meas)
    y, var = np.asarray(sig.y, float), np.asarray(sig.variance, float)
    r = np.asarray(sig.bin_centers_range_m())
    dr = r[1] - r[0]
    edges = np.concatenate([r - dr / 2, [r[-1] + dr / 2]])
    irf = gaussian_irf(1e-10, sig.bin_width_s)
    z = np.linspace(0.0, 3.87, 700)[1:]
    wedge_edges = meas.wedge_edges_rad

    def transient(k, u, psi, power):
        theta = np.linspace(*wedge_edges[k], 40)
        c = np.cos(theta - psi)
        if np.any(c <= 0.05):
            return None
        d = u * c.max()  # the plane's distance, so that its nearest point is at u
        rho = d / c
        R = np.hypot(rho[:, None], z[None, :])
        weight = (d / R) ** 2 * (z / R) ** power / R**4
        weight *= (rho * (theta[1] - theta[0]) / c)[:, None] * (z[1] - z[0])
        m, _ = np.histogram(R.ravel(), bins=edges, weights=weight.ravel())
        return np.convolve(m, irf, mode="same")

    def chi2(k, u, psi, power, win):
        m = transient(k, u, psi, power)
        if m is None or m[win].max() <= 0:
            return np.inf
        w = 1.0 / np.clip(var[k][win], 1.0, None)
        design = np.stack([m[win], np.ones(win.sum())], 1) * np.sqrt(w)[:, None]
        coef = np.linalg.lstsq(design, y[k][win] * np.sqrt(w), rcond=None)[0]
        if coef[0] <= 0:
            return np.inf
        return float(np.sum((y[k][win] * np.sqrt(w) - design @ coef) ** 2))

    out = []
    for k in wedges:
        smooth = np.convolve(y[k], np.ones(5) / 5, "same")
        pre = (r > 0.7) & (r < 0.95)
        level, sd = np.median(smooth[pre]), np.sqrt(np.median(var[k][pre]) / 5)
        onset = float(r[np.argmax((r > 0.95) & (smooth > level + 5 * sd))])
        win = (r > onset - 0.3) & (r < onset + 1.0) & (var[k] > 0)
        bisector = float(np.mean(wedge_edges[k]))
        best = []
        for power in (2.0, 1.0):
            b = (np.inf, onset, bisector)
            for psi in bisector + np.radians(np.arange(-60, 61, 6)):
                for u in np.arange(onset - 0.15, onset + 0.06, 0.01):
                    b = min(b, (chi2(k, u, psi, power, win), u, psi))
            _, u0, p0 = b
            for psi in p0 + np.radians(np.arange(-4, 5, 2)):
                for u in np.arange(u0 - 0.012, u0 + 0.013, 0.003):
                    b = min(b, (chi2(k, u, psi, power, win), u, psi))
            best.append(b[0])
        out.append((k, onset, best[0], best[1]))
        print(f"  wall fit {stem} w{k}: chi2 {best[0]:.0f} ((z/R)^2) vs {best[1]:.0f}", flush=True)
    return out


def _figure(with_faint: Run, without: Run, wedges) -> str:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 2.1 * len(wedges)), layout="constrained")
    axes = fig.subplots(len(wedges), 1, squeeze=False)[:, 0]
    index = [w.index for w in with_faint.result.wedges]
    for ax, w in zip(axes, wedges, strict=True):
        k = index.index(w)
        sel = (with_faint.r > 1.2) & (with_faint.r < 3.0)
        ax.plot(with_faint.r[sel], with_faint.y[k][sel], color="0.3", lw=0.5, label="data")
        for run, colour in ((without, "tab:red"), (with_faint, "tab:blue")):
            n = sum(1 for f, *_ in run.faint if f.wedge == w)
            ax.plot(
                run.r[sel],
                run.model[k][sel],
                color=colour,
                lw=1.1,
                label=f"seed {run.seed} ({n} faint facet{'s' if n != 1 else ''} here)",
            )
        ax.set_ylabel("counts / bin", fontsize=7)
        ax.set_title(f"{with_faint.stem}, wedge {w}", fontsize=8)
        ax.legend(fontsize=6, loc="upper right")
        ax.tick_params(labelsize=6)
    axes[-1].set_xlabel("one-way range (m)", fontsize=7)
    name = f"open_side_{with_faint.stem}.png"
    with atomic_path(DOCS / "figures" / name) as tmp:
        fig.savefig(tmp, format="png", dpi=80)
    return name


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2,3")
    ap.add_argument("--files", default=",".join(FILES))
    ap.add_argument("--wall-fits", action="store_true", help="also part 4 (a few minutes)")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    from real_data import _truth_scores, staircase_truth  # studies/real_data.py: results.md's

    truth = staircase_truth(DATA)

    runs = []
    for stem in args.files.split(","):
        for seed in seeds:
            run = _analyse(stem, seed)
            runs.append(run)
            print(f"{stem} seed {seed}: {len(run.faint)} faint", flush=True)

    lines = [
        "| file | seed | faint facets (wedges) | existence probability | albedo / median | "
        "own light (counts) | shadow on the wall behind (counts) | chains' MAP log posterior | "
        "held by (existence per chain >= 0.5) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        fs = run.faint
        cell = lambda vals, fmt: ", ".join(format(v, fmt) for v in vals) or "-"  # noqa: E731
        lines.append(
            f"| {run.stem} | {run.seed} | {len(fs)} ({cell([f.wedge for f, *_ in fs], 'd')}) | "
            f"{cell([f.existence_probability for f, *_ in fs], '.2f')} | "
            f"{cell([a for _, a, _, _ in fs], '.3f')} | {cell([o for *_, o, _ in fs], '.0f')} | "
            f"{cell([s for *_, s in fs], '.0f')} | "
            f"{' / '.join(f'{v:.1f}' for v in run.chains_map)} | {_holders(fs)} |"
        )
    lines += [
        "",
        "**Staircase: the surveyed left wall** (`truth/staircase.yaml`, the plane "
        f"x = {LEFT_WALL_X_M} m). Nearest facet's range minus the wall's, wedges 0-7 "
        "(cm; `*` = the wedge has a faint facet), and the nearest-surface score of "
        "docs/results.md:",
        "",
        "| seed | "
        + " | ".join(f"w{w}" for w in OPEN_SIDE)
        + " | within 10 cm (all surveyed wedges) |",
        "|---|" + "---|" * len(OPEN_SIDE) + "---|",
    ]
    for run in runs:
        if run.stem != "staircase_30s":
            continue
        err = _left_wall_errors(run.result)
        marked = {f.wedge for f, *_ in run.faint}
        cells = [
            (f"{100 * err[w]:+.0f}" + ("*" if w in marked else "")) if w in err else "-"
            for w in OPEN_SIDE
        ]
        t = _truth_scores(run.result, truth)
        lines.append(
            f"| {run.seed} | " + " | ".join(cells) + f" | {t['near_ok']}/{t['near_total']} |"
        )
    write_between(DOCS / "open-side.md", "open-side-runs", lines, "The open side")

    stair = [r for r in runs if r.stem == "staircase_30s"]
    open_faint = [r for r in stair if any(f.wedge in OPEN_SIDE for f, *_ in r.faint)]
    clean = [r for r in stair if not any(f.wedge in OPEN_SIDE for f, *_ in r.faint)]
    if open_faint and clean:
        name = _figure(open_faint[0], clean[0], (3, 5, 6))
        write_between(
            DOCS / "open-side.md",
            "open-side-figure",
            [f"![data and the fits of two seeds](figures/{name})"],
            "The open side",
        )
    if args.wall_fits:
        summary, rows = [], []
        for stem, wedges in (("empty_room_30s", range(0, 44)), ("staircase_30s", range(0, 8))):
            prefer: dict[str, list[str]] = {"(z/R)^1": [], "(z/R)^2": [], "-": [], "no fit": []}
            for k, onset, c2, c1 in _wall_fits(stem, wedges):
                if not (np.isfinite(c1) and np.isfinite(c2)):
                    pref = "no fit"
                elif c1 < c2 - PREFER_DCHI2:
                    pref = "(z/R)^1"
                elif c2 < c1 - PREFER_DCHI2:
                    pref = "(z/R)^2"
                else:
                    pref = "-"
                prefer[pref].append(f"{k} ({c2 - c1:+.0f})" if pref[0] == "(" else str(k))
                rows.append(f"| {stem} | {k} | {onset:.2f} | {c2:.0f} | {c1:.0f} | {pref} |")
            summary.append(
                f"* **{stem}**: brighter low down, `(z/R)^1`, preferred in wedges "
                f"{', '.join(prefer['(z/R)^1']) or 'none'}; the model's `(z/R)^2` in "
                f"{', '.join(prefer['(z/R)^2']) or 'none'}; no preference in "
                f"{len(prefer['-'])} (chi^2 of `(z/R)^2` minus `(z/R)^1` in brackets)"
                + (
                    f"; no valid fit of both in {', '.join(prefer['no fit'])}."
                    if prefer["no fit"]
                    else "."
                )
            )
        head = "| file | wedge | onset (m) | chi^2, (z/R)^2 | chi^2, (z/R)^1 | prefers |"
        lines = [
            *summary,
            "",
            "<details><summary>Every wedge</summary>",
            "",
            head,
            "|---|---|---|---|---|---|",
            *rows,
            "",
            "</details>",
        ]
        write_between(DOCS / "open-side.md", "open-side-wall-fits", lines, "The open side")


if __name__ == "__main__":
    main()
