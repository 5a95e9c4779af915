"""Find the generated kernels of a topology: the NumPy module and, where a C compiler
exists, the compiled C library.

Kernels come from :mod:`isoride.generated`. A topology without a generated kernel is derived
on the fly where SymPy is installed (into the cache folder), else a :class:`KernelError` says
to run ``make derive``.
"""
from __future__ import annotations

import ctypes
import importlib
import importlib.util
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

from .cbuild import CompilerUnavailable, cache_dir, compile_shared, load_library
from .errors import KernelError

__all__ = ["Kernel", "get_kernel", "CFallbackWarning"]

_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


class CFallbackWarning(RuntimeWarning):
    """The C kernel could not be built: the NumPy kernel is used instead."""


class Kernel:
    """The generated kernels of one topology."""

    def __init__(self, module, source_dir: Path):
        self.module = module
        self.name = module.TOPOLOGY
        self.source_dir = Path(source_dir)
        self._c = None
        self._c_error = None

    @property
    def c_source(self) -> Path:
        return self.source_dir / self.module.C_SOURCE

    def c_library(self):
        """The compiled C kernel (built on first use), or ``None`` with a warning."""
        if self._c is None and self._c_error is None:
            try:
                self._c = load_library(compile_shared([self.c_source], self.source_dir, self.name))
                fn = getattr(self._c, f"{self.name}_matrices_batch")
                fn.argtypes = [ctypes.c_size_t] + [_DOUBLE_P] * 6
                fn.restype = None
                fn = getattr(self._c, f"{self.name}_psd_batch")
                fn.argtypes = [ctypes.c_size_t, _DOUBLE_P, ctypes.c_size_t, _DOUBLE_P, _DOUBLE_P,
                               ctypes.c_double, _DOUBLE_P, _DOUBLE_P, ctypes.c_int]
                fn.restype = ctypes.c_int
                fn = getattr(self._c, f"{self.name}_modal_psd_batch")
                fn.argtypes = [ctypes.c_size_t, _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_size_t, _DOUBLE_P,
                               _DOUBLE_P, _DOUBLE_P, _DOUBLE_P, ctypes.c_int]
                fn.restype = ctypes.c_int
                fn = getattr(self._c, f"{self.name}_frf_batch")
                fn.argtypes = [ctypes.c_size_t, _DOUBLE_P, ctypes.c_size_t, _DOUBLE_P, ctypes.c_int,
                               ctypes.c_double, _DOUBLE_P, ctypes.c_int]
                fn.restype = ctypes.c_int
            except (CompilerUnavailable, OSError) as exc:
                self._c_error = str(exc)
                warnings.warn(f"C kernel for {self.name} unavailable, using NumPy: {exc}",
                              CFallbackWarning, stacklevel=3)
        return self._c

    def matrices_numpy(self, params):
        return self.module.matrices(params)

    def matrices_c(self, params):
        """Assemble with the C kernel; params of shape (..., P)."""
        lib = self.c_library()
        if lib is None:
            return self.matrices_numpy(params)
        params = np.ascontiguousarray(params, dtype=float)
        batch = params.shape[:-1]
        count = int(np.prod(batch, dtype=int))
        outs = [np.empty((count, *self.module.SHAPES[k])) for k in ("M", "C", "K", "Khat", "Chat")]
        getattr(lib, f"{self.name}_matrices_batch")(
            count, params.ctypes.data_as(_DOUBLE_P), *(o.ctypes.data_as(_DOUBLE_P) for o in outs))
        return self.module.Matrices(*(o.reshape(batch + o.shape[1:]) for o in outs))


def _ptr(a):
    return None if a is None else a.ctypes.data_as(_DOUBLE_P)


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


def _import_generated(name: str):
    try:
        generated = importlib.import_module("isoride.generated")
    except ImportError:
        return None
    if name not in getattr(generated, "TOPOLOGIES", ()):
        return None
    return importlib.import_module(f"isoride.generated.{name}")


def _derive_on_the_fly(name: str):
    try:
        from isoride.derive.build import derive_files
    except ImportError as exc:
        raise KernelError(
            f"no generated kernel for topology {name!r}, and SymPy is not installed to derive it "
            f"({exc.name}): install isoride[derive] or run `make derive` in the source tree") from None
    import hashlib

    from . import __version__

    files = derive_files(name)
    digest = hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()[:16]
    out = cache_dir() / "derived" / f"{name}-{__version__}-{digest}"
    if not (out / f"{name}.py").exists():
        from isoride.derive.build import write_tree

        write_tree(files, out, prune=False)
    spec = importlib.util.spec_from_file_location(f"isoride_derived_{name}", out / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module, out


@lru_cache(maxsize=None)
def get_kernel(name: str) -> Kernel:
    module = _import_generated(name)
    if module is not None:
        return Kernel(module, Path(module.__file__).parent)
    module, folder = _derive_on_the_fly(name)
    return Kernel(module, folder)
