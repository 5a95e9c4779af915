"""The cache's folder: ``$ISORIDE_CACHE_DIR``, else ``platformdirs.user_cache_dir("isoride")``
(``$XDG_CACHE_HOME/isoride`` or ``~/.cache/isoride`` on Linux).

Its folders are created 0700, and a cache folder owned by another user or writable by group
or others is refused: whoever can write there could make isoride load their code. Every
folder it creates (missing parents of the root included) is 0700, whatever the umask. The
kernels (:mod:`isoride.kernels.cache`) and the unit conversions (:mod:`isoride.core.units`)
keep their entries below it.
"""
from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import KernelError
from .output import private_mkdirs

__all__ = ["CacheError", "UntrustedCache", "cache_dir", "cache_subdir", "check_private"]


class CacheError(KernelError):
    """The cache folder cannot be used or written (names the folder and what to do)."""


class UntrustedCache(CacheError):
    """The cache folder belongs to another user or others may write it."""


def _root() -> Path:
    env = os.environ.get("ISORIDE_CACHE_DIR")
    if env is not None:
        if not env.strip():
            raise CacheError("ISORIDE_CACHE_DIR is set but empty: unset it or name a folder")
        return Path(env).expanduser().absolute()
    import platformdirs

    return Path(platformdirs.user_cache_dir("isoride", appauthor=False)).absolute()


def check_private(folder: Path) -> None:
    """Refuse a cache folder that another user owns or that group or others may write.

    Raises
    ------
    CacheError
        Naming the folder and what to do.
    """
    try:
        st = os.lstat(folder)
    except OSError as exc:
        raise CacheError(f"cannot use the cache folder {folder}: {exc.strerror}; set ISORIDE_CACHE_DIR "
                         "to a private folder") from None
    if stat.S_ISLNK(st.st_mode):
        st = os.stat(folder)
    if not stat.S_ISDIR(st.st_mode):
        raise CacheError(f"the cache folder {folder} is not a folder: remove it or set ISORIDE_CACHE_DIR")
    if st.st_uid != os.geteuid():
        raise UntrustedCache(f"the cache folder {folder} belongs to another user (uid {st.st_uid}): "
                         "isoride would load code from it; set ISORIDE_CACHE_DIR to a folder of your own")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UntrustedCache(f"the cache folder {folder} is writable by group or others "
                         f"(mode {stat.S_IMODE(st.st_mode):04o}): isoride would load code from it; "
                         f"run `chmod go-w {folder}` or set ISORIDE_CACHE_DIR to a private folder")


def _ensure(folder: Path) -> Path:
    if not folder.exists():
        try:
            private_mkdirs(folder)         # every missing level 0700, whatever the umask
        except OSError as exc:
            raise CacheError(f"cannot create the cache folder {folder}: {exc.strerror}; "
                             "set ISORIDE_CACHE_DIR to a writable folder") from None
    check_private(folder)
    return folder


def cache_dir() -> Path:
    """The cache's root folder, created 0700 and checked (:func:`check_private`)."""
    return _ensure(_root())


def cache_subdir(*parts: str) -> Path:
    """A folder below the cache root; every level is created 0700 and checked."""
    folder = cache_dir()
    for part in parts:
        folder = _ensure(folder / part)
    return folder
