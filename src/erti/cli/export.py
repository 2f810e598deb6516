"""``erti export``: a reconstruction as a mesh (PLY/OBJ/GLB) or an occupancy grid."""

from __future__ import annotations

from erti.cli._inputs import path_arg

#: Occupancy cell size (m) when --cell-size-m is not given.
DEFAULT_CELL_SIZE_M = 0.05


def register(subparsers) -> None:
    """Add the ``export`` subcommand."""
    p = subparsers.add_parser(
        "export",
        help="export a reconstruction as a mesh (.ply/.obj/.glb) or a plan grid (.npz/.png)",
        description="The format follows the output's extension: .ply, .obj, .glb (facets "
        "as vertical quads, two triangles each, and the ceiling) or .npz, .png (2D "
        "occupancy grid of the plan view).",
    )
    p.add_argument("result", metavar="RESULT.json", help="reconstruction (or reference .mat)")
    p.add_argument(
        "-o",
        "--output",
        type=path_arg,
        metavar="FILE",
        required=True,
        help="file to write; its extension chooses the format (.ply .obj .glb .npz .png)",
    )
    p.add_argument(
        "--cell-size-m",
        type=float,
        default=None,
        help=f"occupancy cell size (m, default {DEFAULT_CELL_SIZE_M:g}; .npz and .png only)",
    )
    p.add_argument(
        "--weighted",
        action="store_true",
        help="occupancy cells hold the facets' existence probability instead of 1 (.npz and "
        ".png only)",
    )
    p.add_argument("--binary", action="store_true", help="binary PLY instead of ASCII")
    p.set_defaults(handler=run)


def run(args) -> int:
    """Check the format, load, export."""
    from pathlib import Path

    from erti.cli._inputs import check_outputs, load_result
    from erti.errors import ErtiError
    from erti.export import GRID_FORMATS, MESH_FORMATS, export_result

    suffix = Path(args.output).suffix.lower()
    if suffix not in MESH_FORMATS + GRID_FORMATS:
        known = ", ".join(MESH_FORMATS + GRID_FORMATS)
        raise ErtiError(
            f"{args.output}: unknown export format {suffix or '(none)'!r} (use {known})"
        )
    # options of the other kind of output would be ignored: refuse them
    if suffix in MESH_FORMATS:
        for option, given in (("--cell-size-m", args.cell_size_m is not None),
                              ("--weighted", args.weighted)):  # fmt: skip
            if given:
                raise ErtiError(
                    f"{option} applies only to an occupancy grid (.npz, .png), not {suffix}"
                )
    if args.binary and suffix != ".ply":
        raise ErtiError(f"--binary applies only to .ply, not {suffix}")
    check_outputs({"-o": args.output}, inputs=[args.result])
    result = load_result(args.result)
    print(
        export_result(
            result,
            args.output,
            cell_size_m=DEFAULT_CELL_SIZE_M if args.cell_size_m is None else args.cell_size_m,
            weighted=args.weighted,
            binary_ply=args.binary,
        )
    )
    return 0
