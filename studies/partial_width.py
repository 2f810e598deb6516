"""Would facets narrower than their wedge explain the first returns' misfit?

The facet model spans every facet across its whole wedge, so a nearer facet hides what
lies behind it over the whole wedge. A board, a mannequin or the end of a step covers
only part of it. This study reconstructs each file at the default settings (``--seed``),
takes every wedge with at least two facets (the reported posterior means, nearest
first), and fits it again by Nelder-Mead on chi^2 (the nuisance amplitudes at their
posterior mean given the facets, their prior's penalty added) under three models of the
wedge's unit-gain light ``u``:

* **full width** (the model as built): ``u = U({A, R})``, ``A`` the nearest facet, ``R``
  the rest, ``U`` the forward model with the ceiling;
* **partial**: ``A`` covers a share ``c`` of the wedge, and in the rest ``R`` and the
  ceiling are seen past it: ``u = c U({A, R}) + (1 - c) (U(R) + U_0(A))``, ``U_0`` without
  the ceiling (``A``'s own light does not change, its albedo is its mean over the wedge);
* **side by side**: two fronts, ``A`` in a share ``c`` and a new ``B`` (started 5 cm
  behind ``A`` at half and at 1.5 times its height) in ``1 - c``, each with ``R`` behind:
  ``u = c U({A, R}) + (1 - c) U({B, R})`` (two step fronts meeting in a wedge);
* and, as its control, the same extra facet ``B`` in the model as built: ``u = U({A, B,
  R})`` (full width, ``B`` behind ``A``, seen above it only), from the same starts; what
  side by side gains beyond this is the lateral layout's, not the extra facet's. The
  prior's hard core (``hard_core_m``, facets of a wedge at least that far apart) is not
  applied here; the smallest gap between the fitted facets' ranges is printed.

Each variant starts from the full-width optimum (so the comparison is at equal effort);
``c`` from three starts. Prints per wedge chi^2 per gated bin and the change, and per
file the total change of chi^2 against the file's excess ``sum (chi^2 - dof)``.

Run from the repo root: ``.venv/bin/python studies/partial_width.py [FILES...] [--seed N]``
(default files: staircase_30s, board_30s, mannequins_30s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from _cli import file_study_parser, run_study  # studies/_cli.py
from scipy.optimize import minimize

from erti.inference.levels import build_posterior, prepare_levels
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.inference.transforms import transformed_rows
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
FILES = ("staircase_30s", "board_30s", "mannequins_30s")
NM = dict(maxiter=6000, maxfev=6000, xatol=1e-4, fatol=1e-3, adaptive=True)


class WedgeFit:
    """Chi^2 of one wedge's facets under the three models (see the module docstring)."""

    def __init__(self, post, k: int, ceiling: tuple[float, float]):
        self.post, self.k = post, k
        self.H, self.A = ceiling
        self.grid = post.grid

    def chi2(self, mean: np.ndarray, rows: np.ndarray) -> float:
        post, k = self.post, self.k
        basis, mu, std = post.nuisance_columns(k, mean, rows, self.H, self.A)
        beta = post._amplitudes(k, mean, basis, mu, std)
        total = mean + (beta @ basis if beta.size else 0.0)
        w = post.data.inv_var[k]
        return float(np.sum(w * (post.data.y[k] - total) ** 2) + np.sum(((beta - mu) / std) ** 2))

    def unit(self, phys: np.ndarray, albedo: float | None = None) -> np.ndarray:
        rows = transformed_rows(phys, self.grid)
        return self.post.wedge_model(self.k, rows, self.H, self.A if albedo is None else albedo)

    def model(self, kind: str, phys: np.ndarray, c: float, front=None) -> np.ndarray:
        if kind == "full":
            return self.unit(phys)
        if kind == "partial":
            own = self.unit(phys[:1], albedo=0.0)
            return c * self.unit(phys) + (1 - c) * (self.unit(phys[1:]) + own)
        return c * self.unit(phys) + (1 - c) * self.unit(np.vstack([front, phys[1:]]))

    def _unpack(self, x: np.ndarray, n: int) -> np.ndarray:
        phys = np.zeros((n, 4))
        for i in range(n):
            u, log_h, log_a, phi = x[4 * i : 4 * i + 4]
            phys[i] = [u, min(math.exp(log_h), self.H), math.exp(log_a), np.clip(phi, -1.2, 1.2)]
        return phys

    @staticmethod
    def _pack(phys: np.ndarray) -> list[float]:
        return [v for f in phys for v in (f[0], math.log(f[1]), math.log(f[2]), f[3])]

    def fit(self, kind: str, phys0: np.ndarray, front0=None) -> tuple[float, float, np.ndarray]:
        """Best chi^2, the share ``c`` and the facets, from ``phys0`` (and ``front0``)."""
        n = len(phys0)
        extra = 0 if front0 is None else 1
        x0 = self._pack(phys0) + ([] if front0 is None else self._pack(front0[None]))

        def objective(x):
            phys = self._unpack(x, n)
            if np.any(np.diff(phys[:, 0]) <= 0):
                return 1e30
            front = self._unpack(x[4 * n :], 1)[0] if extra else None
            c = 1.0 if kind == "full" else 1.0 / (1.0 + math.exp(-x[-1]))
            mean = self.model(kind, phys, c, front)
            rows = transformed_rows(phys, self.grid)
            return self.chi2(mean, rows)

        best = None
        for logit in (None,) if kind == "full" else (1.0, -1.0, 3.0):
            x = np.array(x0 + ([] if logit is None else [logit]), float)
            r = minimize(objective, x, method="Nelder-Mead", options=NM)
            if best is None or r.fun < best.fun:
                best = r
        c = 1.0 if kind == "full" else 1.0 / (1.0 + math.exp(-best.x[-1]))
        return float(best.fun), c, self._unpack(best.x, n)


