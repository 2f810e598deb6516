"""``erti report``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``report`` subcommand (placeholder until implemented)."""
