"""``erti plot``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``plot`` subcommand (placeholder until implemented)."""
