"""Does the instrument response need a tail? Reconstructions with an exponential shoulder.

Single-photon detectors' responses often have a diffusion tail after their Gaussian core.
erti's default response is a 100 ps FWHM Gaussian (docs/model.md, M9). This study gives
each file a measured-style response (``Measurement.irf``, at the files' 16 ps bins, time
zero at the centre sample): :func:`erti.irf.gaussian_irf_with_tail`, eq. (I.2),

    irf = (1 - f) G + f (G * Exp(tau)),

the 100 ps Gaussian ``G`` with a share ``f`` of its photons delayed by an exponential
time of mean ``tau`` (bin-integrated exactly), for each ``(f, tau)`` of ``--variants``,
reconstructs at the default settings and prints chi^2/dof, the ceiling, and on the staircase the
nearest-surface score and the step heights (the measures of docs/results.md). ``f = 0``
is the Gaussian alone built the same way, the reference.

    .venv/bin/python studies/irf_tail.py [FILES] [--variants 0:0,0.1:150,0.2:150,0.1:300]
        [--seeds 0] [--simulate]

``--simulate`` asks the converse question on known truth: the staircase's layout
(``truth/staircase.yaml``) simulated with each tail (``acquisition.irf_tail_fraction``,
``irf_tail_s``), reconstructed with its true response and with the Gaussian alone.

(36 reconstructions for the nine default files and four variants: about 5 minutes on 2
quiet cores.)
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.io.read import read_measurement
from erti.irf import gaussian_irf_with_tail

REPO_ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ERTI_DATA", REPO_ROOT.parent / "shared" / "data" / "erti2020"))
FILES = (
    *(f"{s}_30s" for s in ("empty_room", "big_empty_room", "board", "mannequin", "mannequins")),
    *(f"staircase_{d}s" for d in (10, 20, 30, 60)),
)


def _tail_s(fraction: float, tau_ps: float) -> float:
    """The variant's tail length (s); for f = 0 (the Gaussian alone, built the same way on
    the same kind of support) any length does, 150 ps is used."""
    return tau_ps * 1e-12 if fraction > 0 else 150e-12


def _simulated(truth, variants, seeds, scores) -> None:
    """The truth's layout simulated (2020-like acquisition, photon seed 1) with each tail,
    reconstructed with the file's own (tailed) response and with the 100 ps Gaussian of
    the settings (the file's response dropped): what an unmodelled tail does to the fit,
    the ceiling and the steps."""
    import dataclasses

    from erti.simulate import Acquisition, simulate

    for fraction, tau_ps in variants:
        tau_s = _tail_s(fraction, tau_ps)
        acq = dataclasses.replace(Acquisition(), irf_tail_fraction=fraction, irf_tail_s=tau_s)
        meas = simulate(truth, acq, rng=1)
        for label, m in (("true response", meas), ("Gaussian only", meas.replace(irf=None))):
            for seed in seeds:
                res = reconstruct(m, preset_settings("default"), seed=seed)
                t = scores(res, truth)
                steps = " ".join(f"{100 * x:.1f}" for x in t["steps_m"])
                print(
                    f"simulated f {fraction:4.2f} tau {tau_ps:4.0f} ps, {label}, seed {seed}: "
                    f"chi2/dof {res.diagnostics['fit']['chi2_per_dof']:.4f}  ceiling "
                    f"{res.ceiling.height_m:.3f} m  survey {t['near_ok']}/{t['near_total']}  "
                    f"steps {steps} cm",
                    flush=True,
                )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="file stems (default: the nine of docs/model.md)")
    ap.add_argument("--variants", default="0:0,0.1:150,0.2:150,0.1:300", help="f:tau_ps,...")
    ap.add_argument("--seeds", default="0")
    ap.add_argument(
        "--simulate",
        action="store_true",
        help="instead: simulate the staircase's layout with each variant's tail "
        "(acquisition.irf_tail_fraction, irf_tail_s) and fit it with its true response and "
        "with the Gaussian alone",
    )
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from real_data import _truth_scores, staircase_truth  # studies/real_data.py

    truth = staircase_truth(DATA)
    variants = [tuple(float(x) for x in v.split(":")) for v in args.variants.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    if args.simulate:
        _simulated(truth, variants, seeds, _truth_scores)
        return
    for stem in args.files or FILES:
        meas = read_measurement(DATA / f"{stem}.mat")
        for fraction, tau_ps in variants:
            tau_s = _tail_s(fraction, tau_ps)
            irf = gaussian_irf_with_tail(1e-10, meas.bin_width_s, fraction, tau_s)
            for seed in seeds:
                res = reconstruct(meas.replace(irf=irf), preset_settings("default"), seed=seed)
                extra = ""
                if stem.startswith("staircase"):
                    t = _truth_scores(res, truth)
                    steps = " ".join(f"{100 * x:.1f}" for x in t["steps_m"])
                    extra = f"  survey {t['near_ok']}/{t['near_total']}  steps {steps} cm"
                print(
                    f"{stem:20s} f {fraction:4.2f} tau {tau_ps:4.0f} ps seed {seed}: chi2/dof "
                    f"{res.diagnostics['fit']['chi2_per_dof']:.4f}  ceiling "
                    f"{res.ceiling.height_m:.3f} m{extra}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
