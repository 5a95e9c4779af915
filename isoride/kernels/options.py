"""The routes a batched computation can take, named once for the API and the CLI."""
from __future__ import annotations

from ..core.errors import InputError

__all__ = ["ROUTES", "check_route"]

# "auto": C where it builds, else NumPy modal superposition. "c": C, modal superposition or LU
# chosen per grid and thread count; "c-lu", "c-modal": that C algorithm; "modal": NumPy modal
# superposition; "solve": one batched numpy.linalg.solve (the plain reference).
ROUTES = ("auto", "c", "c-lu", "c-modal", "modal", "solve")


def check_route(route) -> str:
    """``route`` if it is one of :data:`ROUTES`, else an :class:`InputError`."""
    if not isinstance(route, str) or route not in ROUTES:
        raise InputError(f"route must be one of {', '.join(ROUTES)}, got {route!r}")
    return route
