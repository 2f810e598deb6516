"""Command-line helpers shared by the studies."""

from __future__ import annotations

import argparse

from erti.errors import ErtiError
from erti.inference.settings import setting_changes


def parse_set(items: list[str]) -> dict:
    """``--set KEY=VALUE`` items as a dict of setting changes
    (:func:`erti.inference.settings.setting_changes`); a bad item exits with one
    ``error:`` line."""
    try:
        return setting_changes(items)
    except ErtiError as exc:
        raise SystemExit(f"error: {exc}") from None


def file_study_parser(doc: str, default_files: list[str]) -> argparse.ArgumentParser:
    """The parser of a study run per data file: ``FILES...`` (default ``default_files``)
    and ``--seed`` (the chain seed, default 0); the description is ``doc``'s first line."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("files", nargs="*", default=list(default_files))
    parser.add_argument("--seed", type=int, default=0)
    return parser


def seed_list(text: str) -> list[int]:
    """A ``--seeds`` value: comma-separated non-negative integers (an argparse ``type``)."""
    try:
        seeds = [int(s) for s in text.split(",")]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"expected comma-separated seeds >= 0, got {text!r}")
    return seeds


def run_study(main) -> None:
    """Run a study's ``main()``; an :class:`ErtiError` (a missing or unreadable data
    file, say) exits with its one ``error:`` line."""
    try:
        main()
    except ErtiError as exc:
        raise SystemExit(f"error: {exc}") from None
