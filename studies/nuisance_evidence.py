"""Evidence for the nuisance terms: chi^2/dof of erti's fits with each term on and off.

For every 2020 file given (default: the six 30 s files) this reconstructs at the default
settings (seed 0) with the nuisance terms switched as listed in ``--variants`` and prints,
per variant, the overall chi^2/dof, the worst wedge, the ceiling, the number of facets and
the setup estimates (pedestal fraction, late-light onset and exponent, visible delay over
the scan). ``--json OUT`` also writes the table as JSON. ``--windows`` also prints where
the remaining excess chi^2 lies: per range window, ``sum (z^2 - 1)`` over the gated bins
of the normalised residuals (from the samples file's ``fit`` group) and the part coherent
across wedges, ``sum_t (sum_k z_kt)^2 / L - 1``.

Run from the repo root: ``.venv/bin/python studies/nuisance_evidence.py [FILES...]``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")
_OFF = dict(pedestal=False, late_light=False, visible_shift=False, interreflection=False)
VARIANTS = {
    "none": _OFF,
    "pedestal": {**_OFF, "pedestal": True},
    "ped+late": {**_OFF, "pedestal": True, "late_light": True},
    "ped+shift": {**_OFF, "pedestal": True, "visible_shift": True},
    "ped+tail": {**_OFF, "pedestal": True, "interreflection": True},
    "ped+tail-0.75m": {
        **_OFF,
        "pedestal": True,
        "interreflection": True,
        "interreflection_length_m": 0.75,
    },
    "ped+tail-3m": {
        **_OFF,
        "pedestal": True,
        "interreflection": True,
        "interreflection_length_m": 3.0,
    },
    "all": dict(pedestal=True, late_light=True, visible_shift=True, interreflection=True),
    "default": {},
}


WINDOWS_M = (0.6, 0.9, 1.05, 1.5, 2.5, 3.0, 3.1, 3.75, 3.95, 4.6, 7.5)


def excess_by_window(samples: Path) -> list[tuple[float, float, float, float]]:
    """(lo, hi, excess chi^2, coherent excess) per range window from a samples file."""
    import h5py

    with h5py.File(samples, "r") as f:
        z = f["fit/residuals"][()].astype(float)
        r = f["fit/range_m"][()]
    gate = z != 0
    L = z.shape[0]
    out = []
    for lo, hi in zip(WINDOWS_M[:-1], WINDOWS_M[1:], strict=True):
        sel = (r >= lo) & (r < hi)
        ex = float(((z[:, sel] ** 2 - 1) * gate[:, sel]).sum())
        coh = z[:, sel].sum(axis=0) ** 2 / L - 1
        out.append((lo, hi, ex, float(coh[gate[:, sel].any(axis=0)].sum())))
    return out


def run(path: Path, variant: str, seed: int = 0, windows: bool = False, **extra) -> dict:
    """One reconstruction's figures (plain data)."""
    import tempfile

    meas = read_measurement(path)
    s = ReconstructionSettings(**VARIANTS[variant], **extra)
    with tempfile.TemporaryDirectory() as tmp:
        samples = Path(tmp) / "samples.h5" if windows else None
        rec = reconstruct(meas, s, seed=seed, samples_path=samples)
        table = excess_by_window(samples) if windows else []
    fit = rec.diagnostics["fit"]
    w = np.array(fit["wedge_chi2_per_dof"])
    albedo = np.array([f.albedo for f in rec.facets])
    faint = int(np.sum(albedo < 0.1 * np.median(albedo))) if albedo.size else 0
    return {
        "file": path.name,
        "variant": variant,
        "chi2_per_dof": fit["chi2_per_dof"],
        "worst": float(w.max()),
        "worst_wedge": int(np.argmax(w)),
        "ceiling_m": rec.ceiling.height_m,
        "facets": len(rec.facets),
        "faint": faint,
        "runtime_s": rec.runtime_s,
        "nuisance": rec.model["nuisance"],
        "windows": table,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--variants", default="none,all")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--irf-fwhm-ps", type=float, default=None)
    ap.add_argument("--windows", action="store_true", help="excess chi^2 by range window")
    args = ap.parse_args(argv)
    files = args.files or [DATA / f"{s}_30s.mat" for s in SCENES]
    extra = {} if args.irf_fwhm_ps is None else {"irf_fwhm_s": args.irf_fwhm_ps * 1e-12}
    rows = []
    for path in files:
        for v in args.variants.split(","):
            r = run(path, v, windows=args.windows, **extra)
            rows.append(r)
            n = r["nuisance"]
            ped = n.get("pedestal", {}).get("fraction", math.nan)
            late = n.get("late_light", {})
            vis = n.get("visible_shift", {}).get("delay_s", [math.nan])
            print(
                f"{r['file']:22s} {v:10s} chi2/dof {r['chi2_per_dof']:.4f} worst "
                f"{r['worst']:.3f} (w{r['worst_wedge']}) ceiling {r['ceiling_m']:.3f} "
                f"facets {r['facets']:3d} faint {r['faint']:2d} | f {ped:.3f} onset "
                f"{late.get('onset_m', math.nan):.3f} p {late.get('exponent', math.nan):.2f}"
                f" delay {vis[-1] * 1e12:+.0f} ps  {r['runtime_s']:.1f} s",
                flush=True,
            )
            total = sum(w[2] for w in r["windows"]) or 1.0
            for lo, hi, ex, coh in r["windows"]:
                print(
                    f"    {lo:4.2f}-{hi:4.2f} m: excess {ex:7.0f} ({100 * ex / total:5.1f} %), "
                    f"coherent across wedges {coh:6.0f}"
                )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
