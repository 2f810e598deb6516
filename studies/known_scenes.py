"""Accuracy on the built-in simulated scenes for several chain seeds and settings.

Each scene (``erti simulate``: Poisson seed 0, the scene's own acquisition) is
reconstructed with every chain seed of ``--seeds`` and every ``--variant NAME:KEY=VALUE,...``
(``default`` always comes first), and :func:`erti.evaluate.evaluate` scores it against the
ground truth at 10 cm: the wedges whose nearest surface has a facet (count and share) and
the share of facets near no true surface, with the ceiling and chi^2/dof. This is the
multi-seed form of ``tests/inference/test_known_scenes.py`` (one seed, a 90 % floor), for
deciding a default: a setting that moves the test's one seed is not evidence on its own.

Run from the repo root: ``.venv/bin/python studies/known_scenes.py [--scenes l_room,staircase]
[--seeds 0,1,2] [--variant "hc0.1:hard_core_m=0.1"]``.
"""

from __future__ import annotations

import argparse

import numpy as np
from _cli import parse_set, run_study, seed_list  # studies/_cli.py

from erti.evaluate import evaluate
from erti.inference.run import reconstruct
from erti.inference.settings import ReconstructionSettings
from erti.simulate import builtin_scenes, load_scene, simulate


def _variant(text: str) -> tuple[str, dict]:
    """``NAME:KEY=VALUE,KEY=VALUE`` -> (name, setting changes)."""
    name, _, items = text.partition(":")
    if not name or not items:
        raise argparse.ArgumentTypeError(f"expected NAME:KEY=VALUE[,KEY=VALUE], got {text!r}")
    return name, parse_set(items.split(","))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(builtin_scenes()))
    parser.add_argument("--seeds", type=seed_list, default=[0, 1, 2])
    parser.add_argument("--variant", type=_variant, action="append", default=[])
    args = parser.parse_args(argv)
    variants = [("default", {}), *args.variant]
    for name in args.scenes.split(","):
        scene, acquisition = load_scene(name)
        meas = simulate(scene, acquisition, rng=0)
        for label, changes in variants:
            settings = ReconstructionSettings.from_mapping(changes, source="--variant")
            for seed in args.seeds:
                r = reconstruct(meas, settings, seed=seed)
                a = evaluate(r, scene, tolerance_m=0.1)
                found = int(np.sum(np.abs(a.range_errors_m[np.isfinite(a.range_errors_m)]) <= 0.1))
                print(
                    f"{name:11s} {label:12s} seed {seed}: {found} wedges recovered "
                    f"({a.recovered_fraction:.3f}), spurious {a.spurious_fraction:.3f}, "
                    f"ceiling {r.ceiling.height_m:.3f} m, "
                    f"chi2/dof {r.diagnostics['fit']['chi2_per_dof']:.4f}",
                    flush=True,
                )


if __name__ == "__main__":
    run_study(main)
