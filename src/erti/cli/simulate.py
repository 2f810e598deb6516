"""``erti simulate``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand (placeholder until implemented)."""
