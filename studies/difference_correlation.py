"""Why the ceiling's posterior is about twice too wide: successive differences share a histogram.

erti's likelihood (docs/inference.md, section 3) treats the wedge differences
``y_k = c_{k+1} - c_k`` as independent with variances ``v_k + v_{k+1}`` (``v_j`` the
Poisson variance of histogram ``j``). They are not: ``y_k`` and ``y_{k+1}`` share
``c_{k+1}`` with opposite signs, so per time bin

    Cov(y)_kk = v_k + v_{k+1},   Cov(y)_{k,k+1} = -v_{k+1},   0 otherwise.        (D.1)

For a quantity that moves *one* wedge's light the approximation is harmless: with every
wedge free, the marginal variance of a wedge's amplitude is ``v_k + v_{k+1}`` under both
(the posterior covariance of the amplitudes *is* (D.1)). For a quantity that moves every
wedge's light alike, such as the ceiling height ``z_c``, the sum telescopes
(``sum_k y_k = c_L - c_0``) and the approximate likelihood understates its information.
With ``a_k(t) = d(gain * u_k(t)) / dz_c`` and ``W = diag(1 / (v_k + v_{k+1}))``:

    I_approx = sum_t a^T W a                        (the posterior's precision)      (D.2)
    J        = sum_t a^T W Cov W a                  (the score's true variance)
    error sd of the estimate / posterior sd = sqrt(J / I_approx)                     (D.3)

(the sandwich of a misspecified likelihood; facets held at the truth). The exact
precision is ``sum_t a^T Cov^-1 a``, computed here as the cumulative form: with
``A_j = sum_{k<j} a_k`` (``j = 0..L``) and the unknown baseline ``c_0`` profiled out,
``sum_j A_j^2 / v_j - (sum_j A_j / v_j)^2 / sum_j 1 / v_j``.

The script checks (D.1)-(D.3) against dense matrices on a small random case, then
evaluates (D.3) on the rooms of ``studies/sbc.py`` (model arm: the inference's own model,
Poisson noise) and, given SBC records (``--records``), compares it with the observed
spread of the ceiling's ranks, ``sd(Phi^-1(rank))``, which is the same ratio for a
Gaussian posterior. ::

    .venv/bin/python studies/difference_correlation.py [--rooms 12] [--records FILE]

(about 20 s.)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy import stats

from erti.calibration import random_room, room_seeds
from erti.calibration.rooms import facetize, wedge_edges_rad
from erti.forward import wedge_transient
from erti.irf import gaussian_irf
from erti.simulate import Acquisition, resolve_first_bin_s


def ratios(a: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(D.3) and the ratio of the approximate to the exact posterior sd.

    a : (L, T) derivative of each wedge's mean difference; v : (L + 1, T) histogram
    variances.
    """
    w = 1.0 / (v[:-1] + v[1:])
    info = float(np.sum(a**2 * w))
    b = w * a
    j = float(np.sum(b**2 * (v[:-1] + v[1:])) - 2.0 * np.sum(b[:-1] * b[1:] * v[1:-1]))
    cum = np.vstack([np.zeros((1, a.shape[1])), np.cumsum(a, axis=0)])
    iv = 1.0 / v
    exact = float(np.sum(cum**2 * iv) - np.sum(np.sum(cum * iv, axis=0) ** 2 / iv.sum(axis=0)))
    return float(np.sqrt(j / info)), float(np.sqrt(exact / info))


def self_check(rng: np.random.Generator) -> None:
    """(D.1)-(D.3) and the cumulative form against dense matrices, one time bin."""
    L = 7
    v = rng.uniform(50.0, 200.0, L + 1)
    a = rng.uniform(0.5, 2.0, L)
    D = np.diff(np.eye(L + 1), axis=0)  # y = D c
    cov = D @ np.diag(v) @ D.T  # (D.1)
    W = np.diag(1.0 / np.diag(cov))
    info, j = a @ W @ a, a @ W @ cov @ W @ a
    exact = a @ np.linalg.solve(cov, a)
    r, q = ratios(a[:, None], v[:, None])
    assert np.isclose(r, np.sqrt(j / info)) and np.isclose(q, np.sqrt(exact / info)), (r, q)
    print("self-check: (D.3) and the cumulative exact precision match dense matrices")


def room_ratio(room: int, acq: Acquisition) -> tuple[float, float, float]:
    """(ceiling height, D.3, approx/exact sd) of room ``room`` of studies/sbc.py --seed 0."""
    scene = random_room(room_seeds(0, room).room)
    edges = wedge_edges_rad(acq.num_spots, acq.spot_span_rad)
    facets = facetize(scene, edges)
    t0 = resolve_first_bin_s(scene, acq)
    irf = gaussian_irf(acq.irf_fwhm_s, acq.bin_width_s)
    z, albedo = scene.ceiling.height_m, scene.ceiling.albedo

    def transients(zc: float) -> np.ndarray:
        return np.array(
            [
                wedge_transient(
                    f, (zc, albedo), 0.5 * (hi - lo), t0, acq.bin_width_s, acq.num_bins, irf
                )
                for f, (lo, hi) in zip(facets, edges, strict=True)
            ]
        )

    dz = 1e-4
    a = acq.dwell_s * acq.gain * (transients(z + dz) - transients(z - dz)) / (2 * dz)
    hidden = np.vstack([np.zeros((1, acq.num_bins)), np.cumsum(transients(z), axis=0)])
    flat = acq.visible_counts_per_bin_per_s + acq.background_counts_per_bin_per_s
    v = acq.dwell_s * (acq.gain * hidden + flat)  # eq. (C.1) of erti.calibration.rooms
    r, q = ratios(a, v)
    return z, r, q


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", type=int, default=12)
    ap.add_argument("--records", type=Path, help="SBC records (studies/sbc.py --records)")
    args = ap.parse_args(argv)
    self_check(np.random.default_rng(0))
    acq = Acquisition()
    out = []
    for room in range(args.rooms):
        z, r, q = room_ratio(room, acq)
        out.append(r)
        print(
            f"room {room:2d}  ceiling {z:.2f} m  error sd / posterior sd (D.3) {r:.2f}  "
            f"posterior sd, independent / exact differences {q:.1f}"
        )
    print(f"median (D.3) over {args.rooms} rooms, facets fixed: {np.median(out):.2f}")
    if args.records:
        recs = [json.loads(line) for line in args.records.read_text().splitlines() if line]
        for arm, control in sorted({(r["arm"], r["control"]) for r in recs}):
            u = [
                r["calibration"]["ceiling_rank"]
                for r in recs
                if (r["arm"], r["control"]) == (arm, control)
            ]
            zs = stats.norm.ppf(np.clip(u, 1e-3, 1 - 1e-3))
            print(
                f"SBC {arm}, {control}: sd(Phi^-1(ceiling rank)) = {np.std(zs):.2f} "
                f"({len(u)} rooms)"
            )


if __name__ == "__main__":
    main()
