"""``erti plot``: the figures of a reconstruction (and of its measurement)."""

from __future__ import annotations

from pathlib import Path

from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``plot`` subcommand."""
    p = subparsers.add_parser(
        "plot",
        help="draw a reconstruction: 3D scene, plan view, fit, measurement",
        description="Write scene_3d.png, plan_view.png and, with a measurement, fit.png "
        "and measurement.png into DIR.",
    )
    p.add_argument("result", metavar="RESULT.json", help="reconstruction (or reference .mat)")
    p.add_argument(
        "--measurement",
        metavar="FILE",
        help="the measurement (default: the result's input file, if readable)",
    )
    p.add_argument("-o", "--output", metavar="DIR", required=True, help="output folder")
    p.add_argument("--svg", action="store_true", help="also write SVG versions")
    p.set_defaults(handler=run)


def run(args) -> int:
    """Render every figure first, then write them (atomically) into the folder."""
    from erti import plotting
    from erti.cli._inputs import load_measurement, load_result

    result = load_result(args.result)
    measurement = load_measurement(result, args.result, args.measurement)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise ErtiError(f"{out}: exists and is not a folder")
    figures = plotting.standard_figures(result, measurement)
    formats = ("png", "svg") if args.svg else ("png",)
    written = plotting.write_figures(figures, out, formats=formats)
    print(f"{out}: wrote {', '.join(p.name for p in written)}")
    return 0
