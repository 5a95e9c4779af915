"""Analysis subcommands of the CLI (modal, frf, psd, time, compare, report)."""
from __future__ import annotations

__all__ = ["register"]


def register(command, with_config):
    """Add the analysis subcommands to the parser."""
