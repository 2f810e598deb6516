"""The ``erti`` command: thin subcommands over the library.

Each subcommand lives in its own module with a ``register(subparsers)`` function that
adds its parser and sets ``handler``: a function taking the parsed arguments and
returning an exit status. User errors (:class:`erti.ErtiError`) become one line on
stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys

from erti import __version__
from erti.errors import ErtiError

from . import batch, convert, data, demo, export, info, plot, reconstruct, report, simulate

_COMMANDS = (info, simulate, reconstruct, plot, report, export, demo)
_COMMANDS += (batch, convert, data)


def build_parser() -> argparse.ArgumentParser:
    """The top-level argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="erti",
        description="Edge-resolved transient imaging: see the hidden room around a corner.",
    )
    parser.add_argument("--version", action="version", version=f"erti {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _COMMANDS:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``erti`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 0
    try:
        return int(handler(args) or 0)
    except ErtiError as exc:
        print(f"erti: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("erti: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
