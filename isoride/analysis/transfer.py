"""Transfer functions between named inputs and named outputs.

Inputs u = (road_front, road_rear, engine_fx, engine_fy, engine_m) enter as

    M qdd + C qd + K q = [Khat, B] u + [Chat, 0] ud

and every output is y = Cq q + Cv qd + Ca qdd + Du u + Dud ud (generated from the
derivation, see the equations document of each topology), so that

    H(w) = (Cq + i w Cv - w^2 Ca) Z(w)^-1 ([Khat, B] + i w [Chat, 0]) + Du + i w Dud,
    Z(w) = K - w^2 M + i w C,

solved per frequency. The accelerations of named sprung-body points (``seat_ax``,
``seat_ay`` …) follow the kernel's outputs.

Routes: ``"c"`` (``"c-lu"``) is the C solver (csrc/isoride_transfer.h on the block LU of
csrc/isoride_solver.h), threaded over the batch; ``"solve"`` is ``numpy.linalg.solve`` per
frequency; ``"auto"`` takes C where it builds. Frequency-dependent mounts take every route: their
rank-one corrections (:func:`isoride.analysis.mounts.mount_terms`; on the C route in factored form,
:func:`isoride.analysis.mounts.mount_factors`, from which C forms each set's Delta in its own
thread) are added to Z and to the outputs inside the C solver, per frequency.
:func:`isoride.analysis.frf.frf` and :func:`isoride.analysis.psd.psd` are special cases: the road
inputs to the DOF outputs (``y``, ``y_vel``, ``y_acc`` …), the rear input delayed by p/V with a
speed; their C kernels fold that delay into one right-hand side (tested equal to this function).
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np

from ..core.errors import InputError
from ..core.limits import check_allocation
from ..core.points import sprung_points
from ..kernels.options import check_route
from ..kernels.system import check_frequencies
from ..kernels.threads import resolve_threads

__all__ = ["Signal", "TRANSFER_ROUTES", "input_signals", "output_signals", "signal_matrices", "select",
           "signal_names", "transfer", "signal_response", "frequency_response", "transfer_route",
           "require_finite_response"]

TRANSFER_ROUTES = ("auto", "c", "c-lu", "solve")

Signal = namedtuple("Signal", "name unit description")
CHUNK = 16   # parameter sets per solve
MOUNT_CHUNK = 128        # parameter sets per C call with mounts (their terms' Jacobians: ~0.5 MB a set) ...
MOUNT_VALUES = 2**22     # ... and at most this many complex G values (groups x frequencies x axes): 64 MiB


def input_signals(model) -> tuple:
    """The model's named inputs (name, SI unit, meaning)."""
    mod = model.kernel.module
    return tuple(Signal(*t) for t in zip(mod.INPUT_NAMES, mod.INPUT_UNITS, mod.INPUT_DESCRIPTIONS))


def _points(model) -> dict:
    """The model's sprung-body points, read from its config once (``Model.points``)."""
    points = getattr(model, "points", None)
    return sprung_points(model.config) if points is None else points


def output_signals(model) -> tuple:
    """The model's named outputs (name, SI unit, meaning and sign), points last."""
    mod = model.kernel.module
    out = [Signal(*o) for o in mod.OUTPUTS]
    for point in _points(model):
        out += [Signal(f"{point}_{s}", u, f"{point}: {d}") for s, u, d in mod.POINT_OUTPUTS]
    return tuple(out)


def select(names, available, what) -> list:
    """Indices of ``names`` in ``available`` (all of them for None); one InputError for unknowns.

    ``names`` is one name or a sequence of names; the look-up is linear in both lengths.
    """
    available = list(available)
    if names is None:
        return list(range(len(available)))
    if isinstance(names, str):
        names = [names]
    if isinstance(names, (bytes, dict)) or not hasattr(names, "__iter__"):
        raise InputError(f"{what}s must be a name or a list of names (str), got {names!r}")
    names = list(names)
    index = {n: i for i, n in reversed(list(enumerate(available)))}     # the first of repeats
    unknown = [n for n in names if not isinstance(n, str) or n not in index]
    if unknown or not names:
        raise InputError(f"unknown {what}{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}"
                         f"; the model's {what}s: {', '.join(available)}" if unknown
                         else f"no {what}s selected")
    return [index[n] for n in names]


def point_array(model) -> np.ndarray:
    """The config's sprung-body points (n_points, 2), m from the sprung CoM, in output order."""
    return np.array(list(_points(model).values()), dtype=float).reshape(-1, 2)


