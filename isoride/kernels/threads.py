"""How many threads the batched routes use."""
from __future__ import annotations

import os

from ..core.errors import InputError

__all__ = ["default_threads"]


def default_threads() -> int:
    """``$ISORIDE_THREADS``, else every core."""
    env = os.environ.get("ISORIDE_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise InputError(f"ISORIDE_THREADS must be an integer, got {env!r}") from None
    return os.cpu_count() or 1
