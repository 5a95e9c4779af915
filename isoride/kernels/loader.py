"""Find the generated kernels of a topology: the NumPy module and, where a C compiler
exists, the compiled C library.

Kernels come from :mod:`isoride.generated`. A topology without a generated kernel is derived
on the fly where SymPy is installed (into the cache folder), else a :class:`KernelError` says
to run ``make derive``.
"""
from __future__ import annotations

import importlib
import importlib.util
import warnings
from functools import lru_cache
from pathlib import Path

import numpy as np

from .bindings import DOUBLE_P, bind
from .cbuild import CompilerUnavailable, cache_dir, compile_shared, load_library
from ..core.errors import KernelError

__all__ = ["Kernel", "get_kernel", "CFallbackWarning"]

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
                self._c = load_library(compile_shared([self.c_source], [self.source_dir], self.name))
                bind(self._c, self.name)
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
            count, params.ctypes.data_as(DOUBLE_P), *(o.ctypes.data_as(DOUBLE_P) for o in outs))
        return self.module.Matrices(*(o.reshape(batch + o.shape[1:]) for o in outs))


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

    from .. import __version__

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
