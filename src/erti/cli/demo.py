"""``erti demo``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``demo`` subcommand (placeholder until implemented)."""
