"""Find the generated kernels of a topology: the NumPy module and, where a C compiler
exists, the compiled C library.

Kernels come from :mod:`isoride.generated`. A topology without a generated kernel is looked
up in the cache (:mod:`isoride.kernels.cache`), keyed by the topology and the derivation's own
source hash, and loaded without SymPy; where the cache has no intact entry it is derived
(with SymPy) into the cache, else a :class:`KernelError` says to install isoride[derive] or
run ``make derive``.

A derivation takes tens of seconds; it is announced, step by step, as INFO records of the
logger ``isoride.kernels.loader`` (under ``isoride``). Library use is quiet unless the caller
turns them on (``logging.basicConfig(level=logging.INFO)``); the command line shows them on
stderr.
"""
from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
import logging
import re
import sys
import time
import types
import warnings
from pathlib import Path

import numpy as np

from .bindings import bind, c_matrices_batch
from .cache import CacheError, cache_subdir, store_entry, valid_entry
from .cbuild import CompilerUnavailable, compile_shared, load_library
from ..core.errors import InputError, KernelError
from ..core.topology import names_added_bodies
from ..core.output import read_manifest, remove_folder

__all__ = ["Kernel", "get_kernel", "sensitivities", "derivation_hash", "load_derived", "CFallbackWarning"]

DERIVED_KIND = "isoride derived kernel"
log = logging.getLogger(__name__)


class CFallbackWarning(RuntimeWarning):
    """The C kernel could not be built: the NumPy kernel is used instead."""


class Kernel:
    """The generated kernels of one topology (``topology``: the Topology it was loaded for,
    where known: a derivation of its sensitivities needs it for added bodies)."""

    def __init__(self, module, source_dir: Path, topology=None):
        self.module = module
        self.name = module.TOPOLOGY
        self.source_dir = Path(source_dir)
        self.topology = topology
        self._c = None
        self._c_error = None

    @property
    def c_source(self) -> Path:
        return self.source_dir / self.module.C_SOURCE

    def c_library(self):
        """The compiled C kernel (built on first use), or ``None`` with a warning; the kernel of a
        derived topology (not committed) says on the progress log when its compiler runs (some
        seconds, once: the library is cached)."""
        if self._c is None and self._c_error is None:
            try:
                began = []

                def compiling():
                    began.append(time.perf_counter())
                    log.info("compiling the C kernel of %s (first use; cached afterwards)", self.name)
                lib = load_library(compile_shared([self.c_source], [solver_dir(), self.source_dir], self.name,
                                                  on_build=compiling if self.topology is not None else None))
                if began:
                    log.info("compiled the C kernel of %s in %.0f s", self.name, time.perf_counter() - began[0])
                bind(lib, self.module)
                self._c = lib
            except (CompilerUnavailable, OSError) as exc:
                self._c_error = str(exc)
                warnings.warn(f"C kernel for {self.name} unavailable, using NumPy: {exc}",
                              CFallbackWarning, stacklevel=3)
        return self._c

    def _check_params(self, params):
        """params as float64 of shape (..., P), else an InputError naming that shape."""
        P = len(self.module.PARAMETER_NAMES)
        try:
            p = np.asarray(params, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"params must be real numbers of shape (..., {P}): {exc}") from None
        if p.ndim == 0 or p.shape[-1] != P:
            raise InputError(f"params must have shape ({P},) or (B, {P}) for {self.name}, got {p.shape}")
        return p

    def matrices_numpy(self, params):
        """Assemble with the generated NumPy kernel; params of shape (..., P)."""
        return self.module.matrices(self._check_params(params))

    def matrices_c(self, params):
        """Assemble with the C kernel; params of shape (..., P) (checked before the call)."""
        p = self._check_params(params)
        if self.c_library() is None:
            return self.matrices_numpy(p)
        batch = p.shape[:-1]
        outs = c_matrices_batch(self, p.reshape(-1, p.shape[-1]))
        return self.module.Matrices(*(o.reshape(batch + o.shape[1:]) for o in outs))


def solver_dir() -> Path:
    """The folder of the hand-written C solver header (isoride.csrc: csrc/ in the source tree)."""
    spec = importlib.util.find_spec("isoride.csrc")
    if spec is None or not spec.submodule_search_locations:
        raise KernelError("the C solver (isoride.csrc) is not installed: reinstall isoride")
    return Path(next(iter(spec.submodule_search_locations)))


_C_FUNCTIONS = {}          # library name -> the ctypes function, or None where it could not be built


