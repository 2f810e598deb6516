"""``erti convert IN -o OUT --to tal|erti``: a measurement in another file format."""

from __future__ import annotations

import argparse
from pathlib import Path

from erti.cli._inputs import path_arg
from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``convert`` subcommand."""
    p = subparsers.add_parser(
        "convert",
        help="write a measurement as a tal capture (HDF5_TAL) or as erti HDF5",
        description=(
            "Convert a measurement (2020 .mat, erti HDF5, erti2020:NAME, or a tal capture of "
            "an ERTI geometry) to tal's HDF5 capture format (--to tal, readable by "
            "tal.io.read_capture) or to erti's HDF5 format (--to erti). See docs/batch.md."
        ),
    )
    p.add_argument("input", metavar="IN", help="measurement file or dataset name")
    p.add_argument(
        "-o", "--output", metavar="OUT", required=True, type=path_arg, help="file to write"
    )
    p.add_argument("--to", choices=("tal", "erti"), required=True, help="output format")
    p.add_argument(
        "--spot-arc-radius-m",
        type=float,
        default=None,
        help="radius of the spot arc written to tal's laser_grid_xyz (default 0.015 m)",
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``erti convert``; returns the exit status."""
    from erti import datasets
    from erti.cli._inputs import check_outputs
    from erti.io import tal

    path = args.input
    check_outputs({"-o": args.output}, inputs=[path])
    if not datasets.is_dataset_name(path) and Path(path).is_file() and tal.is_tal_capture(path):
        meas = tal.read_tal(path)
    else:
        from erti.io.read import read_measurement

        meas = read_measurement(path)
    if args.to == "tal":
        radius = args.spot_arc_radius_m  # 0 is refused by write_tal, not taken as unset
        if radius is None:
            radius = tal.DEFAULT_SPOT_ARC_RADIUS_M
        tal.write_tal(meas, args.output, spot_arc_radius_m=radius)
    else:
        if args.spot_arc_radius_m is not None:
            raise ErtiError("--spot-arc-radius-m applies only to --to tal")
        from erti.io.hdf5 import write_measurement

        write_measurement(meas, args.output)
    print(
        f"{args.input} -> {args.output} ({args.to}; {meas.num_spots} spots, {meas.num_bins} bins)"
    )
    return 0
