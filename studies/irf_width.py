"""Which instrument-response width fits the 2020 measurements best?

The 2020 files carry no instrument response. For a few 30 s scenes this reconstructs
with Gaussian responses of several widths and prints the log-likelihood of the
reconstruction (posterior-mean facets and ceiling, all wedges, fine level) and the
number of facets. Higher log-likelihood = better fit; the model with the response
switched off is included.

    python studies/irf_width.py [--iterations 1000] [--files staircase_30s.mat ...]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from erti.inference.init import prepare_level
from erti.inference.run import build_posterior, reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.inference.summary import to_transformed
from erti.io.read import read_measurement

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "erti2020"


def fit_loglik(meas, result, settings) -> float:
    """Gaussian log-likelihood of the reported facets + ceiling over all fine wedges.

    ``meas`` is the measurement as the reconstruction used it (a corrupted first spot
    left out), so its wedge ``k`` is the result's wedge ``k + offset``.
    """
    data, _ = prepare_level(
        meas,
        settings,
        gain=result.model["gain"],
        ceiling=(result.ceiling.height_m, result.ceiling.albedo),
    )
    post = build_posterior(data, settings)
    offset = len(result.model["spots_left_out"])
    total = 0.0
    for k in range(data.num_wedges):
        phys = [
            [f.distance_m, f.height_m, f.albedo, f.orientation_rad]
            for f in result.facets
            if f.wedge == int(data.wedge_index[k]) + offset
        ]
        rows = to_transformed(np.array(phys, dtype=float).reshape(-1, 4), post)
        total += post.wedge_loglik(k, rows, result.ceiling.height_m, result.ceiling.albedo)
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument(
        "--files", nargs="+", default=["staircase_30s.mat", "empty_room_30s.mat", "board_30s.mat"]
    )
    parser.add_argument(
        "--fwhm-ps", nargs="+", type=float, default=[0, 60, 100, 150, 200, 250, 300, 400]
    )
    parser.add_argument("--data", type=Path, default=DATA)
    args = parser.parse_args()
    print(f"{'file':<22} {'FWHM (ps)':>9} {'log-lik':>12} {'facets':>7}")
    for name in args.files:
        meas = read_measurement(args.data / name)
        for fwhm in args.fwhm_ps:
            s = ReconstructionSettings(iterations=args.iterations, irf_fwhm_s=fwhm * 1e-12)
            result = reconstruct(meas, s, seed=0)
            ll = fit_loglik(
                meas
                if not result.model["spots_left_out"]
                else meas.replace(counts=meas.counts[1:], spot_angles_rad=meas.spot_angles_rad[1:]),
                result,
                s,
            )
            print(f"{name:<22} {fwhm:>9.0f} {ll:>12.1f} {len(result.facets):>7}", flush=True)


if __name__ == "__main__":
    main()
