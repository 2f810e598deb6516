"""Is the first returns' misfit one shape shared by the wedges, or each wedge's own?

The excess chi^2 of the 2020 fits gathers just behind each wedge's nearest facet
(docs/results.md, "Where the remaining excess lies"). A term of the forward model that
changes the shape of every return alike (the response's width or tail, a reflectance
law other than Lambert's, the wedge's angular weighting) would leave residuals with one
profile in range behind the nearest facet, of a size that follows each return's
strength. This study reconstructs each file at the default settings (``--seed``) and
aligns the normalised residuals ``z`` of the samples file on each wedge's nearest facet
(the reported posterior-mean facets), lags ``FIRST_RETURN_M`` = -0.1..+0.4 m, as a
matrix ``Z`` (wedges x lags). Printed per file:

* the file's excess ``sum (z^2 - 1)`` over the gated bins, and the window's share;
* *common*: what one profile shared by every wedge removes, ``sum_lag (sum_k z)^2 / n -
  1`` (each lag's mean fitted; ``- 1`` per lag: its expectation for pure noise);
* *rank one*: what one profile with a free amplitude per wedge removes, the leading
  singular value squared of ``Z`` less its expectation for a matrix of unit-variance
  noise of that shape (``(sqrt K + sqrt M)^2``, Marchenko-Pastur's edge); an upper
  bound on what any one shape term with a per-wedge size could take;
* with ``--profile``, the mean ``z`` and the mean ``z^2 - 1`` per lag;
* with ``--elevation``, the same along the body of the walls: in the wedges holding one
  facet at least 2.5 m tall, each bin between the facet's range ``u`` and the smaller of
  its top's range and the ceiling's is read as light from elevation
  ``atan(sqrt(R^2 - u^2) / u)`` on the wall; per 7.5 deg of elevation, the mean ``z``
  (its standard error ``1 / sqrt(n)`` for noise) and the part of the excess one mean per
  elevation removes, ``n mean^2 - 1``. A reflectance other than Lambert's (more light
  at normal incidence, or less) would show as a trend of the mean with elevation.

Run from the repo root: ``.venv/bin/python studies/first_return.py [FILES...] [--seed N]
[--profile] [--elevation]`` (default files: the six 30 s files and the staircase at 10,
20 and 60 s).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import h5py
import numpy as np
from _cli import file_study_parser, run_study  # studies/_cli.py

from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
FILES = (
    "empty_room_30s",
    "big_empty_room_30s",
    "board_30s",
    "mannequin_30s",
    "mannequins_30s",
    "staircase_10s",
    "staircase_20s",
    "staircase_30s",
    "staircase_60s",
)
#: The window behind each wedge's nearest facet (m), as in studies/nuisance_evidence.py.
FIRST_RETURN_M = (-0.1, 0.4)


def aligned_residuals(z: np.ndarray, range_m: np.ndarray, nearest_m: dict[int, float]):
    """``Z`` (wedges with a facet x lags) of the residuals about each nearest facet, NaN
    where a bin is outside the gate or the histogram, and the lags' offsets (m)."""
    step = float(np.median(np.diff(range_m)))
    lags = np.arange(round(FIRST_RETURN_M[0] / step), round(FIRST_RETURN_M[1] / step))
    rows = []
    for k, d in sorted(nearest_m.items()):
        i = int(np.argmin(np.abs(range_m - d))) + lags
        ok = (i >= 0) & (i < z.shape[1])
        row = np.full(lags.size, np.nan)
        row[ok] = z[k, i[ok]]
        row[row == 0] = np.nan  # ungated bins hold 0 in the samples file
        rows.append(row)
    return np.array(rows), lags * step


def decompose(Z: np.ndarray) -> dict[str, float]:
    """The window's excess, its common part and its rank-one part (module docstring)."""
    ok = np.isfinite(Z)
    excess = float(np.sum(Z[ok] ** 2 - 1))
    n = ok.sum(axis=0)
    s = np.where(ok, Z, 0.0).sum(axis=0)
    use = n > 0
    common = float(np.sum(s[use] ** 2 / n[use] - 1))
    full = Z[:, ok.all(axis=0)]  # lags seen in every wedge, for the SVD
    K, M = full.shape
    lead = float(np.linalg.svd(full, compute_uv=False)[0] ** 2) if full.size else 0.0
    rank_one = lead - (math.sqrt(K) + math.sqrt(M)) ** 2
    return {"excess": excess, "common": common, "rank_one": rank_one, "lags_svd": M}


