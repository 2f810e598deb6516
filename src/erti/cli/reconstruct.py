"""``erti reconstruct``: not implemented yet."""


def register(subparsers) -> None:
    """Add the ``reconstruct`` subcommand (placeholder until implemented)."""
