"""Map quality and time of each preset on the simulated scenes, and fast-preset wall time.

For every built-in scene (``erti simulate``: empty_room, staircase, cylinder, l_room;
Poisson seed 0, the scene's own acquisition) and every preset asked for, reconstructs
with chain seed 0 and prints the accuracy against the ground truth
(:func:`erti.evaluate.evaluate`, 10 cm tolerance: fraction of wedges whose nearest
surface has a facet, fraction of facets near no true surface), the ceiling error, the
facet count, and the time (wall; ``idle``: the estimate for an idle machine from CPU
seconds, see ``benchmarks/convergence.py``).

``--staircase-file`` also times the real ``staircase_30s.mat`` (``--repeats`` warm runs
after one warm-up) per preset.

Run: ``.venv/bin/python benchmarks/presets.py [--presets default,fast] [--staircase-file]``.
Prints only; never asserts on time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO_ROOT.parent / "shared" / "data" / "erti2020"


def _idle(res) -> float:
    tm = res.timing
    return tm["initialisation_cpu_s"] + sum(tm["levels_cpu_s"]) + tm["summary_cpu_s"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", default="default,fast")
    parser.add_argument("--scenes", default="empty_room,staircase,cylinder,l_room")
    parser.add_argument("--staircase-file", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args(argv)

    from erti.evaluate import evaluate
    from erti.inference.run import reconstruct
    from erti.inference.settings import preset_settings
    from erti.io.read import read_measurement
    from erti.simulate import load_scene, simulate
    from erti.steps import step_heights

    presets = args.presets.split(",")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {os.cpu_count()} cores, load average {load:.1f} (shared machine)")
    print(
        f"{'scene':12s} {'preset':8s} {'recovered':>9s} {'spurious':>8s} {'ceil err':>8s} "
        f"{'facets':>6s} {'wall':>6s} {'idle':>5s}"
    )
    for name in args.scenes.split(","):
        scene, acquisition = load_scene(name)
        meas = simulate(scene, acquisition, rng=0)
        for preset in presets:
            s = preset_settings(preset)
            t = time.perf_counter()
            res = reconstruct(meas, s, seed=0)
            wall = time.perf_counter() - t
            acc = evaluate(res, scene, tolerance_m=0.1)
            err = res.ceiling.height_m - scene.ceiling.height_m
            print(
                f"{name:12s} {preset:8s} {acc.recovered_fraction:9.2f} "
                f"{acc.spurious_fraction:8.2f} {err:+8.3f} {len(res.facets):6d} {wall:6.1f} "
                f"{_idle(res):5.2f}",
                flush=True,
            )
    if args.staircase_file:
        path = args.data / "staircase_30s.mat"
        if not path.is_file():
            print(f"error: {path}: no such file", file=sys.stderr)
            return 2
        meas = read_measurement(path)
        for preset in presets:
            s = preset_settings(preset)
            reconstruct(meas, s, seed=0)  # warm-up
            walls, idles = [], []
            for _ in range(args.repeats):
                t = time.perf_counter()
                res = reconstruct(meas, s, seed=0)
                walls.append(time.perf_counter() - t)
                idles.append(_idle(res))
            tm = res.timing
            print(
                f"staircase_30s {preset}: wall median {statistics.median(walls):.2f} s "
                f"(min {min(walls):.2f}); idle estimate {statistics.median(idles):.2f} s "
                f"(init {tm['initialisation_cpu_s']:.2f}, levels "
                f"{'+'.join(f'{x:.2f}' for x in tm['levels_cpu_s'])}, summary "
                f"{tm['summary_cpu_s']:.2f} CPU s); {len(res.facets)} facets, ceiling "
                f"{res.ceiling.height_m:.2f} m; steps (true 30/60/90 cm): "
                + ", ".join(f"{100 * st.height_m:.0f} cm" for st in step_heights(res)),
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
