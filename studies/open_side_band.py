"""The open side's misfit: a narrow band of extra light at one elevation.

The wedges of the open side (the first ones, azimuth ~145-180 deg) hold the largest
share of the excess chi^2 in most 2020 files (``studies/nuisance_evidence.py --by-wedge``;
docs/results.md). There, a wall's first return starts sharper and peaks higher than a
Lambertian wall standing on the floor can make it (docs/open-side.md). This study asks
what shape the missing light has. Per wedge, it fits the first 1.3 m of the return
(the data at 64 ps; weights the Poisson variance) with

* the best **plain wall**: one Lambertian vertical plane (free range and orientation,
  40 azimuths x 500 heights up to 3.87 m, the relay spots' elevation factor ``(z/R)^2``
  of the model, blurred by the 100 ps response) and a constant;
* the same wall with a **band in elevation**: an extra column, the wall's own light
  weighted by ``exp(-(e - e0)^2 / 2 w^2)``, ``e`` the elevation of the wall point seen
  from the edge's base, with a free non-negative amplitude (the band's *gain*, relative
  to the wall), on a grid of ``e0`` (3-57 deg) and ``w`` (3, 6, 10, 15 deg);
* the same with a **band in height**: weight ``exp(-(z - z0)^2 / 2 w^2)``, ``z0``
  0.1-1.9 m, ``w`` 0.1, 0.2, 0.35 m.

A band in elevation is what a specular lobe of the relay floor would add (light
arriving from the laser and detector's side mirrored towards one direction); a band at
one height is what a bright strip along the wall would add (a panel, a radiator's front).
The control wedges are the other wedges of each file whose first return is the wall
(every third from wedge 10). Writes the block ``open-side-band`` of docs/open-side.md.

    .venv/bin/python studies/open_side_band.py [--files staircase_30s,...]

(about 1 minute per file on 2 cores.)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from _cli import run_study  # studies/_cli.py
from _markers import write_between  # studies/_markers.py

from erti import preprocess
from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.io.read import read_measurement
from erti.irf import gaussian_irf

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
DOCS = REPO_ROOT / "docs"
FILES = tuple(
    f"{s}_30s"
    for s in ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")
)
#: The open side's wedges examined.
OPEN_SIDE = range(0, 10)
#: A wedge prefers the band when its chi^2 is lower by more than this.
PREFER_DCHI2 = 10.0
_E0_DEG = np.arange(3.0, 58.0, 3.0)
_EW_DEG = (3.0, 6.0, 10.0, 15.0)
_Z0_M = np.arange(0.1, 2.0, 0.1)
_ZW_M = (0.1, 0.2, 0.35)


class WallFitter:
    """Plain-wall and band fits of one file's wedges (the module docstring's models)."""

    def __init__(self, stem: str) -> None:
        meas = preprocess.rebin_time(read_measurement(DATA / f"{stem}.mat"), 4)
        sig = preprocess.difference(meas)
        self.y = np.asarray(sig.y, float)
        self.var = np.asarray(sig.variance, float)
        self.r = np.asarray(sig.bin_centers_range_m())
        dr = self.r[1] - self.r[0]
        self.edges = np.concatenate([self.r - dr / 2, [self.r[-1] + dr / 2]])
        self.irf = gaussian_irf(1e-10, sig.bin_width_s)
        self.z = np.linspace(0.0, 3.87, 500)[1:]
        self.wedge_edges = meas.wedge_edges_rad
        self.num_wedges = self.y.shape[0]

    def _geometry(self, k, u, psi):
        """(R, base weight, elevation in deg) on the wall's grid, or None if edge-on."""
        theta = np.linspace(*self.wedge_edges[k], 30)
        c = np.cos(theta - psi)
        if np.any(c <= 0.05):
            return None
        d = u * c.max()  # the plane's distance, so that its nearest point is at u
        rho = d / c
        R = np.hypot(rho[:, None], self.z[None, :])
        base = (d / R) ** 2 * (self.z / R) ** 2 / R**4  # cos_s^2 (z/R)^2 / R^4
        base = base * (rho * (theta[1] - theta[0]) / c)[:, None] * (self.z[1] - self.z[0])
        elev = np.degrees(np.arctan2(self.z[None, :], rho[:, None]))
        return R, base, elev

    def _transient(self, R, weight):
        m, _ = np.histogram(R.ravel(), bins=self.edges, weights=weight.ravel())
        return np.convolve(m, self.irf, mode="same")

    def _lsq(self, k, win, cols):
        """chi^2 and coefficients of ``y ~ cols + constant`` (the first two >= 0)."""
        w = 1.0 / np.clip(self.var[k][win], 1.0, None)
        design = np.stack([c[win] for c in cols] + [np.ones(win.sum())], 1) * np.sqrt(w)[:, None]
        coef = np.linalg.lstsq(design, self.y[k][win] * np.sqrt(w), rcond=None)[0]
        if coef[0] <= 0 or (len(cols) > 1 and coef[1] < 0):
            return np.inf, coef
        return float(np.sum((self.y[k][win] * np.sqrt(w) - design @ coef) ** 2)), coef

    def fit(self, k: int) -> dict:
        """The three fits of wedge ``k`` (plain data)."""
        y, var, r = self.y[k], self.var[k], self.r
        smooth = np.convolve(y, np.ones(5) / 5, "same")
        pre = (r > 0.7) & (r < 0.95)
        level, sd = np.median(smooth[pre]), np.sqrt(np.median(var[pre]) / 5)
        onset = float(r[np.argmax((r > 0.95) & (smooth > level + 5 * sd))])
        win = (r > onset - 0.3) & (r < onset + 1.0) & (var > 0)
        bisector = float(np.mean(self.wedge_edges[k]))
        best = (np.inf, onset, bisector)
        for psi in bisector + np.radians(np.arange(-40, 41, 8)):
            for u in np.arange(onset - 0.12, onset + 0.05, 0.01):
                g = self._geometry(k, u, psi)
                if g is not None:
                    best = min(best, (self._lsq(k, win, [self._transient(g[0], g[1])])[0], u, psi))
        plain, u0, p0 = best
        out = {"wedge": k, "azimuth_deg": float(np.degrees(bisector)), "onset_m": onset}
        out.update(plain=plain, wall_m=float(u0), elev=(np.inf, 0, 0, 0), height=(np.inf, 0, 0, 0))
        if not np.isfinite(plain):
            return out
        R, base, elev = self._geometry(k, u0, p0)
        wall = self._transient(R, base)
        for e0 in _E0_DEG:
            for w in _EW_DEG:
                band = self._transient(R, base * np.exp(-0.5 * ((elev - e0) / w) ** 2))
                c2, coef = self._lsq(k, win, [wall, band])
                out["elev"] = min(out["elev"], (c2, e0, w, coef[1] / coef[0]))
        for z0 in _Z0_M:
            for w in _ZW_M:
                band = self._transient(R, base * np.exp(-0.5 * ((self.z[None, :] - z0) / w) ** 2))
                c2, coef = self._lsq(k, win, [wall, band])
                out["height"] = min(out["height"], (c2, z0, w, coef[1] / coef[0]))
        return out


