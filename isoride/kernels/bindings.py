"""The C kernels' calling conventions, checked.

Each generated NumPy module carries ``C_FUNCTIONS``, a table of the exported C functions
rendered from the same spec as the C header's prototypes (``derive/codegen.py``, ``C_API``).
:func:`bind` sets the ctypes argument types from it, and :func:`call` checks every array
against it before the C function runs: dtype float64, C-contiguous, writeable outputs, and
the exact shape, with sizes resolved from the other arguments. A mismatch is an
:class:`~isoride.core.errors.InputError` naming the expected shape; nothing reaches C unchecked.
:data:`SOLVER_FUNCTIONS` adds, in the same form, what the hand-written solver (csrc/) defines for
every kernel beside that table.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ..core.errors import InputError

__all__ = ["DOUBLE_P", "INT_P", "SOLVER_FUNCTIONS", "bind", "call", "c_psd_batch", "c_modal_psd_batch",
           "c_frf_batch", "c_matrices_batch", "c_loads", "c_outputs", "c_transfer_batch", "c_transfer_mounts_batch",
           "c_transfer_mounts_factored_batch"]

DOUBLE_P = ctypes.POINTER(ctypes.c_double)
INT_P = ctypes.POINTER(ctypes.c_int)
_POINTER = {"in": DOUBLE_P, "out": DOUBLE_P, "out?": DOUBLE_P, "index": INT_P}
_DTYPE = {"in": np.float64, "out": np.float64, "out?": np.float64, "index": np.intc}
_SCALAR = {"size": ctypes.c_size_t, "int": ctypes.c_int, "double": ctypes.c_double}
_RESULT = {"void": None, "int": ctypes.c_int}

# Functions of csrc/isoride_transfer.h outside the kernel's C_FUNCTIONS (whose generated modules
# do not change with the solver), declared in each kernel's header by templates/kernel.h.jinja:
# name -> (result, arguments), as in C_FUNCTIONS.
SOLVER_FUNCTIONS = {
    "transfer_mounts_batch": ("int", (
        ("count", "size", ()), ("params", "in", ("count", "NPARAM")), ("nfreq", "size", ()),
        ("f_hz", "in", ("nfreq",)), ("npoints", "size", ()), ("points", "in", ("npoints", 2)),
        ("nin", "size", ()), ("in_index", "index", ("nin",)), ("nout", "size", ()),
        ("out_index", "index", ("nout",)), ("naxis", "size", ()), ("axes", "in", ("count", "naxis", "NDOF")),
        ("dout", "in", ("count", "rows", "naxis")), ("delta", "in", ("count", "nfreq", "naxis", 2)),
        ("out", "out", ("count", "nfreq", "nout", "nin", 2)), ("nthreads", "int", ()))),
    "transfer_mounts_factored_batch": ("int", (
        ("count", "size", ()), ("params", "in", ("count", "NPARAM")), ("nfreq", "size", ()),
        ("f_hz", "in", ("nfreq",)), ("npoints", "size", ()), ("points", "in", ("npoints", 2)),
        ("nin", "size", ()), ("in_index", "index", ("nin",)), ("nout", "size", ()),
        ("out_index", "index", ("nout",)), ("naxis", "size", ()), ("axes", "in", ("count", "naxis", "NDOF")),
        ("dout", "in", ("count", "rows", "naxis")), ("ngroup", "size", ()),
        ("stiffness", "in", ("ngroup", "nfreq", "naxis", 2)), ("group", "index", ("count", "naxis")),
        ("coef", "in", ("count", "naxis", 3)), ("out", "out", ("count", "nfreq", "nout", "nin", 2)),
        ("nthreads", "int", ()))),
}


def _functions(module) -> dict:
    return {**module.C_FUNCTIONS, **SOLVER_FUNCTIONS}


def bind(lib, module) -> None:
    """Set the argument and result types of every function in ``module.C_FUNCTIONS`` and
    :data:`SOLVER_FUNCTIONS`."""
    for fname, (result, args) in _functions(module).items():
        fn = getattr(lib, f"{module.TOPOLOGY}_{fname}")
        fn.argtypes = [_SCALAR.get(kind) or _POINTER[kind] for _, kind, _ in args]
        fn.restype = _RESULT[result]


def _sizes(module, **given):
    sizes = {"NDOF": len(module.DOFS), "NINPUT": len(module.INPUTS), "NPARAM": len(module.PARAMETER_NAMES),
             "NSIGNAL": len(module.INPUT_NAMES), "NLOAD": len(module.INPUT_NAMES) - len(module.INPUTS), **given}
    if "npoints" in given:
        sizes["rows"] = len(module.OUTPUTS) + 2 * given["npoints"]
    return sizes


def _check_array(fname, arg, kind, a, want):
    what = f"{fname}: {arg}"
    if a is None:
        if kind == "out?":
            return None
        raise InputError(f"{what} is required, shape {want}")
    if not isinstance(a, np.ndarray):
        raise InputError(f"{what} must be a NumPy array of shape {want}, got {type(a).__name__}")
    if a.dtype != _DTYPE[kind]:
        raise InputError(f"{what} must be {np.dtype(_DTYPE[kind]).name}, got {a.dtype}")
    if a.shape != want:
        raise InputError(f"{what} must have shape {want}, got {a.shape}")
    if not a.flags.c_contiguous:
        raise InputError(f"{what} must be C-contiguous")
    if kind not in ("in", "index") and not a.flags.writeable:
        raise InputError(f"{what} must be writeable")
    return a.ctypes.data_as(_POINTER[kind])


def call(kernel, fname: str, **kw):
    """Call ``<topology>_<fname>`` with keyword arguments, every array checked first.

    Size arguments not given (``count``, ``nfreq``) are taken from the first array whose
    shape names them; ``nrhs`` must be given where a shape uses it, and ``rows`` follows
    from ``npoints``.
    """
    lib = kernel.c_library()
    module = kernel.module
    result, args = _functions(module)[fname]
    names = {name for name, _, _ in args}
    unknown = set(kw) - names - {"nrhs"}
    if unknown:
        raise TypeError(f"{fname}: unknown arguments {sorted(unknown)}")
    given = {name: int(kw[name]) for name, kind, _ in args if kind == "size" and name in kw}
    for name, kind, shape in args:            # sizes not given: from the first array naming them
        a = kw.get(name)
        if kind in _POINTER and isinstance(a, np.ndarray) and a.ndim == len(shape):
            for dim, n in zip(shape, a.shape):
                if isinstance(dim, str) and dim in names and dim not in given:
                    given[dim] = n
    if "nrhs" in kw:
        given["nrhs"] = int(kw["nrhs"])
    sizes = _sizes(module, **given)
    missing = [name for name, kind, _ in args if kind == "size" and name not in sizes]
    missing += sorted({d for _, kind, shape in args if kind in _POINTER for d in shape
                       if isinstance(d, str) and d not in sizes and d not in names})
    if missing:
        raise InputError(f"{fname}: {', '.join(missing)} required")
    values = []
    for name, kind, shape in args:
        if kind == "size":
            values.append(sizes[name])
        elif kind in _SCALAR:
            if name not in kw:
                raise InputError(f"{fname}: {name} is required")
            values.append(kw[name])
        else:
            want = tuple(sizes[d] if isinstance(d, str) else d for d in shape)
            values.append(_check_array(fname, name, kind, kw.get(name), want))
    rc = getattr(lib, f"{module.TOPOLOGY}_{fname}")(*values)
    if result == "int" and rc == -2:          # a workspace malloc failed (transfer_batch, per thread)
        raise MemoryError(f"the C kernel {module.TOPOLOGY}_{fname} ran out of memory")
    if result == "int" and rc != 0:
        raise InputError(f"the C kernel {module.TOPOLOGY}_{fname} rejected its arguments (code {rc})")
    return rc


def _doubles(a, what, ndim, axes=None, dtype=np.float64):
    """``a`` as a C-contiguous array of ``dtype`` with ``ndim`` dimensions (named ``axes``, for the
    message), else an InputError naming ``what``."""
    kind = "complex" if dtype == np.complex128 else "real"
    try:
        out = np.ascontiguousarray(a, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be an array of {kind} numbers: {exc}") from None
    if out.ndim != ndim:
        named = ("s" if ndim > 1 else "") + (f" ({axes})" if axes else "")
        raise InputError(f"{what} must have {ndim} dimension{named}, got shape {out.shape}")
    return out


def c_matrices_batch(kernel, params):
    """M, C, K, Khat, Chat of a (B, P) batch through the C kernel."""
    module = kernel.module
    params = _doubles(params, "params", 2)
    B = params.shape[0]
    outs = {k: np.empty((B, *module.SHAPES[k])) for k in ("M", "C", "K", "Khat", "Chat")}
    call(kernel, "matrices_batch", params=params, **outs)
    return tuple(outs[k] for k in ("M", "C", "K", "Khat", "Chat"))


def c_psd_batch(kernel, params, f_hz, road_psd, speed, want_values, threads):
    """The C PSD kernel: returns (S (B, N, n) or None, rms (B, n))."""
    n = len(kernel.module.DOFS)
    params = _doubles(params, "params", 2)
    f_hz, road_psd = _doubles(f_hz, "f_hz", 1), _doubles(road_psd, "road_psd", 1)
    B = params.shape[0]
    S = np.empty((B, f_hz.size, n)) if want_values else None
    rms = np.empty((B, n))
    call(kernel, "psd_batch", count=B, params=params, nfreq=f_hz.size, f_hz=f_hz, road_psd=road_psd,
         speed=float(speed), S=S, rms=rms, nthreads=int(threads))
    return S, rms


def c_modal_psd_batch(kernel, lam, res, delay, f_hz, road_psd, want_values, threads):
    """The C modal-superposition PSD kernel (poles and residues from the caller)."""
    n = len(kernel.module.DOFS)
    lam, res, delay = _doubles(lam, "lam", 3), _doubles(res, "res", 4), _doubles(delay, "delay", 1)
    f_hz, road_psd = _doubles(f_hz, "f_hz", 1), _doubles(road_psd, "road_psd", 1)
    B = lam.shape[0]
    S = np.empty((B, f_hz.size, n)) if want_values else None
    rms = np.empty((B, n))
    call(kernel, "modal_psd_batch", count=B, lam=lam, res=res, delay=delay, nfreq=f_hz.size, f_hz=f_hz,
         road_psd=road_psd, S=S, rms=rms, nthreads=int(threads))
    return S, rms


def c_frf_batch(kernel, params, f_hz, acceleration, speed, threads):
    """The C FRF kernel: (B, N, n) complex with ``speed``, else (B, N, n, NINPUT)."""
    module = kernel.module
    params = _doubles(params, "params", 2)
    f_hz = _doubles(f_hz, "f_hz", 1)
    B, nrhs = params.shape[0], 1 if speed else len(module.INPUTS)
    out = np.empty((B, f_hz.size, len(module.DOFS), nrhs, 2))
    call(kernel, "frf_batch", count=B, params=params, nfreq=f_hz.size, f_hz=f_hz, acceleration=int(acceleration),
         speed=float(speed or 0.0), out=out, nthreads=int(threads), nrhs=nrhs)
    z = out.view(np.complex128)[..., 0]             # (re, im) pairs are complex128's layout
    return z[..., 0] if speed else z


def _points(points):
    return _doubles(np.reshape(points, (-1, 2)) if np.size(points) else np.zeros((0, 2)), "points", 2)


def _indices(idx, what, n):
    """Integer indices 0..n-1 as int32, checked before any cast (a float or a wrapped int is refused)."""
    a = np.asarray(list(idx) if isinstance(idx, range) else idx)
    if a.ndim != 1 or not a.size or a.dtype.kind not in "iu" or a.min() < 0 or a.max() >= n:
        raise InputError(f"{what} indices must be integers 0 to {n - 1} (one or more), "
                         f"got {a.tolist()!r:.80}: out of range")
    return np.ascontiguousarray(a, dtype=np.intc)


def c_loads(kernel, params):
    """B (NDOF, NLOAD) of one parameter vector through the C kernel."""
    sizes = _sizes(kernel.module)
    B = np.empty((sizes["NDOF"], sizes["NLOAD"]))
    call(kernel, "loads", params=_doubles(params, "params", 1), B=B)
    return B


def c_outputs(kernel, params, points):
    """(Cq, Cv, Ca, Du, Dud) of one parameter vector at sprung-body ``points`` (npoints, 2)."""
    pts = _points(points)
    sizes = _sizes(kernel.module, npoints=pts.shape[0])
    rows, n, s = sizes["rows"], sizes["NDOF"], sizes["NSIGNAL"]
    out = {"Cq": np.empty((rows, n)), "Cv": np.empty((rows, n)), "Ca": np.empty((rows, n)),
           "Du": np.empty((rows, s)), "Dud": np.empty((rows, s))}
    call(kernel, "outputs", params=_doubles(params, "params", 1), npoints=pts.shape[0], points=pts, **out)
    return tuple(out[k] for k in ("Cq", "Cv", "Ca", "Du", "Dud"))


def _transfer_args(kernel, params, f_hz, points, in_index, out_index):
    """The transfer routes' common arguments checked: (params (B, P), f_hz (N,), points, input
    columns, output rows)."""
    params = _doubles(params, "params", 2)
    f_hz = _doubles(f_hz, "f_hz", 1)
    pts = _points(points)
    sizes = _sizes(kernel.module, npoints=pts.shape[0])
    cols, rows = _indices(in_index, "input", sizes["NSIGNAL"]), _indices(out_index, "output", sizes["rows"])
    return params, f_hz, pts, cols, rows


def c_transfer_batch(kernel, params, f_hz, points, in_index, out_index, threads):
    """H (B, N, len(out_index), len(in_index)) complex between named signals, through the C kernel."""
    params, f_hz, pts, cols, rows = _transfer_args(kernel, params, f_hz, points, in_index, out_index)
    out = np.empty((params.shape[0], f_hz.size, rows.size, cols.size, 2))
    call(kernel, "transfer_batch", count=params.shape[0], params=params, nfreq=f_hz.size, f_hz=f_hz,
         npoints=pts.shape[0], points=pts, nin=cols.size, in_index=cols, nout=rows.size, out_index=rows,
         out=out, nthreads=int(threads))
    return out.view(np.complex128)[..., 0]        # (re, im) pairs are complex128's layout


def _response_out(out, shape):
    """``out`` checked as the complex128 result of shape ``shape``, or a new one."""
    if out is None:
        return np.empty(shape, complex)
    if not (isinstance(out, np.ndarray) and out.dtype == np.complex128 and out.shape == shape
            and out.flags.c_contiguous and out.flags.writeable):
        raise InputError(f"out must be a writeable C-contiguous complex128 array of shape {shape}")
    return out


def c_transfer_mounts_factored_batch(kernel, params, f_hz, points, in_index, out_index, axes, dout, stiffness,
                                     group, coef, threads, out=None):
    """:func:`c_transfer_mounts_batch` with each set's Delta in factored form, formed inside C (per set,
    in its thread): Delta[b, :, m] = s G[group[b, m], :, m] + t - i w c with (s, t, c) = coef[b, m].
    ``stiffness`` G (ngroup, N, r) complex, N/m (or 1 where s carries the unit), ``group`` (B, r)
    integers 0 to ngroup - 1, ``coef`` (B, r, 3) real; ``axes``, ``dout`` and the result as
    :func:`c_transfer_mounts_batch`'s (:func:`isoride.analysis.mounts.mount_factors` gives them all)."""
    params, f_hz, pts, cols, rows = _transfer_args(kernel, params, f_hz, points, in_index, out_index)
    axes, dout, coef = _doubles(axes, "axes", 3), _doubles(dout, "dout", 3), _doubles(coef, "coef", 3)
    G = _doubles(stiffness, "stiffness", 3, "groups, frequencies, axes", np.complex128)
    g = np.asarray(group)
    if g.ndim != 2 or g.dtype.kind not in "iu" or (g.size and (g.min() < 0 or g.max() >= G.shape[0])):
        raise InputError(f"group must be integers 0 to {G.shape[0] - 1} of shape (sets, axes), got "
                         f"{g.dtype} of shape {g.shape}")
    g = np.ascontiguousarray(g, dtype=np.intc)
    shape = (params.shape[0], f_hz.size, rows.size, cols.size)
    out = _response_out(out, shape)
    call(kernel, "transfer_mounts_factored_batch", count=params.shape[0], params=params, nfreq=f_hz.size,
         f_hz=f_hz, npoints=pts.shape[0], points=pts, nin=cols.size, in_index=cols, nout=rows.size,
         out_index=rows, naxis=axes.shape[1], axes=axes, dout=dout, ngroup=G.shape[0],
         stiffness=G.view(np.float64).reshape(G.shape + (2,)), group=g, coef=coef,
         out=out.view(np.float64).reshape(shape + (2,)), nthreads=int(threads))   # complex128: (re, im) pairs
    return out


