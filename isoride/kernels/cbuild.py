"""Compile a generated C kernel into a shared library, cached and verified.

The compiler is ``$CC`` (default ``cc``; it may carry arguments, e.g. ``"ccache gcc"``). A
library's cache key is the hash of the compiler (its path and ``--version``), the flags, the
host CPU (``-march=native`` code must not run on another CPU through a shared cache) and the
sources and headers. The library is built in a staging folder with a manifest of its SHA-256
(:mod:`isoride.kernels.cache`), so an entry is whole or absent, and it is verified before it
is loaded; a source or header folder inside the cache (a derived kernel, an FMU's
configuration) is verified against its entry's manifest before anything is compiled from it. A compiler that runs longer than ``$ISORIDE_CC_TIMEOUT`` seconds (default 300) is
stopped. Failures raise :class:`CompilerUnavailable` with the compiler's own message.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shlex
import shutil
import signal
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

from ..core.limits import seconds_from_env
from .cache import CacheError, UntrustedCache, cache_dir, cache_subdir, valid_entry, store_entry

__all__ = ["CompilerUnavailable", "cache_dir", "compile_shared", "load_library", "host_cpu",
           "compiler_timeout", "BUILD_FLAGS", "DEFAULT_CC_TIMEOUT"]

BUILD_FLAGS = ("-std=c99", "-O3", "-fPIC", "-shared")
# Tried in order: the first set the compiler accepts is used.
OPTIONAL_FLAGS = (("-march=native", "-fopenmp"), ("-fopenmp",), ())
DEFAULT_CC_TIMEOUT = 300.0     # s
ENTRY_KIND = "isoride C build"


class CompilerUnavailable(RuntimeError):
    """No working C compiler (or the kernel did not compile, or the build cannot be cached)."""


class _CompilerTimeout(CompilerUnavailable):
    """The compiler did not finish in time: trying other flags would only wait again."""


class _Unverified(CompilerUnavailable):
    """A source in the cache failed verification: other flags would not make it sound."""


def compiler_timeout() -> float:
    """``$ISORIDE_CC_TIMEOUT`` in seconds (default :data:`DEFAULT_CC_TIMEOUT`)."""
    return seconds_from_env("ISORIDE_CC_TIMEOUT", DEFAULT_CC_TIMEOUT)


def compiler() -> list[str]:
    """``$CC`` split into a command (default ``["cc"]``), its program found on PATH."""
    cc = os.environ.get("CC", "cc")
    try:
        cmd = shlex.split(cc)
    except ValueError:
        cmd = []
    if not cmd or shutil.which(cmd[0]) is None:
        raise CompilerUnavailable(f"no C compiler found ({cc!r} is not on PATH; set CC)")
    return [shutil.which(cmd[0]), *cmd[1:]]


def _run(cmd: list[str], what: str) -> subprocess.CompletedProcess:
    """Run ``cmd`` in its own process group; stop the whole group after the timeout."""
    timeout = compiler_timeout()
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                errors="replace", start_new_session=True)
    except OSError as exc:
        raise CompilerUnavailable(f"cannot run {cmd[0]}: {exc.strerror or exc}") from None
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        raise _CompilerTimeout(f"{os.path.basename(cmd[0])} did not finish {what} within {timeout:g} s "
                               "and was stopped (set ISORIDE_CC_TIMEOUT to allow longer, or CC to "
                               "another compiler)") from None
    except BaseException:
        _kill_group(proc)
        raise
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _kill_group(proc) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except OSError:
        proc.kill()
    proc.communicate()


@lru_cache(maxsize=None)
def _compiler_identity(cmd: tuple) -> str:
    r = _run([*cmd, "--version"], "printing its version")
    return f"{os.path.realpath(cmd[0])}\n{' '.join(cmd[1:])}\n{r.stdout}"


@lru_cache(maxsize=1)
def host_cpu() -> str:
    """What identifies this CPU for code built with ``-march=native``: the first processor's
    vendor, model and feature flags from /proc/cpuinfo, else the platform's description."""
    keys = ("vendor_id", "cpu family", "model", "model name", "flags", "CPU implementer",
            "CPU architecture", "CPU variant", "CPU part", "Features", "isa", "cpu")
    found = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.strip():
                    if found:
                        break
                    continue
                key, _, value = line.partition(":")
                key = key.strip()
                if key in keys and key not in found:
                    found[key] = " ".join(value.split())
    except OSError:
        pass
    parts = [platform.machine(), platform.processor()] + [f"{k}: {found[k]}" for k in keys if k in found]
    return "\n".join(parts)


def _key(cmd, flags, sources, headers) -> str:
    digest = hashlib.sha256()
    for part in [_compiler_identity(tuple(cmd)), host_cpu(), *flags]:
        digest.update(part.encode() + b"\0")
    for src in [*sources, *headers]:
        digest.update(src.name.encode() + b"\0" + src.read_bytes() + b"\0")
    return digest.hexdigest()[:24]


