"""Command line entry point `biped-balance` (placeholder until the subcommands land)."""

import sys


def main(argv: list[str] | None = None) -> int:
    """Run the command line."""
    print('biped-balance: no subcommands yet', file=sys.stderr)
    return 2
