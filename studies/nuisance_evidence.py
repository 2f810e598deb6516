"""Evidence for the nuisance terms: chi^2/dof of erti's fits with each term on and off.

For every 2020 file given (default: the six 30 s files) this reconstructs at the default
settings (seed 0) with the nuisance terms switched as listed in ``--variants`` and prints,
per variant, the overall chi^2/dof, the worst wedge, the ceiling, the number of facets and
the setup estimates (pedestal fraction, late-light onset and exponent, visible delay over
the scan). ``--json OUT`` also writes the table as JSON.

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
VARIANTS = {
    "none": dict(pedestal=False, late_light=False, visible_shift=False),
    "pedestal": dict(pedestal=True, late_light=False, visible_shift=False),
    "ped+late": dict(pedestal=True, late_light=True, visible_shift=False),
    "ped+shift": dict(pedestal=True, late_light=False, visible_shift=True),
    "all": dict(pedestal=True, late_light=True, visible_shift=True),
}


def run(path: Path, variant: str, seed: int = 0, **extra) -> dict:
    """One reconstruction's figures (plain data)."""
    meas = read_measurement(path)
    s = ReconstructionSettings(**VARIANTS[variant], **extra)
    rec = reconstruct(meas, s, seed=seed)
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
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--variants", default="none,all")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--irf-fwhm-ps", type=float, default=None)
    args = ap.parse_args(argv)
    files = args.files or [DATA / f"{s}_30s.mat" for s in SCENES]
    extra = {} if args.irf_fwhm_ps is None else {"irf_fwhm_s": args.irf_fwhm_ps * 1e-12}
    rows = []
    for path in files:
        for v in args.variants.split(","):
            r = run(path, v, **extra)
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
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
