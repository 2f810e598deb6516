"""``erti info``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``info`` subcommand (placeholder until implemented)."""
