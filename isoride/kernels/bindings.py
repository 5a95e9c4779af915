"""The C kernels' calling conventions: argument types of the exported functions and the
wrappers that call them with NumPy arrays."""
from __future__ import annotations

import ctypes

import numpy as np

__all__ = ["DOUBLE_P", "bind", "c_psd_batch", "c_modal_psd_batch", "c_frf_batch"]

DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def bind(lib, name: str) -> None:
    """Set the argument and result types of topology ``name``'s exported functions."""
    fn = getattr(lib, f"{name}_matrices_batch")
    fn.argtypes = [ctypes.c_size_t] + [DOUBLE_P] * 6
    fn.restype = None
    fn = getattr(lib, f"{name}_psd_batch")
    fn.argtypes = [ctypes.c_size_t, DOUBLE_P, ctypes.c_size_t, DOUBLE_P, DOUBLE_P,
                   ctypes.c_double, DOUBLE_P, DOUBLE_P, ctypes.c_int]
    fn.restype = ctypes.c_int
    fn = getattr(lib, f"{name}_modal_psd_batch")
    fn.argtypes = [ctypes.c_size_t, DOUBLE_P, DOUBLE_P, DOUBLE_P, ctypes.c_size_t, DOUBLE_P,
                   DOUBLE_P, DOUBLE_P, DOUBLE_P, ctypes.c_int]
    fn.restype = ctypes.c_int
    fn = getattr(lib, f"{name}_frf_batch")
    fn.argtypes = [ctypes.c_size_t, DOUBLE_P, ctypes.c_size_t, DOUBLE_P, ctypes.c_int,
                   ctypes.c_double, DOUBLE_P, ctypes.c_int]
    fn.restype = ctypes.c_int


def _ptr(a):
    return None if a is None else a.ctypes.data_as(DOUBLE_P)


def c_psd_batch(kernel, params, f_hz, road_psd, speed, want_values, threads):
    """Call the C PSD kernel: returns (S or None, rms). All arrays C-contiguous doubles."""
    lib = kernel.c_library()
    n = len(kernel.module.DOFS)
    params = np.ascontiguousarray(params, dtype=float)
    f_hz = np.ascontiguousarray(f_hz, dtype=float)
    road_psd = np.ascontiguousarray(road_psd, dtype=float)
    B = params.shape[0]
    S = np.empty((B, f_hz.size, n)) if want_values else None
    rms = np.empty((B, n))
    rc = getattr(lib, f"{kernel.name}_psd_batch")(B, _ptr(params), f_hz.size, _ptr(f_hz), _ptr(road_psd),
                                                  float(speed), _ptr(S), _ptr(rms), int(threads))
    if rc != 0:
        raise ValueError("the C PSD kernel rejected its arguments")
    return S, rms


def c_modal_psd_batch(kernel, lam, res, delay, f_hz, road_psd, want_values, threads):
    """Call the C modal-superposition PSD kernel (poles and residues from the caller)."""
    lib = kernel.c_library()
    n = len(kernel.module.DOFS)
    lam, res, delay = (np.ascontiguousarray(a, dtype=float) for a in (lam, res, delay))
    f_hz = np.ascontiguousarray(f_hz, dtype=float)
    road_psd = np.ascontiguousarray(road_psd, dtype=float)
    B = lam.shape[0]
    S = np.empty((B, f_hz.size, n)) if want_values else None
    rms = np.empty((B, n))
    rc = getattr(lib, f"{kernel.name}_modal_psd_batch")(B, _ptr(lam), _ptr(res), _ptr(delay), f_hz.size,
                                                        _ptr(f_hz), _ptr(road_psd), _ptr(S), _ptr(rms),
                                                        int(threads))
    if rc != 0:
        raise ValueError("the C modal PSD kernel rejected its arguments")
    return S, rms


def c_frf_batch(kernel, params, f_hz, acceleration, speed, threads):
    """Call the C FRF kernel: (B, N, n) with speed, else (B, N, n, 2), complex."""
    lib = kernel.c_library()
    n = len(kernel.module.DOFS)
    params = np.ascontiguousarray(params, dtype=float)
    f_hz = np.ascontiguousarray(f_hz, dtype=float)
    B, nrhs = params.shape[0], 1 if speed else 2
    out = np.empty((B, f_hz.size, n, nrhs, 2))
    rc = getattr(lib, f"{kernel.name}_frf_batch")(B, _ptr(params), f_hz.size, _ptr(f_hz), int(acceleration),
                                                  float(speed or 0.0), _ptr(out), int(threads))
    if rc != 0:
        raise ValueError("the C FRF kernel rejected its arguments")
    z = out[..., 0] + 1j * out[..., 1]
    return z[..., 0] if speed else z