def solver_function(sources, name: str, symbol: str, argtypes, what: str):
    """The C function ``symbol`` (returning int) of the library ``name`` built from ``sources``
    (paths under :func:`solver_dir`, whose folders are the include path), on first use; None
    where no compiler builds it, with one CFallbackWarning "``what``: <why>".
    """
    if name not in _C_FUNCTIONS:
        import ctypes

        try:
            folder = solver_dir()
            paths = [folder / s for s in sources]
            includes = list(dict.fromkeys(p.parent for p in paths))
            fn = getattr(load_library(compile_shared(paths, includes, name)), symbol)
            fn.argtypes = list(argtypes)
            fn.restype = ctypes.c_int
            _C_FUNCTIONS[name] = fn
        except (CompilerUnavailable, OSError) as exc:
            warnings.warn(f"{what}: {exc}", CFallbackWarning, stacklevel=4)     # at the caller's caller
            _C_FUNCTIONS[name] = None
    return _C_FUNCTIONS[name]


def _import_generated(name: str):
    try:
        generated = importlib.import_module("isoride.generated")
    except ImportError:
        return None
    if name not in getattr(generated, "TOPOLOGIES", ()):
        return None
    return importlib.import_module(f"isoride.generated.{name}")


def derivation_hash() -> str:
    """The derivation's own source hash: SHA-256 (16 hex digits) of derive/*.py and
    templates/*.jinja, read without importing them (so without SymPy)."""
    digest = hashlib.sha256()
    for package, pattern in (("isoride.derive", "*.py"), ("isoride.templates", "*.jinja")):
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise KernelError(f"the derivation sources ({package}) are not installed: reinstall isoride")
        folder = Path(next(iter(spec.submodule_search_locations)))
        for path in sorted(folder.glob(pattern)):
            digest.update(f"{package}/{path.name}".encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _sympy_version() -> str | None:
    """The installed SymPy's version from its metadata (SymPy is not imported)."""
    try:
        version = importlib.metadata.version("sympy")
    except importlib.metadata.PackageNotFoundError:
        return None
    return re.sub(r"[^A-Za-z0-9.+-]", "_", version)


def load_derived(entry: Path, name: str):
    """Module ``<name>.py`` of a derived-kernel cache entry, executed from the very bytes whose
    SHA-256 the entry's manifest records (no bytecode is read or written), as
    ``isoride_derived_<name>``.

    Raises
    ------
    KernelError
        Where ``entry`` is no derived-kernel cache entry, or the file fails verification or
        does not load (the entry is then removed, to be derived again).
    """
    entry = Path(entry)
    doc = read_manifest(entry)
    if doc is None or doc["written_by"] != DERIVED_KIND:
        raise KernelError(f"{entry} is not a derived-kernel cache entry")
    path = entry / f"{name}.py"
    try:
        source = path.read_bytes()
    except OSError as exc:
        source, problem = None, exc.strerror
    else:
        problem = None if doc["files"].get(path.name) == hashlib.sha256(source).hexdigest() else \
            "it differs from what was cached"
    if problem is not None:
        remove_folder(entry)
        raise KernelError(f"the cached kernel {path} failed verification ({problem}): it was removed "
                          "and will be derived again")
    module = types.ModuleType(f"isoride_derived_{name}")
    module.__file__ = str(path)
    sys.modules[module.__name__] = module
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)
    except Exception as exc:
        del sys.modules[module.__name__]
        remove_folder(entry)
        raise KernelError(f"the cached kernel {path} does not load ({type(exc).__name__}: {exc}); "
                          "it was removed and will be derived again") from None
    return module


