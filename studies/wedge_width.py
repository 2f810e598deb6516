"""Which wedge width fits the 2020 data better: geometric, twice geometric, or pi/L?

For each file, rebin x4 (64 ps), difference adjacent spots, and fit every wedge by
weighted least squares (variance m_k + m_{k+1}) with a model of two facets + ceiling
(docs/model.md): per facet range, height and orientation free (non-linear), per element
a non-negative amplitude (albedo x common scale, linear, solved exactly by NNLS at each
step), ceiling height free. The fit is repeated with the model half-angle equal to the
geometric one (factor 1), twice it (factor 2) and pi/L (the 2020 reference code,
factor 2/0.95). Prints per-file totals of chi^2 and per-wedge comparisons.

Run: ``.venv/bin/python studies/wedge_width.py [--irf-fwhm-ps 0] [files...]``
(default files: staircase_30s, empty_room_30s, board_30s from ../shared/data/erti2020).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, nnls

from erti.constants import SPEED_OF_LIGHT_M_PER_S
from erti.forward import gaussian_irf, model_into, work_size
from erti.io.atomic import atomic_path
from erti.io.read import read_measurement
from erti.preprocess import difference, rebin_time

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "erti2020"
FILES = ["staircase_30s.mat", "empty_room_30s.mat", "board_30s.mat"]
RANGE_WINDOW_M = (0.4, 6.0)


def fit_wedge(y, var, half_angle, t0, dt, irf, window, rng, num_starts=4, seeds=()):
    """Best weighted least-squares fit of 2 facets + ceiling to one wedge's difference.

    Starts from ``num_starts`` data-driven guesses plus every parameter vector in
    ``seeds``. Returns (chi2, params) with params (u1, eta1, phi1, u2, eta2, phi2, z_c).
    """
    n = y.size
    sel = slice(*window)
    w = 1.0 / np.sqrt(var[sel])
    yw = y[sel] * w
    phi_max = 0.5 * math.pi - half_angle - 0.05
    facets = np.zeros((2, 4))
    out = np.zeros(n)
    work = np.zeros(work_size(n, 2))
    basis = np.zeros((window[1] - window[0], 3))

    def columns(p):
        u1, e1, f1, u2, e2, f2, zc = p
        facets[0] = (u1, e1, 1.0, f1)
        facets[1] = (u2, e2, 0.0, f2)
        model_into(out, facets, 2, zc, 0.0, half_angle, t0, dt, irf, work)
        basis[:, 0] = out[sel]
        facets[0, 2], facets[1, 2] = 0.0, 1.0
        model_into(out, facets, 2, zc, 0.0, half_angle, t0, dt, irf, work)
        basis[:, 1] = out[sel]
        facets[1, 2] = 0.0
        model_into(out, facets, 2, zc, 1.0, half_angle, t0, dt, irf, work)
        basis[:, 2] = out[sel]
        return basis * w[:, None]

    def residual(p):
        a = columns(p)
        scale = np.maximum(a.max(axis=0), 1e-300)
        amps, _ = nnls(a / scale, yw)
        return a @ (amps / scale) - yw

    lo = np.array([0.3, 0.05, -phi_max, 0.3, 0.05, -phi_max, 1.5])
    hi = np.array([7.0, 4.0, phi_max, 7.0, 4.0, phi_max, 5.0])
    # Starts: facet ranges at the strongest peaks of the smoothed whitened signal.
    r_m = 0.5 * SPEED_OF_LIGHT_M_PER_S * (t0 + dt * (np.arange(n) + 0.5))
    smooth = np.convolve(y / np.sqrt(var), np.ones(5) / 5, mode="same")
    order = np.argsort(smooth[sel])[::-1] + window[0]
    starts = []
    for s in range(num_starts):
        u1 = r_m[order[min(s, order.size - 1)]]
        u2 = u1 + rng.uniform(0.5, 2.5)
        starts.append(np.array([u1, rng.uniform(0.3, 2.0), 0.0, min(u2, 6.5), 2.0, 0.0, 2.5]))
    starts.extend(np.array(p, dtype=float) for p in seeds)
    best = (np.inf, None)
    for p0 in starts:
        p0 = np.clip(p0, lo + 1e-6, hi - 1e-6)
        res = least_squares(
            residual,
            p0,
            bounds=(lo, hi),
            x_scale=[0.3, 0.3, 0.2] * 2 + [0.3],
            diff_step=1e-4,
            max_nfev=300,
        )
        chi2 = float(np.sum(res.fun**2))
        if chi2 < best[0]:
            best = (chi2, res.x)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", default=FILES)
    ap.add_argument("--irf-fwhm-ps", type=float, default=0.0)
    ap.add_argument("--out", default="studies/wedge_width_results.json")
    ap.add_argument("--factors", type=float, nargs="*", help="extra width factors to scan")
    args = ap.parse_args()
    factors = {"geometric (x1)": 1.0, "twice (x2)": 2.0, "reference pi/L": 2.0 / 0.95}
    factors.update({f"x{f:g}": f for f in args.factors or []})
    results = {}
    rng = np.random.default_rng(0)
    for name in args.files:
        meas = rebin_time(read_measurement(DATA / name), 4)
        sig = difference(meas)
        dt = sig.bin_width_s
        irf = np.zeros(0) if args.irf_fwhm_ps <= 0 else gaussian_irf(args.irf_fwhm_ps * 1e-12, dt)
        r_edges = 0.5 * SPEED_OF_LIGHT_M_PER_S * sig.bin_edges_s()
        window = tuple(int(np.searchsorted(r_edges, r)) for r in RANGE_WINDOW_M)
        wedges = range(1 if name.startswith("mannequins") else 0, sig.num_wedges)
        fits = {label: {} for label in factors}
        # Pass 1: independent starts; pass 2: each width also starts from the other widths'
        # best solutions, so that optimiser luck does not decide the comparison.
        for rnd in range(2):
            for label, f in factors.items():
                for k in wedges:
                    g = 0.5 * (sig.wedge_edges_rad[k, 1] - sig.wedge_edges_rad[k, 0]) * f
                    seeds = [] if rnd == 0 else [fits[o][k][1] for o in factors if o != label]
                    fit = fit_wedge(
                        sig.y[k],
                        sig.variance[k],
                        g,
                        sig.first_bin_s,
                        dt,
                        irf,
                        window,
                        np.random.default_rng(rng.integers(2**32)),
                        num_starts=4 if rnd == 0 else 0,
                        seeds=seeds,
                    )
                    if k not in fits[label] or fit[0] < fits[label][k][0]:
                        fits[label][k] = fit
        per = {label: [fits[label][k][0] for k in wedges] for label in factors}
        for label in factors:
            print(
                f"{name} {label:>16}: total chi2 {sum(per[label]):12.1f} over "
                f"{len(per[label])} wedges x {window[1] - window[0]} bins",
                flush=True,
            )
        chi = np.array([per[k] for k in factors])
        best = np.argmin(chi, axis=0)
        wins = {k: int(np.sum(best == i)) for i, k in enumerate(factors)}
        d = chi[1] - chi[0]  # twice minus geometric
        print(
            f"{name}: wedges won {wins}; chi2(x2) - chi2(x1) per wedge: median "
            f"{np.median(d):.1f}, IQR [{np.percentile(d, 25):.1f}, {np.percentile(d, 75):.1f}]",
            flush=True,
        )
        results[name] = {
            "chi2": per,
            "wins": wins,
            "bins_per_wedge": window[1] - window[0],
            "params": {lab: [fits[lab][k][1].tolist() for k in wedges] for lab in factors},
        }
    with atomic_path(args.out) as tmp:
        tmp.write_text(json.dumps({"irf_fwhm_ps": args.irf_fwhm_ps, "results": results}, indent=1))


if __name__ == "__main__":
    main()