def c_transfer_mounts_batch(kernel, params, f_hz, points, in_index, out_index, axes, dout, delta, threads,
                            out=None):
    """:func:`c_transfer_batch` with the rank-one corrections of frequency-dependent mounts
    (:func:`isoride.analysis.mounts.mount_terms`): ``axes`` (B, r, n), ``dout`` (B, rows, r) and
    ``delta`` (B, N, r) complex, N/m. Returns H (B, N, len(out_index), len(in_index)) complex,
    written into ``out`` where given (complex128, C-contiguous, that shape)."""
    params, f_hz, pts, cols, rows = _transfer_args(kernel, params, f_hz, points, in_index, out_index)
    axes, dout = _doubles(axes, "axes", 3), _doubles(dout, "dout", 3)
    delta = _doubles(delta, "delta", 3, "sets, frequencies, axes", np.complex128)
    shape = (params.shape[0], f_hz.size, rows.size, cols.size)
    out = _response_out(out, shape)
    call(kernel, "transfer_mounts_batch", count=params.shape[0], params=params, nfreq=f_hz.size, f_hz=f_hz,
         npoints=pts.shape[0], points=pts, nin=cols.size, in_index=cols, nout=rows.size, out_index=rows,
         naxis=axes.shape[1], axes=axes, dout=dout, delta=delta.view(np.float64).reshape(delta.shape + (2,)),
         out=out.view(np.float64).reshape(shape + (2,)), nthreads=int(threads))   # complex128: (re, im) pairs
    return out