#: Elevation bins of the wall-body profile (deg), and the walls it reads (m).
ELEVATION_STEP_DEG, WALL_MIN_HEIGHT_M = 7.5, 2.5


def elevation_profile(z, range_m, walls: dict[int, tuple[float, float]], ceiling_m: float):
    """Per elevation bin: (lo_deg, hi_deg, n, sum z, sum z^2 - 1) along the walls' bodies
    (``walls``: row index -> (range, height) of its one tall facet)."""
    edges = np.arange(0.0, 90.0 + ELEVATION_STEP_DEG, ELEVATION_STEP_DEG)
    n = np.zeros(edges.size - 1)
    s1 = np.zeros_like(n)
    s2 = np.zeros_like(n)
    for k, (u, h) in walls.items():
        sel = (range_m > u) & (range_m < min(math.hypot(u, h), ceiling_m)) & (z[k] != 0)
        el = np.degrees(np.arctan2(np.sqrt(range_m[sel] ** 2 - u**2), u))
        i = np.clip(np.digitize(el, edges) - 1, 0, n.size - 1)
        np.add.at(n, i, 1)
        np.add.at(s1, i, z[k][sel])
        np.add.at(s2, i, z[k][sel] ** 2 - 1)
    return [(edges[j], edges[j + 1], n[j], s1[j], s2[j]) for j in range(n.size) if n[j]]


def study_file(path: Path, seed: int, profile: bool, elevation: bool = False) -> None:
    meas = read_measurement(path)
    with tempfile.TemporaryDirectory() as tmp:
        samples = Path(tmp) / "samples.h5"
        rec = reconstruct(meas, ReconstructionSettings(), seed=seed, samples_path=samples)
        with h5py.File(samples, "r") as f:
            z = f["fit/residuals"][()].astype(float)
            range_m = f["fit/range_m"][()]
    offset = len(rec.model.get("spots_left_out", ()))
    nearest: dict[int, float] = {}
    for fac in rec.facets:
        k = fac.wedge - offset
        nearest[k] = min(nearest.get(k, math.inf), fac.distance_m)
    total = float(np.sum((z**2 - 1)[z != 0]))
    Z, lag_m = aligned_residuals(z, range_m, nearest)
    d = decompose(Z)
    print(
        f"{path.stem}: seed {seed}, excess {total:.0f}; first returns ({len(nearest)} wedges, "
        f"{FIRST_RETURN_M[0]:+.1f}..{FIRST_RETURN_M[1]:+.1f} m) {d['excess']:.0f} "
        f"({d['excess'] / total:.0%}); common profile {d['common']:.0f} "
        f"({d['common'] / d['excess']:.0%} of the window's); rank one {d['rank_one']:.0f} "
        f"({d['rank_one'] / d['excess']:.0%}; {d['lags_svd']} lags)",
        flush=True,
    )
    if elevation:
        walls = {}
        for k in nearest:
            mine = [f for f in rec.facets if f.wedge - offset == k]
            if len(mine) == 1 and mine[0].height_m >= WALL_MIN_HEIGHT_M:
                walls[k] = (mine[0].distance_m, mine[0].height_m)
        rows = elevation_profile(z, range_m, walls, rec.ceiling.height_m)
        shared = sum(s1**2 / n - 1 for _, _, n, s1, _ in rows)
        body = sum(s2 for *_, s2 in rows)
        print(
            f"  wall bodies ({len(walls)} wedges with one facet >= {WALL_MIN_HEIGHT_M} m): "
            f"excess {body:.0f}, one mean per elevation removes {shared:.0f}"
        )
        for lo, hi, n, s1, s2 in rows:
            print(
                f"    {lo:4.1f}-{hi:4.1f} deg: mean z {s1 / n:+.3f} (se {1 / math.sqrt(n):.3f}), "
                f"mean z^2 - 1 {s2 / n:+.3f}, {int(n)} bins"
            )
    if profile:
        with np.errstate(invalid="ignore"):
            mean = np.nanmean(Z, axis=0)
            ex = np.nanmean(Z**2 - 1, axis=0)
        for lag, m, e in zip(lag_m, mean, ex, strict=True):
            print(f"  {100 * lag:+6.1f} cm  mean z {m:+.3f}  mean z^2 - 1 {e:+.3f}")


def main(argv: list[str] | None = None) -> None:
    parser = file_study_parser(__doc__, [str(DATA / f"{n}.mat") for n in FILES])
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--elevation", action="store_true")
    args = parser.parse_args(argv)
    for f in args.files:
        study_file(Path(f), args.seed, args.profile, args.elevation)


if __name__ == "__main__":
    run_study(main)
