"""Can the data fix their own time origin? chi^2 of reconstructions with the origin shifted.

The 2020 files give bin 0 at time 0 (``first_bin_s = 0``): range ``R = c t / 2`` from the
edge's base. If the true origin were off by ``dt`` every surface would sit ``c dt / 2``
too far or too near. A time-origin parameter is worth having only if the data determine
it. This study shifts the origin by each ``--offsets-ps`` (``first_bin_s = dt``, every
histogram moved as a whole), reconstructs at the default settings and prints the fit's
chi^2/dof (docs/model.md, "Goodness of fit") per file and seed, with the ceiling height.
A shift the data cannot see leaves chi^2 flat within the seed-to-seed scatter: the facets
and the ceiling move with the origin (``R^2 = rho^2 + z^2`` changes the shape of a return
only to second order in the shift).

    .venv/bin/python studies/time_origin.py [FILES] [--offsets-ps -300,-150,0,150,300]
        [--seeds 0,1] [--survey]

With ``--survey`` it also prints the staircase's range errors against its survey, wedge by
wedge with their azimuths: the pattern a displaced detection point would leave.

(about 3 minutes for the six 30 s files at the default offsets and seeds, 2 cores.)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from _cli import run_study, seed_list  # studies/_cli.py

from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
SCENES = ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")


def _survey_pairs(result) -> list[tuple[int, float, float]]:
    """``(wedge, nearest surveyed surface (m), nearest facet (m))`` for the staircase's
    surveyed wedges with a facet (the wedges and truth of docs/results.md; drawn foam
    partitions left out)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from real_data import _nearest_m, _surveyed_nearest, staircase_truth  # studies/real_data.py

    truth = staircase_truth(DATA)
    near, got = _surveyed_nearest(truth, result), _nearest_m(result)
    return [(k, v, got[k]) for k, v in sorted(near.items()) if k in got]


def survey_error_m(result) -> float:
    """Median over the staircase's surveyed wedges of (nearest facet - nearest surveyed
    surface), m."""
    return float(np.median([got - near for _, near, got in _survey_pairs(result)]))


def survey_errors_by_azimuth(result) -> list[tuple[int, float, float]]:
    """``(wedge, bisector azimuth (deg), nearest facet - nearest surveyed surface (m))``
    for the staircase's surveyed wedges whose nearest facet is that surface (within 15 cm).

    A detection point displaced by ``p`` from the edge's base would shorten every hidden
    path by ``p . x_hat`` and so offset a wedge's ranges by ``-p . b_k / 2`` (``b_k`` its
    bisector's unit vector): a cosine in azimuth, the same on every surface. The errors by
    azimuth show whether the survey asks for one.
    """
    az = {w.index: 0.5 * (w.theta_min_rad + w.theta_max_rad) for w in result.wedges}
    return [
        (k, float(np.degrees(az[k])), got - near)
        for k, near, got in _survey_pairs(result)
        if abs(got - near) <= 0.15
    ]


def _print_by_azimuth(label: str, rows) -> None:
    """The errors by wedge, and their least-squares fit ``c0 + a cos(az) + b sin(az)``
    (a detection point at ``p = (-2a, -2b)`` with a constant range offset ``c0``), with
    standard errors from the residuals."""
    cells = " ".join(f"w{k}:{a:.0f}deg:{100 * e:+.1f}" for k, a, e in rows)
    print(f"{label} survey error by wedge (azimuth, cm): {cells}")
    az = np.radians([a for _, a, _ in rows])
    err = np.array([e for _, _, e in rows])
    A = np.column_stack([np.ones_like(az), np.cos(az), np.sin(az)])
    coef, *_ = np.linalg.lstsq(A, err, rcond=None)
    resid = err - A @ coef
    se = np.sqrt(resid @ resid / (len(err) - 3) * np.diag(np.linalg.inv(A.T @ A)))
    print(
        f"{label} fit c0 + a cos + b sin (cm): c0 {100 * coef[0]:+.1f} +- {100 * se[0]:.1f}, "
        f"a {100 * coef[1]:+.1f} +- {100 * se[1]:.1f}, b {100 * coef[2]:+.1f} +- "
        f"{100 * se[2]:.1f}; rms residual {100 * np.sqrt(np.mean(resid**2)):.1f} cm "
        f"(error sd {100 * err.std():.1f} cm)"
    )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="file stems (default: the six 30 s files)")
    ap.add_argument("--offsets-ps", default="-300,-150,0,150,300")
    ap.add_argument("--seeds", type=seed_list, default=[0, 1])
    ap.add_argument(
        "--survey",
        action="store_true",
        help="also the staircase's median signed range error against its survey, "
        "erti (each offset) and the authors' reconstruction",
    )
    args = ap.parse_args(argv)
    stems = args.files or [f"{s}_30s" for s in SCENES]
    try:
        offsets = [float(x) for x in args.offsets_ps.split(",")]
    except ValueError:
        offsets = []
    if not offsets or not all(np.isfinite(offsets)) or max(map(abs, offsets)) > 1e6:
        ap.error(
            "--offsets-ps: expected comma-separated offsets within +-1e6 ps, "
            f"got {args.offsets_ps!r}"
        )
    seeds = args.seeds
    table = {}
    for stem in stems:
        meas = read_measurement(DATA / f"{stem}.mat")
        for dt in offsets:
            shifted = meas.replace(first_bin_s=float(meas.first_bin_s or 0.0) + dt * 1e-12)
            chi, ceil, err = [], [], []
            for seed in seeds:
                res = reconstruct(shifted, preset_settings("default"), seed=seed)
                chi.append(res.diagnostics["fit"]["chi2_per_dof"])
                ceil.append(res.ceiling.height_m)
                if args.survey and stem.startswith("staircase"):
                    err.append(survey_error_m(res))
                    _print_by_azimuth(
                        f"{stem} origin {dt:+.0f} ps seed {seed}", survey_errors_by_azimuth(res)
                    )
            table[stem, dt] = (chi, ceil)
            print(
                f"{stem:20s} origin {dt:+6.0f} ps: chi2/dof "
                + " ".join(f"{c:.4f}" for c in chi)
                + f"  ceiling {' '.join(f'{c:.3f}' for c in ceil)} m"
                + (f"  survey error {' '.join(f'{100 * e:+.1f}' for e in err)} cm" if err else ""),
                flush=True,
            )
    print()
    print("| file | " + " | ".join(f"{dt:+.0f} ps" for dt in offsets) + " |")
    print("|---|" + "---|" * len(offsets))
    for stem in stems:
        cells = []
        for dt in offsets:
            chi, ceil = table[stem, dt]
            cells.append(f"{np.mean(chi):.4f} ({np.min(chi):.4f}-{np.max(chi):.4f})")
        print(f"| {stem} | " + " | ".join(cells) + " |")
    if args.survey:
        from erti.io.reference2020 import read_reference_reconstruction

        ref = read_reference_reconstruction(DATA / "reference_out_staircase_30s.mat")
        print(f"the authors' staircase_30s: survey error {100 * survey_error_m(ref):+.1f} cm")
        _print_by_azimuth("the authors' staircase_30s", survey_errors_by_azimuth(ref))
    print()
    print("ceiling height (m), mean over seeds:")
    for stem in stems:
        print(
            f"| {stem} | "
            + " | ".join(f"{np.mean(table[stem, dt][1]):.3f}" for dt in offsets)
            + " |"
        )


if __name__ == "__main__":
    run_study(main)
