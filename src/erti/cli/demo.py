"""``erti demo``: simulate a built-in scene, reconstruct it and show what was found.

The README's first command (``make demo``). Everything is written below one folder
(default ``out/demo``)::

    staircase.h5           the simulated measurement (erti HDF5, with the ground truth)
    staircase.erti.json    the reconstruction
    figures/               scene_3d.png, plan_view.png, fit.png, measurement.png
    report.html            the self-contained interactive report
    room.glb               the reconstructed room as a mesh

and a short summary compares the reconstruction with the simulated truth. Nothing
outside the package is needed (no 2020 data files).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

from erti.cli._inputs import check_outputs, count_type, path_arg, seed_type
from erti.errors import ErtiError

__all__ = ["register", "run"]

#: The figures the demo writes into figures/ (erti.plotting.standard_figures).
FIGURE_STEMS = ("scene_3d", "plan_view", "fit", "measurement")

#: A wedge's nearest facet nearer than this (m) is on a staircase step (the steps stand
#: 1.08-1.25 m from the edge, the room's walls 1.6-3 m; src/erti/scenes/staircase.yaml).
STEP_NEAR_M = 1.35

#: Heights the 2020 paper recovered for the real staircase's 30, 60 and 90 cm steps (m).
PAPER_STEP_HEIGHTS_M = (0.411, 0.543, 0.921)


def register(subparsers) -> None:
    """Add the ``demo`` subcommand."""
    p = subparsers.add_parser(
        "demo",
        help="simulate the staircase scene, reconstruct it, write figures, report and mesh",
        description=(
            "End-to-end demonstration: simulate a built-in hidden scene (default: a room "
            "with a three-step staircase), reconstruct it, compare with the truth, and "
            "write the measurement, the result, figures, an HTML report and a 3D mesh."
        ),
    )
    p.add_argument(
        "--output-dir",
        metavar="DIR",
        default="out/demo",
        type=path_arg,
        help="output folder (default out/demo)",
    )
    p.add_argument(
        "--scene",
        metavar="NAME",
        default="staircase",
        help="built-in scene (see 'erti simulate --list') or a scene file (default staircase)",
    )
    p.add_argument("--seed", type=seed_type, default=0, help="seed of photon noise and sampler (0)")
    p.add_argument(
        "--iterations",
        type=count_type,
        default=None,
        metavar="N",
        help="moves per wedge per resolution level (default: the reconstruction default)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(handler=run)


def _say(enabled: bool, message: str) -> None:
    if enabled:
        print(message, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Handle ``erti demo``; returns the exit status."""
    from erti import plotting
    from erti.cli.reconstruct import _progress_bar
    from erti.export import export_result
    from erti.inference.run import reconstruct
    from erti.inference.settings import ReconstructionSettings
    from erti.io.hdf5 import write_measurement
    from erti.io.read import read_measurement
    from erti.report import write_report
    from erti.simulate import load_scene, simulate

    if args.iterations is not None and args.iterations < 1:
        raise ErtiError(f"demo: --iterations must be a positive integer, got {args.iterations}")
    out = Path(args.output_dir)
    if out.exists() and not out.is_dir():
        raise ErtiError(f"{out}: exists and is not a folder")
    scene, acquisition = load_scene(args.scene)
    name = scene.name or Path(args.scene).stem
    if name in (".", "..") or "/" in name or os.sep in name:  # '../x' would escape out
        raise ErtiError(
            f"demo: the scene name {name!r} is not a plain file name (the demo names its "
            "files after it); give the scene another name"
        )
    settings = ReconstructionSettings()
    if args.iterations is not None:
        settings = dataclasses.replace(settings, iterations=args.iterations)
        settings.validate("--iterations")
    h5, result_path = out / f"{name}.h5", out / f"{name}.erti.json"
    report, mesh, figure_dir = out / "report.html", out / "room.glb", out / "figures"
    if out.is_dir():  # every output checked before the minutes of work, as elsewhere
        if figure_dir.exists() and not figure_dir.is_dir():
            raise ErtiError(f"{figure_dir}: exists and is not a folder")
        figures = [figure_dir / f"{s}.png" for s in FIGURE_STEMS] if figure_dir.is_dir() else []
        scene_file = [args.scene] if Path(args.scene).is_file() else []
        for path in (h5, result_path, report, mesh, *figures):
            check_outputs({"--output-dir": path}, inputs=scene_file)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ErtiError(f"{out}: cannot create the folder ({exc.strerror})") from None
    talk = not args.quiet and sys.stderr.isatty()

    t0 = time.perf_counter()
    _say(talk, f"simulating the '{name}' scene ...")
    write_measurement(simulate(scene, acquisition, rng=args.seed), h5)
    meas = read_measurement(h5)  # what any later 'erti reconstruct' of the file sees
    t1 = time.perf_counter()

    _say(talk, f"reconstructing ({settings.chains} chains) ...")
    update, close = _progress_bar(talk)
    try:
        result = reconstruct(meas, settings, seed=args.seed, progress=update)
    finally:
        close()
    # the result names its input file, found next to it by 'erti plot' and 'erti report'
    result = dataclasses.replace(result, input=h5.name)
    result.save_json(result_path)
    t2 = time.perf_counter()

    _say(talk, "writing figures, report and mesh ...")
    figures = plotting.write_figures(plotting.standard_figures(result, meas), figure_dir)
    write_report(result, meas, report)
    export_result(result, mesh)
    t3 = time.perf_counter()

    _summary(name, scene, meas, result, args.seed, [h5, result_path, report, mesh], figures)
    print(
        f"runtime:    {t3 - t0:.0f} s (simulation {t1 - t0:.1f} s, reconstruction "
        f"{t2 - t1:.1f} s, figures/report/mesh {t3 - t2:.1f} s)"
    )
    print(f"\nOpen {report} in a browser to explore the result.")
    return 0


