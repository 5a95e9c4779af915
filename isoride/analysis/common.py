"""Shared by the analyses: argument handling (parameter batches, kinds, unsolvable sets), the
motion of a point of the sprung body (or of any body of the mechanism) and the value of a
mechanism's point coordinate."""
from __future__ import annotations

import re

import numpy as np

from ..core.errors import InputError
from ..core.mechanism import FRAME, standard_mechanism
from ..kernels.system import LinearSystem

__all__ = ["KINDS", "DEFAULT_KIND", "check_kind", "one_set", "batch_params", "systems_at", "require_finite", "POINT_AXES", "point_map",
           "body_point_map", "point_motion", "map_motion", "length_value"]

KINDS = ("displacement", "acceleration")
DEFAULT_KIND = "displacement"


def one_set(values, ndim: int, what: str) -> None:
    """Refuse ``what`` (a CSV, a table, a plot) of a batch result: ``values`` has ``ndim`` axes for
    one parameter set, one more (the batch) for several."""
    if np.ndim(values) > ndim:
        raise InputError(f"{what} one parameter set: this result holds a batch of {np.shape(values)[0]}; "
                         "index its arrays for one set")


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


def systems_at(model_or_system, p, batched: bool, route: str) -> list:
    """One :class:`LinearSystem` per parameter set of ``p`` (from :func:`batch_params`), its
    matrices assembled by the kernel that ``route`` names (a checked route).

    A single set on ``route="auto"`` is assembled by the NumPy kernel, as
    :meth:`isoride.Model.system` does; a LinearSystem's matrices are given, so it takes
    ``route="auto"`` only.
    """
    if isinstance(model_or_system, LinearSystem):
        if route != "auto":
            raise InputError(f"route {route!r} picks the kernel that assembles a Model's matrices; a "
                             "LinearSystem's are given (route 'auto')")
        return [model_or_system]
    m = model_or_system
    if not batched and route == "auto":
        return [m.system(p)]
    sets = p if batched else (m.parameter_vector() if p is None else p)[None]
    mats = m.matrices(sets, route=route)
    ip = m.parameter_names.index("p")
    return [LinearSystem(*(x[b] for x in mats), dofs=m.dofs, wheelbase=float(sets[b, ip]), dof_units=m.dof_units,
                         dof_descriptions=m.dof_descriptions, name=m.name, mounts=m.mount_axes(sets[b]))
            for b in range(sets.shape[0])]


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


POINT_AXES = ("vertical", "fore-aft", "pitch")
# The sprung body: its DOFs are the same in every topology (a config adds points to it, never
# motions).
_FRAME = standard_mechanism("paper", True, 1).body(FRAME)


def point_map(dofs, point) -> np.ndarray:
    """The motion of a point of the sprung body as a linear map of the DOFs' (small rotations).

    Parameters
    ----------
    dofs : sequence of str
        The model's DOF names; the sprung body (:data:`~isoride.core.mechanism.FRAME`) moves by
        its own DOFs, named by their motion in the mechanism (bounce up, m; pitch nose up, rad).
    point : (float, float)
        (x, y) of the point from the sprung CoM, forward and up, m.

    Returns
    -------
    ndarray, shape (3, n)
        Rows :data:`POINT_AXES`: vertical v + x phi (m), fore-aft u - y phi (m), pitch phi
        (rad), per unit of each DOF, with u, v, phi the body's fore-aft, bounce and pitch (a
        motion it lacks is zero); the same map takes velocities and accelerations. On
        accelerations these are the generated outputs ``<point>_ay``, ``<point>_ax`` and the
        pitch DOF's ``_acc`` (tested equal).
    """
    return body_point_map(_FRAME, dofs, point)


def body_point_map(body, dofs, point) -> np.ndarray:
    """:func:`point_map` for a point (x, y), m from its CoM, of any free body of a mechanism
    (a :class:`~isoride.core.mechanism.Body` whose DOFs are among ``dofs``)."""
    dofs = tuple(dofs)
    x, y = (float(v) for v in point)
    A = np.zeros((len(POINT_AXES), len(dofs)))
    # (row, coefficient) of each motion of the body: vertical, fore-aft, pitch.
    rows = {"x": ((1, 1.0),), "y": ((0, 1.0),), "rotation": ((0, x), (1, -y), (2, 1.0))}
    for dof in body.dofs:
        for row, coefficient in rows[dof.motion]:
            A[row, dofs.index(dof.name)] += coefficient
    return A


_TERM = r"(?:[A-Za-z_][A-Za-z0-9_]*|[0-9.]+)"
_SUM = re.compile(rf"\s*[+-]?\s*{_TERM}(?:\s*[+-]\s*{_TERM})*\s*")


def length_value(expression: str, values) -> float:
    """The value (m) of a mechanism's point coordinate, a sum of parameter names and numbers
    (``"p - b"``, ``"d_x + iso1_x"``), from the parameter ``values`` {name: SI value}."""
    if not _SUM.fullmatch(expression):
        raise ValueError(f"not a sum of parameters: {expression!r}")
    total = 0.0
    for sign, term in re.findall(rf"([+-]?)\s*({_TERM})", expression):
        value = float(term) if term[0].isdigit() or term[0] == "." else float(values[term])
        total = total - value if sign == "-" else total + value
    return total


def point_motion(dofs, point, X) -> dict:
    """``{axis: motion}`` of a sprung-body point (:func:`point_map`) from the DOFs' motion ``X``
    (..., n): displacements, velocities or accelerations, as time histories or FRFs; each value
    has the shape of ``X`` without its last axis. Only the DOFs the point moves with enter."""
    return map_motion(point_map(dofs, point), X)


def map_motion(A, X) -> dict:
    """``{axis: A[row] . X}`` for the rows :data:`POINT_AXES` of a map ``A`` (3, n) over the DOFs'
    motion ``X`` (..., n); only the DOFs a row has a coefficient for enter."""
    X = np.asarray(X)
    out = {}
    for axis, row in zip(POINT_AXES, A):
        out[axis] = sum((X[..., j] * row[j] for j in np.flatnonzero(row)), np.zeros_like(X[..., 0]))
    return out


SMALL_ANGLE = 0.1     # rad: the rotations past which a result is outside the small-angle model


def beyond_small_angles(dofs, dof_units, displacement, limit=SMALL_ANGLE) -> tuple:
    """The rotations (DOF name, largest |angle| rad) of ``displacement`` (..., n) that pass
    ``limit`` rad: the model is linear in them (sin a = a, cos a = 1), which errs by a^2 / 6 and
    a^2 / 2 (0.17 % and 0.5 % at 0.1 rad), so a motion beyond it is outside the model."""
    d = np.asarray(displacement)
    peak = np.abs(d.reshape(-1, d.shape[-1])).max(axis=0) if d.size else np.zeros(len(dofs))
    return tuple((dof, float(p)) for dof, unit, p in zip(dofs, dof_units, peak) if unit == "rad" and p > limit)


def small_angle_notes(dofs, dof_units, displacement) -> list:
    """One note per rotation of :func:`beyond_small_angles`."""
    return [f"{dof} reaches {angle:.3g} rad ({np.degrees(angle):.3g} deg), beyond the small-angle model's "
            f"{SMALL_ANGLE:g} rad: the result is outside the model"
            for dof, angle in beyond_small_angles(dofs, dof_units, displacement)]