def signal_names(model, what: str) -> list:
    """Names of the model's inputs (``what="input"``) or outputs, from ``Model.inputs`` and
    ``Model.outputs`` (built once per model)."""
    signals = getattr(model, f"{what}s", None)
    if signals is None:
        signals = input_signals(model) if what == "input" else output_signals(model)
    return [s.name for s in signals]


def require_finite_response(H, f, p, what: str, at=None) -> None:
    """Raise an InputError if the response ``H`` (..., N, n_out, n_in) is not finite, naming the
    first parameter set (of a batch ``p`` (B, P)) and the grid point of ``f`` (Hz) that gave it;
    ``at(k)`` describes grid point k in the caller's terms (e.g. its rpm and order)."""
    bad = ~np.isfinite(H)
    if not bad.any():
        return
    sets = bad if p.ndim == 2 else bad[None]
    b = int(np.flatnonzero(sets.any(axis=(1, 2, 3)))[0])
    k = int(np.flatnonzero(sets[b].any(axis=(1, 2)))[0])
    where = f"parameter set {b}: " if p.ndim == 2 else ""
    point = at(k) if at is not None else f"{what} = {f[k]:.6g} Hz"
    raise InputError(f"{where}the response is not finite at {point}: beyond what the arithmetic resolves "
                     "(a frequency too high, an undamped resonance hit exactly, or unphysical values)")


def transfer_route(model, route) -> str:
    """"c" or "solve" for a ``route=`` argument of :func:`transfer` (with or without frequency-dependent
    mounts); else an InputError."""
    check_route(route)
    if route not in TRANSFER_ROUTES:
        raise InputError(f"transfer has no modal-superposition route: route must be one of "
                         f"{', '.join(TRANSFER_ROUTES)}, got {route!r}")
    if route == "solve":
        return "solve"
    return "c" if model.kernel.c_library() is not None else "solve"   # c_library() warns if it fails


def signal_matrices(model, params=None):
    """(M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud) at ``params`` (P,) or (B, P).

    Bk = [Khat, B] and Bc = [Chat, 0] are the input matrices of all five inputs.
    """
    p = model.check_params(params)
    M, C, K, Kh, Ch = model.matrices(p, route="modal")
    k = model.kernel_params(p)             # the mounts' own parameters are not the kernel's
    B = model.kernel.module.loads(k)
    O = model.kernel.module.outputs(k, point_array(model))
    Bk = np.concatenate([Kh, B], axis=-1)
    Bc = np.concatenate([Ch, np.zeros_like(B)], axis=-1)
    return (M, C, K, Bk, Bc, *O)


def frequency_response(mats, f_hz, rows=None, cols=None, mounts=None) -> np.ndarray:
    """H (..., N, n_rows, n_cols) from :func:`signal_matrices`' arrays (batch axes first).

    ``mounts``: the rank-one corrections (A, Dd, Delta) of frequency-dependent isolator axes
    (:func:`isoride.analysis.mounts.mount_terms`): Z += A^T diag(Delta) A, and each output
    gains Dd diag(Delta) A X.
    """
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    rows = slice(None) if rows is None else list(rows)
    cols = slice(None) if cols is None else list(cols)
    Bk, Bc, Du, Dud = Bk[..., cols], Bc[..., cols], Du[..., rows, :][..., cols], Dud[..., rows, :][..., cols]
    Cq, Cv, Ca = Cq[..., rows, :], Cv[..., rows, :], Ca[..., rows, :]
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    W = w[:, None, None]
    ex = lambda A: A[..., None, :, :]  # noqa: E731  (add the frequency axis)
    Z = ex(K) - W**2 * ex(M) + 1j * W * ex(C)
    if mounts is not None:
        A, Dd, Delta = mounts
        Z = Z + (np.swapaxes(ex(A), -1, -2) * Delta[..., None, :]) @ ex(A)
    X = np.linalg.solve(Z, ex(Bk) + 1j * W * ex(Bc))
    H = (ex(Cq) + 1j * W * ex(Cv) - W**2 * ex(Ca)) @ X + ex(Du) + 1j * W * ex(Dud)
    if mounts is not None:
        H = H + (ex(Dd[..., rows, :]) * Delta[..., None, :]) @ (ex(A) @ X)
    return H


def _response(model, p, f, rows, cols):
    """:func:`frequency_response` of the model at ``p``, with its mounts' corrections."""
    from .mounts import mount_terms

    mats = signal_matrices(model, p)
    return frequency_response(mats, f, rows, cols, mount_terms(model, p, mats[5], f))


