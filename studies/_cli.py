"""Command-line helpers shared by the studies."""

from __future__ import annotations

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
