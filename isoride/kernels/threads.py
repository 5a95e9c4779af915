"""How many threads the batched routes use: never more than the cores this process may run on."""
from __future__ import annotations

import numbers
import os

from ..core.errors import InputError

__all__ = ["available_cores", "default_threads", "resolve_threads"]


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_threads() -> int:
    """``$ISORIDE_THREADS`` (clamped to :func:`available_cores`), else every available core.

    Raises
    ------
    InputError
        Where ``$ISORIDE_THREADS`` is not a positive integer.
    """
    env = os.environ.get("ISORIDE_THREADS")
    if env is None or not env.strip():
        return available_cores()
    try:
        value = int(env)
    except ValueError:
        raise InputError(f"ISORIDE_THREADS must be a positive integer, got {env!r}") from None
    if value < 1:
        raise InputError(f"ISORIDE_THREADS must be a positive integer, got {env!r}")
    return min(value, available_cores())


def resolve_threads(threads=None) -> int:
    """The thread count to use for a ``threads=`` argument.

    Parameters
    ----------
    threads : int or None
        ``None`` for :func:`default_threads`; else a positive integer, clamped to the
        available cores (more threads than cores only oversubscribe them).

    Returns
    -------
    int
        Between 1 and :func:`available_cores`.

    Raises
    ------
    InputError
        For anything but ``None`` or a positive integer (``0``, ``-1``, ``2.5``, ``True``, "4").
    """
    if threads is None:
        return default_threads()
    if isinstance(threads, bool) or not isinstance(threads, numbers.Integral):
        raise InputError(f"threads must be a positive integer or None, got {threads!r}")
    if threads < 1:
        raise InputError(f"threads must be a positive integer or None, got {threads!r}")
    return min(int(threads), available_cores())
