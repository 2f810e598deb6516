"""``erti report``: one self-contained HTML report of a reconstruction."""

from __future__ import annotations


def register(subparsers) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser(
        "report",
        help="write a self-contained interactive HTML report of a reconstruction",
    )
    p.add_argument("result", metavar="RESULT.json", help="reconstruction (or reference .mat)")
    p.add_argument(
        "--measurement",
        metavar="FILE",
        help="the measurement (default: the result's input file, if readable)",
    )
    p.add_argument("-o", "--output", metavar="REPORT.html", required=True)
    p.set_defaults(handler=run)


def run(args) -> int:
    """Load, render the report, write it atomically."""
    from erti.cli._inputs import load_measurement, load_result
    from erti.report import write_report

    result = load_result(args.result)
    measurement = load_measurement(result, args.result, args.measurement)
    write_report(result, measurement, args.output)
    extra = "" if measurement is None else f" with {measurement.provenance.source}"
    print(f"{args.output}: report of {len(result.facets)} facets{extra}")
    return 0