def _excess(stem: str) -> tuple[float, float]:
    """Total excess chi^2 (sum chi2_k - dof_k) and total dof of the default reconstruction
    without the relay band (the excess the band is measured against)."""
    s = preset_settings("default").replace(relay_band=False)
    res = reconstruct(read_measurement(DATA / f"{stem}.mat"), s, seed=0)
    fit = res.diagnostics["fit"]
    c, d = np.array(fit["wedge_chi2_per_dof"]), np.array(fit["wedge_dof"])
    return float(((c - 1.0) * d).sum()), float(d.sum())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", default=",".join(FILES))
    args = ap.parse_args(argv)
    summary, rows = [], []
    for stem in args.files.split(","):
        fitter = WallFitter(stem)
        controls = range(10, fitter.num_wedges, 3)
        gains = {"open": [], "control": []}
        prefer = {"open": [], "control": []}
        for k in (*OPEN_SIDE, *controls):
            f = fitter.fit(k)
            side = "open" if k in OPEN_SIDE else "control"
            d_elev = f["plain"] - f["elev"][0]
            d_height = f["plain"] - f["height"][0]
            if np.isfinite(f["plain"]) and np.isfinite(d_elev):
                gains[side].append(d_elev)
                if d_elev > PREFER_DCHI2:
                    prefer[side].append(f)
            e, h = f["elev"], f["height"]
            rows.append(
                f"| {stem} | {k} | {f['azimuth_deg']:.0f} | {f['wall_m']:.2f} | "
                f"{f['plain']:.0f} | {e[1]:.0f} | {e[2]:.0f} | {e[3]:.2f} | {e[0]:.0f} | "
                f"{h[1]:.1f} | {h[2]:.2f} | {h[0]:.0f} |"
            )
            print(rows[-1], f"(d chi2 elevation {d_elev:.0f}, height {d_height:.0f})", flush=True)
        excess, dof = _excess(stem)
        pref = prefer["open"]
        e0 = [f["elev"][1] for f in pref]
        gain = [f["elev"][3] for f in pref]
        z0 = [f["height"][1] for f in pref]
        gained = float(np.sum(gains["open"]))
        summary.append(
            f"| {stem} | {len(pref)} of {len(OPEN_SIDE)} | "
            + (
                f"{np.median(e0):.0f} ({min(e0):.0f}-{max(e0):.0f}) | "
                f"{np.median(gain):.1f} | {np.median(z0):.1f} ({min(z0):.1f}-{max(z0):.1f}) | "
                if pref
                else "- | - | - | "
            )
            + f"{gained:.0f} | {100 * gained / excess:.0f} % | "
            f"{(excess - gained) / dof + 1:.3f} (without it {excess / dof + 1:.3f}) | "
            f"{len(prefer['control'])} of {len(gains['control'])}, "
            f"{float(np.sum(gains['control'])):.0f} |"
        )
        print(summary[-1], flush=True)
    lines = [
        "| file | open-side wedges (0-9) preferring a band in elevation | its elevation "
        "e0, median (range) (deg) | its gain, median | a band in height instead: z0, median "
        "(range) (m) | chi^2 gained in wedges 0-9 | share of the file's excess chi^2 | "
        "chi^2/dof if the band were modelled, estimate | control wedges preferring it, "
        "chi^2 gained |",
        "|---|---|---|---|---|---|---|---|---|",
        *summary,
        "",
        "*Share*: of `sum_k (chi2_k - dof_k)` of the default reconstruction without the "
        "relay band (seed 0; docs/model.md N.7 is this band as a model term); the "
        "estimate subtracts the wall fits' gain from it (the fits are of single walls over "
        "1.3 m, not of the reconstruction, so it is indicative only).",
        "",
        "<details><summary>Every wedge</summary>",
        "",
        "| file | wedge | azimuth (deg) | wall (m) | chi^2 plain | band e0 (deg) | width (deg) "
        "| gain | chi^2 | band z0 (m) | width (m) | chi^2 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "</details>",
    ]
    write_between(DOCS / "open-side.md", "open-side-band", lines, "The open side")


if __name__ == "__main__":
    run_study(main)
