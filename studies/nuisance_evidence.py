"""Evidence for the nuisance terms: chi^2/dof of erti's fits with each term on and off.

For every 2020 file given (default: the six 30 s files) this reconstructs at the default
settings (``--seeds``, default 0; ``--set KEY=VALUE`` changes a setting for every
variant) with the nuisance terms switched as listed in ``--variants`` and prints,
per variant, the overall chi^2/dof, the worst wedge, the ceiling, the number of facets and
the setup estimates (pedestal fraction, late-light onset and exponent, visible delay over
the scan). ``--json OUT`` also writes the table as JSON. ``--windows`` also prints where
the remaining excess chi^2 lies: per range window, ``sum (z^2 - 1)`` over the gated bins
of the normalised residuals (from the samples file's ``fit`` group) and the part coherent
across wedges, ``sum_t (sum_k z_kt)^2 / L - 1``; and its share within -0.1..+0.4 m of each
wedge's nearest facet (the first returns). ``--by-wedge`` prints where it lies by
wedge: ``chi2_k - dof_k`` summed, the open side's share (wedges 0-7) and the six largest.

Run from the repo root: ``.venv/bin/python studies/nuisance_evidence.py [FILES...]``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np
from _cli import parse_set, run_study, seed_list  # studies/_cli.py
from real_data import _faint, _truth_scores, _wall_reach, staircase_truth  # studies/real_data.py

from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.io.read import read_measurement

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"
SCENES = ("empty_room", "big_empty_room", "board", "mannequin", "mannequins", "staircase")
_OFF = dict(
    pedestal=False, late_light=False, visible_shift=False, interreflection=False, relay_band=False
)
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
    "all": dict(
        pedestal=True, late_light=True, visible_shift=True, interreflection=True, relay_band=True
    ),
    "default": {},
    "default+shift": {"visible_shift": True},
    "default+late": {"late_light": True},
    "default+shift+late": {"visible_shift": True, "late_light": True},
    "default-band": {"relay_band": False},
    "default+occl": {"occluded_ceiling": True},
    "default-occl": {"occluded_ceiling": False},
    "band-facets": {"relay_band_follows_facets": True},
    "band-fixed": {"relay_band_follows_facets": False},
}


WINDOWS_M = (0.6, 0.9, 1.05, 1.5, 2.5, 3.0, 3.1, 3.75, 3.95, 4.6, 7.5)


#: The window about each wedge's nearest facet counted as its first return (m).
FIRST_RETURN_M = (-0.1, 0.4)


def first_return_share(samples: Path, nearest_m: dict[int, float]) -> tuple[float, float]:
    """Excess chi^2 ``sum (z^2 - 1)`` within ``FIRST_RETURN_M`` of each wedge's nearest
    facet (``nearest_m``: row index -> range), and over all gated bins."""
    import h5py

    with h5py.File(samples, "r") as f:
        z = f["fit/residuals"][()].astype(float)
        r = f["fit/range_m"][()]
    gate = z != 0
    total = float(((z**2 - 1) * gate).sum())
    near = 0.0
    for k, d in nearest_m.items():
        sel = gate[k] & (r >= d + FIRST_RETURN_M[0]) & (r < d + FIRST_RETURN_M[1])
        near += float((z[k][sel] ** 2 - 1).sum())
    return near, total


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


#: The open side's wedges (wedge 0 at azimuth ~180 deg), as in studies/open_side.py.
OPEN_SIDE = range(0, 8)


def wedge_excess_line(excess: np.ndarray) -> str:
    """One line: total excess chi^2, the open side's share, the six largest wedges."""
    total = float(excess.sum())
    top = np.argsort(-excess)[:6]
    open_side = float(excess[list(OPEN_SIDE)].sum())
    return (
        f"excess chi^2 {total:.0f}: open side (wedges 0-7) {open_side:.0f} "
        f"({100 * open_side / total:.0f} %, {len(OPEN_SIDE)} of {excess.size} wedges); "
        f"six largest {', '.join(f'w{k} {excess[k]:.0f}' for k in top)} "
        f"({100 * excess[top].sum() / total:.0f} %)"
    )


