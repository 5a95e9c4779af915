"""The C kernels' calling conventions, checked.

Each generated NumPy module carries ``C_FUNCTIONS``, a table of the exported C functions
rendered from the same spec as the C header's prototypes (``derive/codegen.py``, ``C_API``).
:func:`bind` sets the ctypes argument types from it, and :func:`call` checks every array
against it before the C function runs: dtype float64, C-contiguous, writeable outputs, and
the exact shape, with sizes resolved from the other arguments. A mismatch is an
:class:`~isoride.core.errors.InputError` naming the expected shape; nothing reaches C unchecked.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ..core.errors import InputError

__all__ = ["DOUBLE_P", "bind", "call", "c_psd_batch", "c_modal_psd_batch", "c_frf_batch", "c_matrices_batch"]

DOUBLE_P = ctypes.POINTER(ctypes.c_double)
_SCALAR = {"size": ctypes.c_size_t, "int": ctypes.c_int, "double": ctypes.c_double}
_RESULT = {"void": None, "int": ctypes.c_int}


def bind(lib, module) -> None:
    """Set the argument and result types of every function in ``module.C_FUNCTIONS``."""
    for fname, (result, args) in module.C_FUNCTIONS.items():
        fn = getattr(lib, f"{module.TOPOLOGY}_{fname}")
        fn.argtypes = [_SCALAR.get(kind, DOUBLE_P) for _, kind, _ in args]
        fn.restype = _RESULT[result]


def _sizes(module, **given):
    return {"NDOF": len(module.DOFS), "NINPUT": len(module.INPUTS), "NPARAM": len(module.PARAMETER_NAMES), **given}


def _check_array(fname, arg, kind, a, want):
    what = f"{fname}: {arg}"
    if a is None:
        if kind == "out?":
            return None
        raise InputError(f"{what} is required, shape {want}")
    if not isinstance(a, np.ndarray):
        raise InputError(f"{what} must be a NumPy array of shape {want}, got {type(a).__name__}")
    if a.dtype != np.float64:
        raise InputError(f"{what} must be float64, got {a.dtype}")
    if a.shape != want:
        raise InputError(f"{what} must have shape {want}, got {a.shape}")
    if not a.flags.c_contiguous:
        raise InputError(f"{what} must be C-contiguous")
    if kind != "in" and not a.flags.writeable:
        raise InputError(f"{what} must be writeable")
    return a.ctypes.data_as(DOUBLE_P)


def call(kernel, fname: str, **kw):
    """Call ``<topology>_<fname>`` with keyword arguments, every array checked first.

    Size arguments not given (``count``, ``nfreq``) are taken from the first array whose
    shape names them; ``nrhs`` must be given where a shape uses it.
    """
    lib = kernel.c_library()
    module = kernel.module
    result, args = module.C_FUNCTIONS[fname]
    names = {name for name, _, _ in args}
    unknown = set(kw) - names - {"nrhs"}
    if unknown:
        raise TypeError(f"{fname}: unknown arguments {sorted(unknown)}")
    given = {name: int(kw[name]) for name, kind, _ in args if kind == "size" and name in kw}
    if "nrhs" in kw:
        given["nrhs"] = int(kw["nrhs"])
    sizes = _sizes(module, **given)
    for name, kind, shape in args:            # sizes not given: from the first array naming them
        a = kw.get(name)
        if kind in ("in", "out", "out?") and isinstance(a, np.ndarray) and a.ndim == len(shape):
            for dim, n in zip(shape, a.shape):
                if isinstance(dim, str) and dim not in sizes:
                    sizes[dim] = n
    missing = [name for name, kind, _ in args if kind == "size" and name not in sizes]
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
    if result == "int" and rc != 0:
        raise InputError(f"the C kernel {module.TOPOLOGY}_{fname} rejected its arguments (code {rc})")
    return rc


def _doubles(a, what, ndim):
    try:
        out = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{what} must be an array of real numbers: {exc}") from None
    if out.ndim != ndim:
        raise InputError(f"{what} must have {ndim} dimension{'s' if ndim > 1 else ''}, got shape {out.shape}")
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
    z = out[..., 0] + 1j * out[..., 1]
    return z[..., 0] if speed else z