def _mounted_c(model, P, f, rows, cols, axes, threads) -> np.ndarray:
    """The C route of a model with ``axes`` frequency-dependent mount axes at parameter sets P (B, P),
    a chunk of sets at a time (:data:`MOUNT_CHUNK`, :data:`MOUNT_VALUES`): their corrections in
    factored form (:func:`isoride.analysis.mounts.mount_factors`: per group of sets sharing a mount's
    own parameters its frequency dependence, per set and axis three numbers), from which C forms each
    set's Delta in the thread that solves it."""
    from ..kernels.bindings import c_transfer_mounts_factored_batch
    from .mounts import mount_factors

    pts = point_array(model)
    out = np.empty((P.shape[0], f.size, len(rows), len(cols)), complex)
    step = max(1, min(MOUNT_CHUNK, MOUNT_VALUES // (f.size * axes)))
    for start in range(0, P.shape[0], step):
        part = P[start:start + step]
        k = model.kernel_params(part)        # the mounts' own parameters are not the kernel's
        A, Dd, G, group, coef = mount_factors(model, part, model.kernel.module.outputs(k, pts)[0], f)
        c_transfer_mounts_factored_batch(model.kernel, k, f, pts, cols, rows, A, Dd, G, group, coef, threads,
                                         out=out[start:start + len(part)])
    return out


def transfer(model, f_hz, inputs=None, outputs=None, params=None, route="auto", threads=None) -> np.ndarray:
    """Complex frequency response from named inputs to named outputs.

    Parameters
    ----------
    model : Model
    f_hz : array_like, shape (N,)
        Frequencies, in Hz (0 allowed where K is regular).
    inputs, outputs : list of str, optional
        Names from ``model.inputs`` and ``model.outputs`` (default: all), in the order wanted.
    params : array_like, shape (P,) or (B, P), optional
        Parameter vector(s); default: the config's.
    route : {"auto", "c", "c-lu", "solve"}
        The C solver (threaded over the batch) or NumPy; "auto" takes C where it builds.
    threads : int, optional
        Threads of the C route (default ``$ISORIDE_THREADS`` or every core).

    Returns
    -------
    ndarray, complex, shape (N, n_outputs, n_inputs), or (B, N, n_outputs, n_inputs)
        In SI units of output per unit of input (e.g. N/N for ``frame_fy`` by ``engine_fy``,
        m/s² per m for ``seat_ay`` by ``road_front``).

    Raises
    ------
    InputError
        For unknown names, a bad frequency grid, bad params or an unknown route, and for a
        response that is not finite (naming the frequency and, in a batch, the set).
    """
    f = check_frequencies(f_hz)
    cols = select(inputs, signal_names(model, "input"), "input")
    rows = select(outputs, signal_names(model, "output"), "output")
    p = model.check_params(params)
    H = signal_response(model, f, rows, cols, p, route, threads)
    require_finite_response(H, f, p, "f_hz")
    return H


def signal_response(model, f, rows, cols, p, route="auto", threads=None) -> np.ndarray:
    """:func:`transfer` on checked arguments: any real grid ``f`` (Hz), output ``rows`` and input
    ``cols`` (indices), parameters ``p`` (P,) or (B, P)."""
    sets = p.shape[0] if p.ndim == 2 else 1
    check_allocation(16.0 * sets * f.size * len(rows) * len(cols),
                     f"the response ({sets} sets x {f.size} frequencies x {len(rows)} outputs x {len(cols)} inputs)")
    if transfer_route(model, route) == "c":
        from ..kernels.bindings import c_transfer_batch
        from .mounts import frequency_dependent_axes

        axes = len(frequency_dependent_axes(model))
        if axes:
            H = _mounted_c(model, np.atleast_2d(p), f, rows, cols, axes, resolve_threads(threads))
        else:
            H = c_transfer_batch(model.kernel, model.kernel_params(np.atleast_2d(p)), f, point_array(model), cols, rows,
                                 resolve_threads(threads))
        return H[0] if p.ndim == 1 else H
    if p.ndim == 1:
        return _response(model, p, f, rows, cols)
    out = np.empty((p.shape[0], f.size, len(rows), len(cols)), complex)
    for start in range(0, p.shape[0], CHUNK):
        part = p[start:start + CHUNK]
        out[start:start + len(part)] = _response(model, part, f, rows, cols)
    return out