def run(path: Path, variant: str, seed: int = 0, windows: bool = False, **extra) -> dict:
    """One reconstruction's figures (plain data)."""
    import tempfile

    meas = read_measurement(path)
    s = ReconstructionSettings.from_mapping({**VARIANTS[variant], **extra}, source="--set")
    with tempfile.TemporaryDirectory() as tmp:
        samples = Path(tmp) / "samples.h5" if windows else None
        rec = reconstruct(meas, s, seed=seed, samples_path=samples)
        table = excess_by_window(samples) if windows else []
        rows = {w.index: i for i, w in enumerate(rec.wedges)}
        nearest: dict[int, float] = {}
        for f in rec.facets:
            i = rows[f.wedge]
            nearest[i] = min(nearest.get(i, math.inf), f.distance_m)
        first = first_return_share(samples, nearest) if windows else (math.nan, math.nan)
    survey = ""
    if path.name.startswith("staircase"):
        t = _truth_scores(rec, staircase_truth(DATA))
        survey = f"{t['near_ok']}/{t['near_total']}"
    fit = rec.diagnostics["fit"]
    w = np.array(fit["wedge_chi2_per_dof"])
    excess = (w - 1.0) * np.array(fit["wedge_dof"])  # chi2_k - dof_k
    faint = len(_faint(rec))
    return {
        "file": path.name,
        "variant": variant,
        "chi2_per_dof": fit["chi2_per_dof"],
        "worst": float(w.max()),
        "worst_wedge": int(np.argmax(w)),
        "ceiling_m": rec.ceiling.height_m,
        "facets": len(rec.facets),
        "faint": faint,
        "reach": _wall_reach(rec),
        "runtime_s": rec.runtime_s,
        "wedge_excess": [float(x) for x in excess],
        "survey": survey,
        "nuisance": rec.model["nuisance"],
        "windows": table,
        "first_return_excess": first,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", type=Path)
    ap.add_argument("--variants", default="none,all")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--irf-fwhm-ps", type=float, default=None)
    ap.add_argument("--windows", action="store_true", help="excess chi^2 by range window")
    ap.add_argument(
        "--by-wedge",
        action="store_true",
        help="where the excess chi^2 lies by wedge: the open side's (wedges 0-7) share "
        "and the six largest",
    )
    ap.add_argument("--seeds", type=seed_list, default=[0], help="sampler seeds, e.g. 0,1,2")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="for every variant"
    )
    args = ap.parse_args(argv)
    files = args.files or [DATA / f"{s}_30s.mat" for s in SCENES]
    extra = {} if args.irf_fwhm_ps is None else {"irf_fwhm_s": args.irf_fwhm_ps * 1e-12}
    extra.update(parse_set(args.set))
    rows = []
    for path in files:
        for v, seed in itertools.product(args.variants.split(","), args.seeds):
            r = run(path, v, seed=seed, windows=args.windows, **extra)
            r["seed"] = seed
            rows.append(r)
            n = r["nuisance"]
            ped = n.get("pedestal", {}).get("fraction", math.nan)
            late = n.get("late_light", {})
            vis = n.get("visible_shift", {}).get("delay_s", [math.nan])
            print(
                f"{r['file']:22s} {v:10s} seed {seed} chi2/dof {r['chi2_per_dof']:.4f} worst "
                f"{r['worst']:.3f} (w{r['worst_wedge']}) ceiling {r['ceiling_m']:.3f} "
                f"facets {r['facets']:3d} faint {r['faint']:2d} reach {r['reach']:.2f} | "
                f"f {ped:.3f} onset "
                f"{late.get('onset_m', math.nan):.3f} p {late.get('exponent', math.nan):.2f}"
                f" delay {vis[-1] * 1e12:+.0f} ps  {r['runtime_s']:.1f} s"
                + (f"  survey {r['survey']}" if r["survey"] else ""),
                flush=True,
            )
            if args.by_wedge:
                print("    " + wedge_excess_line(np.array(r["wedge_excess"])))
            if r["windows"]:
                near, all_ = r["first_return_excess"]
                print(
                    f"    first returns ({FIRST_RETURN_M[0]:+.1f}..{FIRST_RETURN_M[1]:+.1f} m of "
                    f"each wedge's nearest facet): excess {near:.0f} of {all_:.0f} "
                    f"({100 * near / all_:.0f} %)"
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
    run_study(main)
