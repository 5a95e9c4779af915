"""The kernel cache: where compiled C libraries and derived kernels live, and what it trusts.

The cache's folder and its checks are :mod:`isoride.core.cachedir` (``$ISORIDE_CACHE_DIR``,
else the user's cache folder; private, refused when others may write it). Every file is
owner-only, whatever the umask. Each entry is a folder written whole with a manifest of its files' SHA-256
(:func:`isoride.core.output.write_folder`) and is verified before it is loaded or compiled
from; an entry that fails is removed and rebuilt.
"""
from __future__ import annotations

from pathlib import Path

from ..core.cachedir import CacheError, UntrustedCache, cache_dir, cache_subdir, check_private
from ..core.output import OutputError, remove_folder, verify_folder, write_folder

__all__ = ["CacheError", "UntrustedCache", "cache_dir", "cache_subdir", "check_private", "valid_entry", "store_entry"]


def valid_entry(entry: Path, kind: str) -> bool:
    """Whether ``entry`` is an intact cache entry of ``kind``; a broken one is removed.

    A broken entry is one without a manifest (e.g. planted), with a file missing, truncated
    or changed, or with files the manifest does not list.
    """
    if not entry.exists() and not entry.is_symlink():
        return False
    if entry.is_symlink() or verify_folder(entry, kind) is not None:
        remove_folder(entry)
        return False
    return True


def store_entry(entry: Path, content, kind: str, meta=None) -> Path:
    """Write a cache entry whole (first writer wins) and return it, verified.

    Raises
    ------
    CacheError
        Where the cache cannot be written (read-only, full, ...).
    """
    try:
        write_folder(entry, content, kind=kind, private=True, replace=False, meta=meta)
    except OutputError as exc:
        raise CacheError(f"cannot write to the cache ({exc}): make {entry.parent} writable "
                         "or set ISORIDE_CACHE_DIR to a writable folder") from None
    if not valid_entry(entry, kind):
        raise CacheError(f"the cache entry {entry} was changed while it was written: try again")
    return entry