def _derive_on_the_fly(name: str, topology=None, part: str = "kernel"):
    """The kernel (or, with ``part="sensitivities"``, the sensitivities module
    ``<name>_jacobians``) of a topology without a committed one, from the cache, derived
    (with SymPy) and cached where the cache has no intact entry.

    The cache entry ``derived/<module>-<derivation hash>-sympy<version>`` is looked up first
    and loaded without SymPy; where SymPy is not installed, an entry from any SymPy version
    for the same derivation sources serves.
    """
    topology_name = name
    if part == "sensitivities":
        name = f"{name}_jacobians"
    source = derivation_hash()
    version = _sympy_version()
    try:
        root = cache_subdir("derived")
        exact = root / f"{name}-{source}-sympy{version}" if version else None
        if exact is not None and valid_entry(exact, DERIVED_KIND):
            return load_derived(exact, name), exact
        try:
            from isoride.derive import build
        except ImportError as exc:
            for other in sorted(root.glob(f"{name}-{source}-sympy*"), reverse=True):
                if valid_entry(other, DERIVED_KIND):
                    return load_derived(other, name), other
            raise KernelError(
                f"no generated kernel for topology {name!r}, and SymPy is not installed to derive it "
                f"({exc.name} is missing): pip install 'isoride[derive]', or run `make derive` in the "
                "source tree") from None
        if exact is None:                  # SymPy importable but without metadata (a source tree)
            import sympy

            version = re.sub(r"[^A-Za-z0-9.+-]", "_", sympy.__version__)
            exact = root / f"{name}-{source}-sympy{version}"
        t0 = time.perf_counter()
        what = topology or topology_name
        if part == "sensitivities":
            files = build.derive_sensitivities(what, step=_progress(topology_name, t0, build.SENSITIVITY_STEPS, part))
        else:
            files = build.derive_files(what, step=_progress(topology_name, t0, build.DERIVE_STEPS, part),
                                       sensitivities=False)
        store_entry(exact, files, DERIVED_KIND, meta={"topology": topology_name, "derivation": source, "sympy": version})
        log.info("derived %s %s in %.0f s; cached in %s", "the sensitivities of" if part == "sensitivities"
                 else "topology", topology_name, time.perf_counter() - t0, exact)
    except CacheError as exc:
        raise KernelError(f"topology {name!r} has no committed kernel and must be derived, but {exc}") from None
    return load_derived(exact, name), exact


def _progress(name: str, t0: float, steps, part: str = "kernel"):
    """Announce the derivation of ``name``; the ``step`` callback that logs each of ``steps``
    with the seconds since ``t0``."""
    if part == "sensitivities":
        log.info("deriving the sensitivities of %s (first gradient, with SymPy; cached afterwards)", name)
    else:
        log.info("deriving topology %s (first use, with SymPy; cached afterwards)", name)

    def step(k, what):
        log.info("deriving %s, step %d of %d: %s (%.0f s so far)", name, k, len(steps), what,
                 time.perf_counter() - t0)
    return step


def get_kernel(topology) -> Kernel:
    """The kernels of a topology: committed, cached, or derived now.

    Parameters
    ----------
    topology : Topology or str
        The topology (``config.topology``), or the name of one without added bodies
        (``"paper_iso2"``); a topology with added bodies is derived from its description,
        which its name (with the structure's hash) keys in the cache.

    Raises
    ------
    KernelError
        For a malformed name, or a topology that can be neither found nor derived.
    """
    name = getattr(topology, "name", topology)
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name):
        raise KernelError(f"not a topology name: {name!r}")
    if name not in _KERNELS:
        _KERNELS[name] = _kernel(name, topology if not isinstance(topology, str) else None)
    return _KERNELS[name]


_KERNELS = {}                       # name -> Kernel, for the process
get_kernel.cache_clear = _KERNELS.clear


def _kernel(name: str, topology) -> Kernel:
    module = _import_generated(name)
    if module is not None:
        return Kernel(module, Path(module.__file__).parent)
    if topology is None and names_added_bodies(name):
        raise KernelError(f"no generated kernel for {name!r}: a topology with added bodies is derived from its "
                          "config (load the config, or pass its topology)")
    module, folder = _derive_on_the_fly(name, topology)
    return Kernel(module, folder, topology)


def sensitivities(kernel: Kernel):
    """The ``<topology>_jacobians`` module of a kernel: committed beside it, else cached, else
    derived now (with SymPy: the exact sensitivities are derived when a gradient first asks).

    Raises
    ------
    KernelError
        Where it can be neither found nor derived.
    """
    name = f"{kernel.name}_jacobians"
    if kernel.module.__name__.startswith("isoride.generated."):
        try:
            return importlib.import_module(f"isoride.generated.{name}")
        except ModuleNotFoundError:
            raise KernelError(f"no generated sensitivities for {kernel.name}: run `make derive`") from None
    if (kernel.source_dir / f"{name}.py").is_file():     # an entry that holds both
        return load_derived(kernel.source_dir, name)
    if kernel.topology is None and names_added_bodies(kernel.name):
        raise KernelError(f"the sensitivities of {kernel.name} are derived from its config: load the config")
    module, _ = _derive_on_the_fly(kernel.name, kernel.topology, part="sensitivities")
    return module
