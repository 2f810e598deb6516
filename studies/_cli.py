"""Command-line helpers shared by the studies."""

from __future__ import annotations

import yaml

from erti.errors import ErtiError
from erti.inference.settings import ReconstructionSettings


def parse_set(items: list[str]) -> dict:
    """``--set KEY=VALUE`` items (values in YAML, so JSON too) as a dict of setting changes,
    each checked like a settings file's (an unknown key or impossible value exits with one
    ``error:`` line)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"error: --set {item!r}: expected KEY=VALUE")
        out[key] = yaml.safe_load(value)
    try:
        ReconstructionSettings.from_mapping(out, source="--set")
    except ErtiError as exc:
        raise SystemExit(f"error: {exc}") from None
    return out
