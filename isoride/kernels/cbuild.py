"""Compile a generated C kernel into a shared library, cached by the source's hash.

The compiler is ``$CC`` (default ``cc``). A library is built into a temp file and renamed,
so a cache entry is whole or absent. Failures raise :class:`CompilerUnavailable` with the
compiler's own message.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["CompilerUnavailable", "cache_dir", "compile_shared", "load_library", "BUILD_FLAGS"]

BUILD_FLAGS = ("-std=c99", "-O3", "-fPIC", "-shared")
# Tried in order: the first set the compiler accepts is used.
OPTIONAL_FLAGS = (("-march=native", "-fopenmp"), ("-fopenmp",), ())


class CompilerUnavailable(RuntimeError):
    """No working C compiler (or the kernel did not compile)."""


def cache_dir() -> Path:
    root = os.environ.get("ISORIDE_CACHE_DIR")
    if root:
        return Path(root)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "isoride"


def compiler() -> str:
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise CompilerUnavailable(f"no C compiler found ({cc!r} is not on PATH; set CC)")
    return cc


def compile_shared(sources, include_dirs, name: str, extra_flags=None) -> Path:
    """Build ``lib<name>.so`` from ``sources`` unless the cache already has it.

    Without ``extra_flags``, each set of :data:`OPTIONAL_FLAGS` is tried in turn.
    """
    if extra_flags is None:
        errors = []
        for flags in OPTIONAL_FLAGS:
            try:
                return compile_shared(sources, include_dirs, name, flags)
            except CompilerUnavailable as exc:
                errors.append(str(exc))
        raise CompilerUnavailable(errors[-1])
    cc = compiler()
    include_dirs = [Path(d) for d in include_dirs]
    flags = [*BUILD_FLAGS, *extra_flags, *(f"-I{d}" for d in include_dirs)]
    digest = hashlib.sha256()
    for part in [cc, *flags]:
        digest.update(part.encode() + b"\0")
    headers = sorted(h for d in include_dirs for h in d.glob("*.h"))
    for src in [*map(Path, sources), *headers]:
        digest.update(src.name.encode() + b"\0" + src.read_bytes())
    out_dir = cache_dir() / "c" / digest.hexdigest()[:24]
    lib = out_dir / f"lib{name}.so"
    if lib.exists():
        return lib
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".lib{name}.", suffix=".so")
    os.close(fd)
    try:
        proc = subprocess.run([cc, *flags, "-o", tmp, *map(str, sources), "-lm"],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise CompilerUnavailable(f"{cc} failed on {', '.join(map(str, sources))}:\n{proc.stderr.strip()}")
        os.replace(tmp, lib)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return lib


def load_library(path: Path) -> ctypes.CDLL:
    return ctypes.CDLL(str(path))
