"""``erti batch MANIFEST -o DIR``: many reconstructions at once on Dask distributed."""

from __future__ import annotations

import argparse
import sys

from erti.cli._inputs import count_type, path_arg
from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``batch`` subcommand."""
    p = subparsers.add_parser(
        "batch",
        help="run every input x seed x setting of a YAML manifest on Dask, with a summary table",
        description=(
            "Reconstruct every input x seed x sweep point of a YAML manifest (inputs: paths, "
            "globs or erti2020:NAME; seeds; settings as in --config; sweep: a settings grid) "
            "on Dask distributed: a LocalCluster on this machine, or a running cluster with "
            "--scheduler. Writes DIR/runs/<stem>.s<seed>[.<tag>].json and DIR/summary.parquet "
            "and DIR/summary.csv. Finished runs are kept and skipped next time. "
            "See docs/batch.md."
        ),
    )
    p.add_argument("manifest", metavar="MANIFEST", help="YAML manifest")
    p.add_argument(
        "-o", "--output", metavar="DIR", required=True, type=path_arg, help="batch folder"
    )
    p.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="address of a running Dask scheduler (default: a LocalCluster here)",
    )
    p.add_argument(
        "--workers",
        type=count_type,
        default=None,
        help="LocalCluster worker processes (default: cores // chains, at least 1)",
    )
    p.add_argument("--force", action="store_true", help="redo runs whose output exists")
    p.add_argument("--quiet", action="store_true", help="no progress bar or messages")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Handle ``erti batch``; returns the exit status (0 even if some runs failed)."""
    from erti.batch import run_batch

    if args.workers is not None and args.workers < 1:
        raise ErtiError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ErtiError("--workers sizes a LocalCluster; with --scheduler start workers there")

    def say(message: str) -> None:
        if not args.quiet:
            print(f"erti: {message}", file=sys.stderr)

    result = run_batch(
        args.manifest,
        args.output,
        scheduler=args.scheduler,
        n_workers=args.workers,
        force=args.force,
        progress=not args.quiet and sys.stderr.isatty(),
        log=say,
    )
    ok = sum(1 for r in result.records if r.status == "ok")
    print(
        f"runs:     {len(result.records)} ({ok} ok, {result.num_failed} failed; "
        f"{result.num_ran} run now, {result.num_resumed} kept from before)"
    )
    for r in result.records:
        if r.status != "ok":
            print(
                f"failed:   {r.input} seed {r.seed}{' ' + r.sweep if r.sweep else ''}: {r.status}"
            )
    print(f"summary:  {result.summary_parquet}  {result.summary_csv}")
    return 0
