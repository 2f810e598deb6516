"""Where does the hidden ceiling's light start, and where does erti put the ceiling?

The rooms of the 2020 files share one building, so the visible room's ceiling is at
the hidden ceiling's height: every spot's histogram has a steep *visible* step at the
range where the hidden ceiling's light starts (3.80-3.87 m). The visible scene's light
reaches later spots a little later (docs/model.md, N.3, "visible shift"), so the
differences ``y_k = m_{k+1} - m_k`` hold, at that very range, the derivative-shaped
residue ``-(delta_{k+1} - delta_k) v'(t)`` of that step on top of the onset of the
wedge's own ceiling light. This study separates the two on the summed difference
``m_last - m_0`` (all wedges) at the files' own 16 ps bins:

    m_last - m_0 ~ a + b (R - 3.9) + Phi((R - R_c) / s) (A + c (R - R_c)) - delta v'(R)

over ``--window`` (3.70-4.05 m): an error-function step at the ceiling's onset ``R_c``
(width ``s``: the response and any spread of the onset), a linear background and slope
after the onset, and the visible step's residue with a free total delay ``delta``
(``v`` = the first spot's histogram smoothed by the 100 ps response). Weighted least
squares with the Poisson variance ``m_last + m_0``. The same fit with ``delta = 0`` shows
how far the residue moves an onset read off the data without it. ``--seeds`` also
reconstructs each file at the default settings (``--set KEY=VALUE`` changes one) with
the visible-shift term off (the default) and on, and prints the ceiling, chi^2/dof, the
faint facets and (staircase) the nearest-surface score against the survey (the measures
of docs/results.md).

    .venv/bin/python studies/ceiling_onset.py [FILES] [--seeds 0,1,2,3] [--window 3.7,4.05]

(the fits take seconds; each reconstruction ~4 s, two per file and seed.)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from _cli import parse_set, run_study, seed_list  # studies/_cli.py
from real_data import _faint, _truth_scores, staircase_truth  # studies/real_data.py
from scipy.optimize import least_squares
from scipy.special import erf

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.inference.levels import ChainJob, build_posterior, prepare_levels, run_chains
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement
from erti.irf import gaussian_irf

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
FILES = (
    *(f"{s}_30s" for s in ("empty_room", "big_empty_room", "board", "mannequin", "mannequins")),
    *(f"staircase_{d}s" for d in (10, 20, 30, 60)),
)
_HALF_C = 0.5 * SPEED_OF_LIGHT_M_PER_S


def onset_fit(
    meas, window_m: tuple[float, float], *, visible: bool = True, single_bounce: bool = False
) -> dict:
    """The joint fit of the module docstring on one measurement (plain data).

    ``visible=False``: without the visible step's residue (``delta = 0``).
    ``single_bounce=True``: after the onset the single-bounce ceiling's own shape,
    ``A (R_c / R)^7`` (docs/model.md, M7), instead of the free level and slope.
    """
    counts = np.asarray(meas.counts, dtype=float)
    bw = float(meas.bin_width_s)
    r = float(meas.first_bin_s or 0.0) * _HALF_C + (np.arange(counts.shape[1]) + 0.5) * bw * _HALF_C
    v = np.convolve(counts[0], gaussian_irf(1e-10, bw), mode="same")
    dv = np.gradient(v) / (bw * 1e12)  # counts per ps of delay
    sel = (r >= window_m[0]) & (r <= window_m[1])
    y = (counts[-1] - counts[0])[sel]
    sd = np.sqrt(np.maximum(counts[-1] + counts[0], 1.0))[sel]
    rr, dvs = r[sel], dv[sel]
    inner = (r > window_m[0]) & (r < window_m[1])
    visible_step_m = float(r[inner][np.argmax(dv[inner])])

    def model(p):
        a, b, amp, mu, slope, delay, width = p
        step = 0.5 * (1.0 + erf((rr - mu) / (np.sqrt(2.0) * abs(width))))
        residue = (delay if visible else 0.0) * dvs
        after = amp * (mu / rr) ** 7 if single_bounce else amp + slope * (rr - mu)
        return a + b * (rr - 3.9) + step * after - residue

    def resid(p):
        return (y - model(p)) / sd

    best = None
    for mu0 in np.arange(window_m[0] + 0.1, window_m[1] - 0.1, 0.02):
        p0 = [float(np.mean(y[:20])), 0.0, float(np.ptp(y)), mu0, 0.0, 50.0, 0.01]
        fit = least_squares(resid, p0)
        if best is None or fit.cost < best.cost:
            best = fit
    dof = sel.sum() - 7 + (0 if visible else 1) + (1 if single_bounce else 0)
    chi2 = 2.0 * best.cost
    cov = np.linalg.pinv(best.jac.T @ best.jac) * chi2 / dof
    return {
        "onset_m": float(best.x[3]),
        "onset_se_m": float(np.sqrt(cov[3, 3])),
        "width_m": float(abs(best.x[6])),
        "delay_ps": float(best.x[5]) if visible else 0.0,
        "chi2_per_dof": chi2 / dof,
        "visible_step_m": visible_step_m,
    }


def visible_delay_ps(meas, after_bins: int, half_bins: int = 40) -> float:
    """The last spot's visible delay against the first (ps), measured as erti's setup
    does (docs/model.md, N.3: ``m_s ~ a v + b v' + c`` about the steepest visible
    feature), over ``half_bins`` before it and ``after_bins`` after it (16 ps bins)."""
    counts = np.asarray(meas.counts, dtype=float)
    bw = float(meas.bin_width_s)
    irf = gaussian_irf(1e-10, bw)
    v = np.convolve(counts[0], irf, mode="same")
    dv = np.gradient(v) / bw
    i0 = half_bins + int(np.argmax(np.abs(dv[half_bins:-half_bins])))
    win = slice(i0 - half_bins, i0 + after_bins + 1)
    design = np.stack([v[win], dv[win], np.ones(win.stop - win.start)], axis=1)
    coef = np.linalg.lstsq(design, np.convolve(counts[-1], irf, mode="same")[win], rcond=None)[0]
    return float(-coef[1] / coef[0] * 1e12)


def ceiling_profile(
    meas, seed: int, offsets_m, changes: dict | None = None
) -> tuple[float, list[tuple[float, float, float]]]:
    """The fine level's log-likelihood against the ceiling height with the MAP facets held.

    Returns the MAP ceiling height and ``(height, change of the log-likelihood, the
    largest single wedge's share)`` per offset, the ceiling albedo re-fitted (a scan of
    its log) at each height.
    """
    s = ReconstructionSettings(**(changes or {}))
    prep = prepare_levels(meas, s)
    outs = run_chains(ChainJob(s, prep.levels), seed, num_chains=2)
    post = build_posterior(prep.levels[-1][0], s)
    state = max((o.levels[-1].map_state for o in outs), key=post.log_posterior)
    h0, a0 = state.ceiling_height_m, state.ceiling_albedo

    def per_wedge(h, a):
        return np.array(
            [post.wedge_loglik(k, state.wedge_rows(k), h, a) for k in range(post.data.y.shape[0])]
        )

    base = per_wedge(h0, a0)
    out = []
    for dz in offsets_m:
        best = max(
            (per_wedge(h0 + dz, a0 * np.exp(la)) for la in np.linspace(-0.2, 0.2, 21)),
            key=np.sum,
        )
        change = best - base
        out.append((h0 + dz, float(change.sum()), float(change.min())))
    return h0, out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="file stems (default: the nine of docs/model.md)")
    ap.add_argument("--seeds", type=seed_list, default=None, help="also reconstruct, e.g. 0,1")
    ap.add_argument("--window", default="3.70,4.05", help="fit window in m of range: LO,HI")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="for every run")
    ap.add_argument(
        "--profile",
        action="store_true",
        help="also the log-likelihood against the ceiling height, MAP facets held (seed 0)",
    )
    args = ap.parse_args(argv)
    changes = parse_set(args.set)
    try:
        window = tuple(float(x) for x in args.window.split(","))
    except ValueError:
        window = ()
    if len(window) != 2 or not (np.all(np.isfinite(window)) and 0 < window[0] < window[1] - 0.2):
        ap.error(f"--window: expected LO,HI in m with HI - LO > 0.2, got {args.window!r}")
    truth = None
    if args.seeds:
        truth = staircase_truth(DATA)
    print(
        "| file | visible step (m) | onset, joint fit (m) | width (cm) | visible delay (ps) | "
        "chi2/dof | onset without the visible term (m) | onset, single-bounce shape after it (m) "
        "| erti's delay estimate (ps), window cut 3 bins after the feature |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for stem in args.files or FILES:
        meas = read_measurement(DATA / f"{stem}.mat")
        f = onset_fit(meas, window)
        g = onset_fit(meas, window, visible=False)
        h = onset_fit(meas, window, single_bounce=True)
        print(
            f"| {stem} | {f['visible_step_m']:.3f} | {f['onset_m']:.3f} +- "
            f"{f['onset_se_m']:.3f} | {100 * f['width_m']:.1f} | {f['delay_ps']:.0f} | "
            f"{f['chi2_per_dof']:.2f} | {g['onset_m']:.3f} (chi2/dof {g['chi2_per_dof']:.2f}) | "
            f"{h['onset_m']:.3f} (chi2/dof {h['chi2_per_dof']:.2f}) | "
            f"{visible_delay_ps(meas, 40):.0f}, {visible_delay_ps(meas, 3):.0f} |",
            flush=True,
        )
        if args.profile:
            h0, prof = ceiling_profile(meas, 0, np.arange(-0.06, 0.025, 0.01), changes)
            cells = ", ".join(f"{h:.3f} m {d:+.1f} (wedge {w:+.1f})" for h, d, w in prof)
            print(f"    {stem}: MAP ceiling {h0:.3f} m; log-likelihood change: {cells}")
        rows.append((stem, meas, f))
    if not args.seeds:
        return
    print()
    print(
        "| file | onset (m) | ceiling, shift off (m) | ceiling, shift on (m) | chi2/dof off | "
        "chi2/dof on | faint off | faint on | survey off | survey on |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for stem, meas, f in rows:
        out = {}
        for shift in (False, True):
            runs = [
                reconstruct(
                    meas, ReconstructionSettings(**{**changes, "visible_shift": shift}), seed=seed
                )
                for seed in args.seeds
            ]
            survey = "-"
            if stem.startswith("staircase"):
                scores = [_truth_scores(res, truth) for res in runs]
                survey = " ".join(f"{t['near_ok']}/{t['near_total']}" for t in scores)
            out[shift] = (
                np.mean([res.ceiling.height_m for res in runs]),
                np.mean([res.diagnostics["fit"]["chi2_per_dof"] for res in runs]),
                " ".join(str(len(_faint(res))) for res in runs),
                survey,
            )
        off, on = out[False], out[True]
        print(
            f"| {stem} | {f['onset_m']:.3f} | {off[0]:.3f} | {on[0]:.3f} | {off[1]:.4f} | "
            f"{on[1]:.4f} | {off[2]} | {on[2]} | {off[3]} | {on[3]} |",
            flush=True,
        )


if __name__ == "__main__":
    run_study(main)
