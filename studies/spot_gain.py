"""Does the laser's or the detector's gain step from spot to spot?

If spot ``s + 1`` were recorded with a gain ``1 + eps`` against spot ``s``, the
difference ``y_k = m_{k+1} - m_k`` would hold ``eps`` times the whole histogram of the
spot (its visible-side light and the hidden light of every earlier wedge), not just the
flat level the pedestal term fits (docs/model.md, N.1). This study reconstructs each file
at the default settings (``--seed``) and regresses each wedge's normalised residuals
``z`` (the samples file's) on a flat level and on the spot's histogram
``(m_k + m_{k+1}) / 2`` (both whitened by the bins' noise). Printed per file: the
file's excess ``sum (z^2 - 1)``, what the flat level removes, what the histogram
removes beyond it (noise alone removes about one per wedge), and the fitted steps
``eps`` (median, median absolute deviation, range).

Run from the repo root: ``.venv/bin/python studies/spot_gain.py [FILES...] [--seed N]``
(default files: board_30s, mannequins_30s, staircase_30s, staircase_60s).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import h5py
import numpy as np
from _cli import file_study_parser, run_study  # studies/_cli.py

from erti.inference.levels import prepare_levels
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
FILES = ("board_30s", "mannequins_30s", "staircase_30s", "staircase_60s")


def _removed(X: np.ndarray, z: np.ndarray) -> tuple[float, np.ndarray]:
    """The drop of ``sum z^2`` when ``z`` is fitted by least squares on ``X``'s columns."""
    beta, *_ = np.linalg.lstsq(X, z, rcond=None)
    return float(z @ z - np.sum((z - X @ beta) ** 2)), beta


def study_file(path: Path, seed: int) -> None:
    meas = read_measurement(path)
    s = ReconstructionSettings()
    with tempfile.TemporaryDirectory() as tmp:
        samples = Path(tmp) / "samples.h5"
        reconstruct(meas, s, seed=seed, samples_path=samples)
        with h5py.File(samples, "r") as f:
            z = f["fit/residuals"][()].astype(float)
    data, _ = prepare_levels(meas, s).levels[-1]
    if data.y.shape != z.shape:
        raise SystemExit(f"error: {path.name}: the level's shape {data.y.shape} is not the fit's")
    gate = z != 0
    flat = step = 0.0
    eps = []
    for k in range(z.shape[0]):
        g = gate[k]
        sw = np.sqrt(data.inv_var[k][g])
        spot = 0.5 * (data.lower[k][g] + data.upper[k][g])
        d_flat, _ = _removed(sw[:, None], z[k][g])
        d_both, beta = _removed(np.column_stack([sw, spot * sw]), z[k][g])
        flat += d_flat
        step += d_both - d_flat
        eps.append(beta[1])  # z = (y - mu) / sigma, so y - mu = eps * spot
    eps = np.array(eps)
    excess = float(np.sum((z**2 - 1)[gate]))
    mad = float(np.median(np.abs(eps - np.median(eps))))
    print(
        f"{path.stem}: seed {seed}, excess {excess:.0f}; a flat level removes {flat:.0f}, the "
        f"spot's histogram {step:.0f} more ({step / excess:.1%}; noise alone ~{z.shape[0]}); "
        f"eps median {np.median(eps):+.5f}, mad {mad:.5f}, "
        f"range {eps.min():+.4f}..{eps.max():+.4f}",
        flush=True,
    )


def main(argv: list[str] | None = None) -> None:
    parser = file_study_parser(__doc__, [str(DATA / f"{n}.mat") for n in FILES])
    args = parser.parse_args(argv)
    for f in args.files:
        study_file(Path(f), args.seed)


if __name__ == "__main__":
    run_study(main)
