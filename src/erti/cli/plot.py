"""``erti plot``: the figures of a reconstruction (and of its measurement)."""

from __future__ import annotations

from pathlib import Path

from erti.cli._inputs import path_arg
from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``plot`` subcommand."""
    p = subparsers.add_parser(
        "plot",
        help="draw a reconstruction: 3D scene, plan view, fit, measurement",
        description="Write scene_3d.png, plan_view.png and, with a measurement, fit.png "
        "and measurement.png into DIR (created if missing). The measurement is the one "
        "given with --measurement, else the result's recorded input if it is still there "
        "unchanged (same SHA-256); the figures that need it are skipped, and said so, "
        "when it is not found.",
    )
    p.add_argument("result", metavar="RESULT.json", help="reconstruction (or reference .mat)")
    p.add_argument(
        "--measurement",
        type=path_arg,
        metavar="FILE",
        help="the measurement (default: the result's input file, if readable)",
    )
    p.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        required=True,
        type=path_arg,
        help="output folder (created if missing)",
    )
    p.add_argument("--svg", action="store_true", help="also write SVG versions")
    p.set_defaults(handler=run)


_STEMS = ("scene_3d", "plan_view", "fit", "measurement")


def run(args) -> int:
    """Check the outputs, render every figure, then write them (atomically) into the folder."""
    import sys

    from erti import plotting
    from erti.cli._inputs import check_outputs, load_measurement, load_result

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise ErtiError(f"-o {out}: exists and is not a folder")
    formats = ("png", "svg") if args.svg else ("png",)
    if out.is_dir():
        for path in (out / f"{s}.{e}" for s in _STEMS for e in formats):
            check_outputs({"-o": path}, inputs=[args.result])  # each one, before any work
    result = load_result(args.result)
    measurement = load_measurement(result, args.result, args.measurement)
    figures = plotting.standard_figures(result, measurement)
    written = plotting.write_figures(figures, out, formats=formats)
    print(f"{out}: wrote {', '.join(p.name for p in written)}")
    skipped = [s for s in _STEMS if s not in figures]
    if skipped:
        names = ", ".join(f"{s}.{formats[0]}" for s in skipped)
        print(
            f"erti: note: skipped {names}: they need the measurement (give --measurement FILE)",
            file=sys.stderr,
        )
    return 0