def study_file(path: Path, seed: int) -> None:
    meas = read_measurement(path)
    s = ReconstructionSettings()
    rec = reconstruct(meas, s, seed=seed)
    prep = prepare_levels(meas, s)
    data, _ = prep.levels[-1]
    post = build_posterior(data, s)
    offset = len(rec.model.get("spots_left_out", ()))
    excess = float(
        np.sum(rec.diagnostics["fit"]["wedge_chi2"]) - np.sum(rec.diagnostics["fit"]["wedge_dof"])
    )
    print(f"{path.stem}: seed {seed}, excess chi^2 of the file {excess:.0f}", flush=True)
    totals = {"partial": 0.0, "side by side": 0.0, "extra facet, full width": 0.0}
    for k in range(data.num_wedges):
        facets = sorted(
            (f for f in rec.facets if f.wedge - offset == k), key=lambda f: f.distance_m
        )
        if len(facets) < 2:
            continue
        phys0 = np.array([[f.distance_m, f.height_m, f.albedo, f.orientation_rad] for f in facets])
        fit = WedgeFit(post, k, (rec.ceiling.height_m, rec.ceiling.albedo))
        bins = np.count_nonzero(data.inv_var[k])
        full, _, phys = fit.fit("full", phys0)
        part, c_part, _ = fit.fit("partial", phys)
        side = extra = math.inf
        for scale in (0.5, 1.5):
            front = phys[0].copy()
            front[0] += 0.05
            front[1] = min(front[1] * scale, 0.98 * rec.ceiling.height_m)
            chi2, c, _ = fit.fit("side", phys, front)
            if chi2 < side:
                side, c_side = chi2, c
            three = np.vstack([phys[:1], front, phys[1:]])
            three = three[np.argsort(three[:, 0], kind="stable")]
            chi2, _, got = fit.fit("full", three)
            if chi2 < extra:
                extra, gap = chi2, float(np.min(np.diff(got[:, 0])))
        # a variant can end above the full-width optimum it started from only through the
        # simplex's limits: report the change against the best of the two
        d_part, d_side = min(part - full, 0.0), min(side - full, 0.0)
        d_extra = min(extra - full, 0.0)
        totals["partial"] += d_part
        totals["side by side"] += d_side
        totals["extra facet, full width"] += d_extra
        print(
            f"  wedge {k + offset:2d} ({len(facets)} facets, nearest {phys[0, 0]:.2f} m "
            f"{phys[0, 1]:.2f} m tall): chi^2/bin {full / bins:.3f}; partial "
            f"{(full + d_part) / bins:.3f} (c {c_part:.2f}, {d_part:+.1f}); side by side "
            f"{(full + d_side) / bins:.3f} (c {c_side:.2f}, {d_side:+.1f}); extra facet, "
            f"full width {(full + d_extra) / bins:.3f} ({d_extra:+.1f}; nearest gap {gap:.2f} m)",
            flush=True,
        )
    for name, d in totals.items():
        print(f"  {name}: chi^2 {d:+.0f} in total ({-d / excess:.1%} of the excess)", flush=True)


def main(argv: list[str] | None = None) -> None:
    parser = file_study_parser(__doc__, [str(DATA / f"{n}.mat") for n in FILES])
    args = parser.parse_args(argv)
    for f in args.files:
        study_file(Path(f), args.seed)


if __name__ == "__main__":
    run_study(main)
