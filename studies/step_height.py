"""Can the simulator make the real staircase's first step too tall?

On the real 2020 staircase erti measures the 30 cm step at 34-38 cm at every dwell,
with every IRF shoulder tried (docs/model.md, "IRF tail"), while the 60 and 90 cm steps
come out within 3-5 cm; the authors' reconstruction puts it at 45 cm. This study asks
whether any instrument effect the simulator knows (docs/simulator.md, eq. S.3) produces
that excess on known truth: it simulates the staircase's development layout
(``truth/staircase.yaml`` next to the data; its steps 30 / 60 / 90 cm) at the calibrated
2020-like acquisition (photon seed 1) with each effect at a 2020-like size, alone and
all together, reconstructs at the default settings (seeds ``--seeds``) and prints
chi^2/dof, the ceiling, the nearest-surface score against the layout and the step
heights (the measures of docs/results.md, ``studies/real_data.py``).

The 2020 files carry no instrument response, so erti fits them with the settings' 100 ps
Gaussian; the variants with a simulated IRF tail are fitted the same way (the file's own
response dropped), which is the real data's situation.

Run from the repo root: ``.venv/bin/python studies/step_height.py [--seeds 0,1]``
(16 reconstructions, about 5 minutes on 2 quiet cores).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from _cli import run_study, seed_list  # studies/_cli.py

from erti.inference.run import reconstruct
from erti.inference.settings import preset_settings
from erti.simulate import Acquisition, simulate

#: 2020-like sizes (docs/simulator.md: the 2020 files' pedestal fractions 0.24-0.30,
#: interreflection amplitudes 0.18-0.53, relay lobe gain ~1-2 at 21-24 deg, visible-side
#: delay ~80 ps over the scan, late light A ~ 3).
PEDESTAL = {"pedestal_fraction": 0.33}
INTERREFLECTION = {"interreflection_fraction": 0.3}
RELAY = {"relay_lobe_gain": 1.5}
VISIBLE = {"visible_feature_counts_per_s": 2000.0, "visible_delay_s": 8.0e-11}
LATE = {"late_light_counts_per_s": 3.0}
TAIL = {"irf_tail_fraction": 0.3, "irf_tail_s": 5.0e-10}
VARIANTS: dict[str, dict] = {
    "none": {},
    "pedestal": PEDESTAL,
    "interreflection": INTERREFLECTION,
    "relay lobe": RELAY,
    "visible shift": VISIBLE,
    "late light": LATE,
    "IRF tail (fitted with the Gaussian)": TAIL,
    "all of them": {**PEDESTAL, **INTERREFLECTION, **RELAY, **VISIBLE, **LATE, **TAIL},
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=seed_list, default=[0, 1])
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from real_data import DEFAULT_DATA, _truth_scores, staircase_truth  # studies/real_data.py

    truth = staircase_truth(DEFAULT_DATA)
    print("| simulated effect | seed | chi2/dof | ceiling (m) | survey | steps (cm) |")
    print("|---|---|---|---|---|---|")
    for name, effects in VARIANTS.items():
        meas = simulate(truth, dataclasses.replace(Acquisition(), **effects), rng=1)
        if "irf_tail_fraction" in effects:
            meas = meas.replace(irf=None)  # fitted like the 2020 files: the 100 ps Gaussian
        for seed in args.seeds:
            res = reconstruct(meas, preset_settings("default"), seed=seed)
            t = _truth_scores(res, truth)
            steps = " / ".join(f"{100 * x:.1f}" for x in t["steps_m"])
            print(
                f"| {name} | {seed} | {res.diagnostics['fit']['chi2_per_dof']:.4f} | "
                f"{res.ceiling.height_m:.3f} | {t['near_ok']}/{t['near_total']} | {steps} |",
                flush=True,
            )


if __name__ == "__main__":
    run_study(main)