def _verify_cached_inputs(paths) -> None:
    """Verify every source file or include folder that lies in the cache against the manifest
    of the entry holding it; a broken entry is removed.

    Raises
    ------
    CompilerUnavailable
        Naming the entry and what failed; nothing is compiled.
    """
    from ..core.output import read_manifest, remove_folder, verify_folder

    root = Path(os.path.realpath(cache_dir()))
    for path in paths:
        real = Path(os.path.realpath(path))
        if root not in real.parents:
            continue
        folder = real if real.is_dir() else real.parent
        entry = next((f for f in (folder, *folder.parents) if f == root or read_manifest(f) is not None), root)
        problem = ("it is in no cache entry" if entry == root
                   else verify_folder(entry, read_manifest(entry)["written_by"]))
        if problem is not None:
            if entry != root:
                remove_folder(entry)
            raise _Unverified(f"{path} failed the cache's verification ({problem}): not compiled"
                                      + (f"; {entry} was removed" if entry != root else ""))


def compile_shared(sources, include_dirs, name: str, extra_flags=None, on_build=None) -> Path:
    """Build ``lib<name>.so`` from ``sources`` unless the cache holds an intact one.

    Without ``extra_flags``, each set of :data:`OPTIONAL_FLAGS` is tried in turn. ``on_build``,
    where given, is called once as the compiler is about to run (not for a cached library).

    Returns
    -------
    pathlib.Path
        The verified library in the cache.

    Raises
    ------
    CompilerUnavailable
        No compiler, a failed or timed-out build, or a cache that cannot be used.
    """
    if extra_flags is None:
        errors, told = [], []

        def once():                    # one call however many flag sets are tried
            if on_build is not None and not told:
                told.append(True)
                on_build()
        for flags in OPTIONAL_FLAGS:
            try:
                return compile_shared(sources, include_dirs, name, flags, once)
            except (_CompilerTimeout, _Unverified):
                raise
            except CompilerUnavailable as exc:
                errors.append(str(exc))
        raise CompilerUnavailable(errors[-1])
    cmd = compiler()
    sources = [Path(s) for s in sources]
    include_dirs = [Path(d) for d in include_dirs]
    flags = [*BUILD_FLAGS, *extra_flags, *(f"-I{d}" for d in include_dirs)]
    headers = sorted(h for d in include_dirs for h in d.glob("*.h"))
    libname = f"lib{name}.so"
    try:
        _verify_cached_inputs([*sources, *include_dirs])
        key = _key(cmd, flags, sources, headers)
        entry = cache_subdir("c") / key
        if valid_entry(entry, ENTRY_KIND):
            return entry / libname

        def build(stage: Path):
            if on_build is not None:
                on_build()
            out = stage / libname
            proc = _run([*cmd, *flags, "-o", str(out), *map(str, sources), "-lm"],
                        f"compiling {', '.join(s.name for s in sources)}")
            if proc.returncode != 0:
                raise CompilerUnavailable(f"{os.path.basename(cmd[0])} failed on "
                                          f"{', '.join(map(str, sources))}:\n{proc.stderr.strip()}")
            size = out.stat().st_size if out.is_file() else 0
            if size == 0:
                raise CompilerUnavailable(f"{os.path.basename(cmd[0])} reported success but wrote no "
                                          f"library for {', '.join(s.name for s in sources)}")
            if sys.platform.startswith("linux") and out.read_bytes()[:4] != b"\x7fELF":
                raise CompilerUnavailable(f"{os.path.basename(cmd[0])} wrote something that is not a "
                                          f"shared library for {', '.join(s.name for s in sources)}")

        store_entry(entry, build, ENTRY_KIND,
                    meta={"compiler": " ".join(cmd), "flags": " ".join(flags),
                          "sources": " ".join(s.name for s in sources)})
    except UntrustedCache:
        raise
    except CacheError as exc:          # e.g. a read-only cache: the NumPy kernel serves instead
        raise CompilerUnavailable(str(exc)) from None
    return entry / libname


def load_library(path: Path) -> ctypes.CDLL:
    """Load a library from the cache after verifying its entry; a broken one is removed.

    Raises
    ------
    CompilerUnavailable
        The entry failed verification (it will be rebuilt on the next build) or the dynamic
        loader refused the library.
    """
    path = Path(path)
    if not valid_entry(path.parent, ENTRY_KIND):
        raise CompilerUnavailable(f"the cached library {path} failed verification and was removed")
    try:
        return ctypes.CDLL(str(path))
    except OSError as exc:
        from ..core.output import remove_folder

        remove_folder(path.parent)
        raise CompilerUnavailable(f"the cached library {path} cannot be loaded ({exc}); removed") from None