def _summary(name, scene, meas, result, seed, files, figures) -> None:
    from erti.evaluate import evaluate
    from erti.simulate import builtin_scenes

    description = builtin_scenes().get(name, "")
    print(f"erti demo: the hidden '{name}' scene" + (f", {description}" if description else ""))
    print(
        f"simulated:  {meas.num_spots} laser spots x {meas.num_bins} bins of "
        f"{meas.bin_width_s * 1e12:.0f} ps, {meas.dwell_s:g} s per spot, "
        f"{int(meas.counts.sum()):,} photons (seed {seed})"
    )
    print(
        f"found:      {len(result.facets)} facets in {len(result.wedges)} wedges"
        + _ceiling_text(result, scene)
    )
    acc = evaluate(result, scene)
    print(
        f"vs truth:   nearest surface within 10 cm in {acc.recovered_fraction:.0%} of the "
        f"wedges; {acc.spurious_fraction:.0%} of the facets spurious"
    )
    _print_steps(name, scene, result)
    print(f"wrote:      {', '.join(str(p) for p in files)}")
    if figures:
        names = ", ".join(p.name for p in figures)
        print(f"            {figures[0].parent}/ ({names})")


def _ceiling_text(result, scene) -> str:
    c = result.ceiling
    if c is None:
        return ", no ceiling"
    text = f", ceiling at {c.height_m:.2f} m"
    if scene.ceiling is not None:
        text += f" (true {scene.ceiling.height_m:.2f} m)"
    return text


def _print_steps(name, scene, result) -> None:
    """Per true step (its wedges from the truth), the median height of the facets found
    (the median, as docs/results.md measures steps: a wedge at a step's end whose nearest
    facet is the next step does not move it)."""
    from erti.steps import step_heights, truth_step_groups

    groups = truth_step_groups(scene, result)  # true height -> wedges whose bisector hits it
    if not groups:
        return
    # each wedge's nearest facet nearer than STEP_NEAR_M, whatever its height
    steps = step_heights(
        result,
        list(groups.values()),
        min_range_m=0.0,
        max_range_m=STEP_NEAR_M,
        max_height_m=math.inf,
    )
    print(f"steps:      median height of each wedge's nearest facet within {STEP_NEAR_M} m:")
    for i, (true_m, step) in enumerate(zip(groups, steps, strict=True)):
        found = "none" if step.num_facets == 0 else f"{step.height_m * 100:.0f} cm"
        print(
            f"            step {i + 1}: true {true_m * 100:.0f} cm, found {found} "
            f"(wedges {step.wedges[0]}-{step.wedges[-1]}, {step.num_facets} with a facet)"
        )
    if name == "staircase":
        paper = ", ".join(f"{h * 100:.1f}" for h in PAPER_STEP_HEIGHTS_M)
        print(f"            (the 2020 paper, on the real staircase: {paper} cm)")
