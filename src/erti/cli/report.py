"""``erti report``: one self-contained HTML report of a reconstruction."""

from __future__ import annotations

from erti.cli._inputs import path_arg


def register(subparsers) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser(
        "report",
        help="write a self-contained interactive HTML report of a reconstruction",
        description="Write one self-contained HTML file (no network needed to view it): "
        "the room in 3D (rotate, hover a facet for its numbers), the plan view, the fit "
        "wedge by wedge and the measurement (when the measurement is found), the facet "
        "table with posterior standard deviations, settings and diagnostics.",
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
        metavar="REPORT.html",
        required=True,
        type=path_arg,
        help="the HTML file to write",
    )
    p.set_defaults(handler=run)


def run(args) -> int:
    """Load, render the report, write it atomically."""
    from erti.cli._inputs import check_outputs, load_measurement, load_result
    from erti.report import write_report

    check_outputs({"-o": args.output}, inputs=[args.result, args.measurement])
    result = load_result(args.result)
    measurement = load_measurement(result, args.result, args.measurement)
    write_report(result, measurement, args.output)
    extra = "" if measurement is None else f" with {measurement.provenance.source}"
    print(f"{args.output}: report of {len(result.facets)} facets{extra}")
    return 0
