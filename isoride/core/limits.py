"""Refuse requests that would need more memory than the machine has, before allocating."""
from __future__ import annotations

import os

from .errors import InputError

__all__ = ["available_memory", "check_allocation"]


def available_memory() -> int:
    """Bytes of physical memory (``$ISORIDE_MAX_BYTES`` overrides, for tests and shared hosts)."""
    env = os.environ.get("ISORIDE_MAX_BYTES")
    if env:
        try:
            return int(env)
        except ValueError:
            raise InputError(f"ISORIDE_MAX_BYTES must be an integer number of bytes, got {env!r}") from None
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 34


def check_allocation(nbytes: float, what: str) -> None:
    """Raise :class:`InputError` if ``nbytes`` exceed half the machine's memory.

    Parameters
    ----------
    nbytes : float
        The size the request would allocate, in bytes.
    what : str
        What is being allocated, for the message (e.g. "the time response (200001 steps)").
    """
    limit = available_memory() // 2
    if not nbytes <= limit:   # also refuses NaN
        raise InputError(f"{what} would need {_size(nbytes)}, more than half this machine's memory "
                         f"({_size(limit)}): ask for fewer points")


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"
