"""The command line's error for bad input (every subcommand's modules raise it; flexswim.clients.cli.main
reports it in one line with exit code 2)."""

from __future__ import annotations


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit code 2."""
