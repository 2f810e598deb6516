"""``erti data fetch|list|path``: the 2020 measurements by name, checked by SHA-256."""

from __future__ import annotations

import argparse
import sys

from erti.errors import ErtiError


def register(subparsers) -> None:
    """Add the ``data`` subcommand and its three actions."""
    p = subparsers.add_parser(
        "data",
        help="fetch, list and locate the 2020 measurements by name (erti2020:staircase_30s)",
        description=(
            "The 2020 measurements by name. A name resolves to $ERTI_DATA (or the checkout's "
            "../shared/data/erti2020) if the file is there with the right SHA-256, else to the "
            "download cache ($ERTI_DATA_CACHE), fetched from the authors' repository "
            "($ERTI_DATA_URL overrides the address). See docs/batch.md."
        ),
    )
    sub = p.add_subparsers(dest="data_command", metavar="ACTION")
    f = sub.add_parser("fetch", help="download into the cache, checking SHA-256")
    f.add_argument("names", nargs="*", metavar="NAME", help="dataset names (default: all)")
    f.add_argument("--quiet", action="store_true", help="no progress output")
    f.set_defaults(handler=_fetch)
    ls = sub.add_parser("list", help="every dataset and where it is (local, cached, missing)")
    ls.set_defaults(handler=_list)
    pa = sub.add_parser("path", help="print a local path of a dataset (downloading it if needed)")
    pa.add_argument("name", metavar="NAME")
    pa.set_defaults(handler=_path)
    p.set_defaults(handler=lambda args: (p.print_help(), 0)[1])


def _names(args: argparse.Namespace) -> list[str]:
    from erti import datasets

    if not args.names:
        return datasets.dataset_names()
    out = []
    for name in args.names:
        if any(ch in name for ch in "*?["):
            found = datasets.expand_names(name)
            if not found:
                raise ErtiError(f"no dataset matches {name!r} (see erti data list)")
            out += found
        else:
            datasets.status(name)  # unknown names fail before any download
            out.append(name)
    return list(dict.fromkeys(out))


def _fetch(args: argparse.Namespace) -> int:
    from erti import datasets

    names = _names(args)
    for i, name in enumerate(names, 1):
        before = datasets.status(name)
        path = datasets.fetch(name, progressbar=not args.quiet and sys.stderr.isatty())
        if not args.quiet:
            verb = "already cached" if before.state == "cached" else "downloaded"
            print(f"[{i}/{len(names)}] {name}: {verb}, SHA-256 ok -> {path}")
    return 0


def _list(args: argparse.Namespace) -> int:
    from erti import datasets

    print(f"cache: {datasets.cache_dir()}")
    for name in datasets.dataset_names():
        s = datasets.status(name)
        where = "" if s.path is None else f"  {s.path}"
        print(f"{s.name:<36} {s.state:<8}{where}")
    return 0


def _path(args: argparse.Namespace) -> int:
    from erti import datasets

    print(datasets.resolve(args.name))
    return 0
