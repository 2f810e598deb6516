"""``erti export``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``export`` subcommand (placeholder until implemented)."""
