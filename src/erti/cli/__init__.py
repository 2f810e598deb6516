"""The ``erti`` command: thin subcommands over the library.

Each subcommand lives in its own module with a ``register(subparsers)`` function that
adds its parser and sets ``handler``: a function taking the parsed arguments and
returning an exit status. User errors (:class:`erti.ErtiError`) and command-line
mistakes become one line on stderr (a line break in a message, from a file name say, is
written as ``\\n``) and exit status 2, never a traceback. A closed
standard output (``erti info FILE | head -1``) ends the command quietly with status 141,
like any tool killed by SIGPIPE.
"""

from __future__ import annotations

import argparse
import os
import sys

from erti._version import __version__
from erti.errors import ErtiError

from . import (
    batch,
    convert,
    data,
    demo,
    export,
    info,
    live,
    plot,
    reconstruct,
    report,
    simulate,
)

_COMMANDS = (info, simulate, reconstruct, plot, report, export, demo, live, batch, convert, data)


def one_line(text: str) -> str:
    """``text`` on one line: line breaks (a file name or a stored name may hold them)
    written as ``\\n``, ``\\r``, so that an error is always one line."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (``erti: error: ...``)."""

    def error(self, message: str):
        where = "" if self.prog == "erti" else f"{self.prog}: "
        text = one_line(f"{where}{message}")
        print(f"erti: error: {text} (see {self.prog} --help)", file=sys.stderr)
        self.exit(2)


def _own_parsers(parser: argparse.ArgumentParser) -> None:
    """Let every (sub)command's namespace carry its parser (``_parser``), so that the
    arguments it does not know are refused by it, with its own help to look at."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                sub.set_defaults(_parser=sub)
                _own_parsers(sub)


def build_parser() -> argparse.ArgumentParser:
    """The top-level argument parser with every subcommand."""
    parser = _Parser(
        prog="erti",
        description="Edge-resolved transient imaging: see the hidden room around a corner.",
        epilog="Every command keeps within a memory budget of 4 GiB "
        "(ERTI_MEMORY_BUDGET_GIB=N changes it) and refuses larger inputs up front.",
    )
    parser.add_argument("--version", action="version", version=f"erti {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _COMMANDS:
        module.register(sub)
    _own_parsers(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``erti`` console script; returns the exit status."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        getattr(args, "_parser", parser).error(f"unrecognized arguments: {' '.join(extra)}")
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 0
    try:
        status = int(handler(args) or 0)
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        _silence_stdout()
        return 141
    except ErtiError as exc:
        print(f"erti: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("erti: interrupted", file=sys.stderr)
        return 130


def _silence_stdout() -> None:
    """Point standard output at /dev/null so the interpreter's final flush cannot fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # not a real file (tests' StringIO)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
