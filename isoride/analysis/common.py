"""Argument handling shared by the analyses: parameter batches, kinds, unsolvable sets."""
from __future__ import annotations

import numpy as np

from ..core.errors import InputError
from ..kernels.system import LinearSystem

__all__ = ["KINDS", "DEFAULT_KIND", "check_kind", "batch_params", "require_finite"]

KINDS = ("displacement", "acceleration")
DEFAULT_KIND = "displacement"


def check_kind(kind) -> str:
    if not isinstance(kind, str) or kind not in KINDS:
        raise InputError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    return kind


def batch_params(model_or_system, params):
    """``(params, batched)``: the checked array ((P,) or (B, P)) or None, and whether it is a batch."""
    if isinstance(model_or_system, LinearSystem):
        if params is not None:
            raise InputError("params only apply to a Model, not to a LinearSystem")
        return None, False
    if not callable(getattr(model_or_system, "check_params", None)):
        raise InputError(f"expected an isoride Model or LinearSystem, got {type(model_or_system).__name__}")
    if params is None:
        return None, False
    p = model_or_system.check_params(params)
    return p, p.ndim == 2


def require_finite(values, what: str, batched: bool) -> None:
    """Raise if any result is NaN or infinite, naming the first parameter set that gave it.

    A set whose dynamic stiffness is singular at a grid frequency (or whose values are
    unphysical) cannot be solved; this fails the whole call, the same way on every route and
    thread count.
    """
    v = np.asarray(values)
    bad = ~np.isfinite(v)
    if not bad.any():
        return
    if batched:
        b = int(np.flatnonzero(bad.reshape(v.shape[0], -1).any(1))[0])
        raise InputError(f"parameter set {b} cannot be solved: its {what} is not finite "
                         "(singular dynamic stiffness at a grid frequency, or unphysical values)")
    raise InputError(f"the {what} is not finite (singular dynamic stiffness at a grid frequency, "
                     "or unphysical values)")
