"""Writing outputs whole or not at all, with the permissions the user's umask gives.

A file is written to a temporary file in its folder and renamed over the target. A folder
is built in a staging folder beside the target and renamed into place, with a manifest
(:data:`MANIFEST`) that lists every file and its SHA-256: a later run knows the folder as its
own output and may replace it, and the kernel cache verifies an entry before loading it. A
non-empty folder without such a manifest, or holding anything the manifest does not list, is
never replaced: an output command deletes nothing it did not write.
"""
from __future__ import annotations

import csv
import errno
import hashlib
import io
import json
import os
import secrets
import shutil
import stat
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["OutputError", "MANIFEST", "write_text_atomic", "write_bytes_atomic", "check_file_target",
           "check_folder_target", "write_folder", "verify_folder", "read_manifest", "manifest_text",
           "file_digest", "remove_folder", "to_jsonable", "dumps", "csv_text"]

MANIFEST = ".isoride-manifest.json"


class OutputError(InputError):
    """An output cannot be written where it was asked for (names the path and why)."""


# ---------------------------------------------------------------------------------- files

def check_file_target(path) -> Path:
    """Refuse an output file name that cannot be written, before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write. Its folder is created if missing.

    Returns
    -------
    pathlib.Path
        The absolute target (symbolic links followed).

    Raises
    ------
    OutputError
        For an empty name, a folder, or a place the user may not write.
    """
    if path is None or str(path).strip() == "":
        raise OutputError("an output file name must not be empty")
    if _is_stream(Path(path)):
        return Path(os.path.abspath(os.fspath(path)))
    target = Path(os.path.realpath(os.fspath(path)))
    if target.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder; give a file name")
    parent = target.parent
    while not parent.exists():          # the nearest existing ancestor must be a writable folder
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {path}: permission denied in {parent}")
    if target.exists() and not os.access(target, os.W_OK):
        raise OutputError(f"cannot write {path}: permission denied")
    return target


def _is_stream(path: Path) -> bool:
    """A character device or FIFO (``/dev/null``, ``/dev/stdout``): written in place."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISFIFO(mode)


def _mkdirs(folder: Path, private: bool) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700 if private else 0o777)
    except FileExistsError:
        raise OutputError(f"cannot write into {folder}: it is a file, not a folder") from None


def _create(path: Path, data: bytes, mode: int, keep_mode=None) -> None:
    """Create ``path`` (which must not exist) holding ``data``; the umask applies to ``mode``."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), mode)
    try:
        if keep_mode is not None:
            os.fchmod(fd, keep_mode)
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path, data: bytes, *, private: bool = False) -> Path:
    """Write ``data`` to ``path`` whole or not at all.

    A new file gets the permissions the umask gives (0666 & ~umask, or 0600 with
    ``private``); an existing file keeps its mode. A character device or FIFO (``/dev/null``)
    is written in place.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (missing folders are created).
    data : bytes
        The content.
    private : bool
        Owner-only permissions (for cache entries).

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    OutputError
        Where the file cannot be written; nothing is changed then.
    """
    target = check_file_target(path)
    try:
        if _is_stream(target):
            with open(target, "wb") as fh:
                fh.write(data)
            return target
        _mkdirs(target.parent, private)
        try:
            keep = stat.S_IMODE(os.stat(target).st_mode)
        except FileNotFoundError:
            keep = None
        tmp = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        try:
            _create(tmp, bytes(data), 0o600 if private else 0o666, keep)
            os.replace(tmp, target)
        except BaseException:
            _unlink(tmp)
            raise
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return target


def write_text_atomic(path, text: str, *, private: bool = False) -> Path:
    """:func:`write_bytes_atomic` of ``text`` in UTF-8."""
    return write_bytes_atomic(path, text.encode("utf-8"), private=private)


def _unlink(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


# -------------------------------------------------------------------------------- folders

def file_digest(path) -> str:
    """SHA-256 of a file's bytes, as hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def manifest_text(kind: str, digests: dict, meta: dict | None = None) -> str:
    """The manifest of a folder: who wrote it and every file's SHA-256 (deterministic)."""
    doc = {"written_by": kind, "files": dict(sorted(digests.items()))}
    if meta:
        doc["meta"] = {str(k): meta[k] for k in sorted(meta)}
    return json.dumps(doc, indent=1, sort_keys=False) + "\n"


def read_manifest(folder) -> dict | None:
    """The folder's manifest, or ``None`` where it has none (or an unreadable one)."""
    try:
        doc = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("written_by"), str)
            and isinstance(doc.get("files"), dict)):
        return None
    return doc


def _listing(folder: Path, ignore=()) -> list[str]:
    """Every entry below ``folder`` as a relative POSIX path: files, links and empty folders."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        if rel.parts and rel.parts[0] in ignore:
            continue
        dirs[:] = [d for d in dirs if rel.parts or d not in ignore]
        for name in files:
            if not rel.parts and (name == MANIFEST or name in ignore):
                continue
            out.append((rel / name).as_posix())
        for d in dirs:
            p = Path(root) / d
            if p.is_symlink() or not any(p.iterdir()):
                out.append((rel / d).as_posix())
    return sorted(out)


def verify_folder(folder, kind: str, ignore=()) -> str | None:
    """Why ``folder`` is not an intact output of ``kind``, or ``None`` when it is.

    Intact: a manifest written by ``kind``, every file it lists present with the recorded
    SHA-256, and nothing else (besides names in ``ignore``, e.g. ``__pycache__``).
    """
    folder = Path(folder)
    doc = read_manifest(folder)
    if doc is None:
        return f"it has no readable {MANIFEST}"
    if doc["written_by"] != kind:
        return f"it was written by {doc['written_by']!r}, not {kind!r}"
    present = _listing(folder, ignore)
    extra = sorted(set(present) - set(doc["files"]))
    if extra:
        return f"it holds files {kind} did not write ({_few(extra)})"
    for name, digest in doc["files"].items():
        p = folder / name
        if p.is_symlink() or not p.is_file():
            return f"{name} is missing"
        if file_digest(p) != digest:
            return f"{name} was changed since {kind} wrote it"
    return None


def _few(names, n=3) -> str:
    return ", ".join(names[:n]) + (f" and {len(names) - n} more" if len(names) > n else "")


def check_folder_target(path, kind: str, ignore=(), owned=None) -> Path:
    """Refuse an output folder that holds anything this command did not write.

    Parameters
    ----------
    path : str or os.PathLike
        The folder to (re)write.
    kind : str
        The writer's name as recorded in the manifest (e.g. ``"isoride report"``).
    ignore : sequence of str
        Top-level names the writer may drop although it did not write them (``__pycache__``).
    owned : callable, optional
        ``owned(folder) -> bool``: the folder is the writer's own output where this says so,
        manifest or not (a writer whose every file carries a mark of its own).

    Returns
    -------
    pathlib.Path
        The absolute target.

    Raises
    ------
    OutputError
        For a file, a folder holding the working directory, or a non-empty folder that is
        not an intact output of ``kind``.
    """
    if path is None or str(path).strip() == "":
        raise OutputError("an output folder name must not be empty")
    target = Path(os.path.realpath(os.fspath(path)))
    if target.exists() and not target.is_dir():
        raise OutputError(f"cannot write {path}: it is a file, not a folder; give a new folder's name")
    try:
        cwd = Path.cwd().resolve()
    except OSError:
        cwd = None
    if cwd is not None and (cwd == target or target in cwd.parents):
        raise OutputError(f"cannot replace {path}: it holds the current folder; "
                          f"give a new folder's name (e.g. {Path(path) / 'out'})")
    if target.is_dir() and any(target.iterdir()) and not (owned is not None and owned(target)):
        if read_manifest(target) is None:
            raise OutputError(f"refusing to write into {path}: it is not empty and {kind} did not write "
                              "it; choose a new or empty folder (nothing was changed)")
        problem = verify_folder(target, kind, ignore)
        if problem is not None:
            raise OutputError(f"refusing to replace {path}: {problem}; {kind} replaces only its own "
                              "output: choose a new or empty folder (nothing was changed)")
    parent = target.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {path}: permission denied in {parent}")
    return target


def write_folder(path, content, *, kind: str, private: bool = False, replace: bool = True,
                 ignore=(), owned=None, meta: dict | None = None, manifest: bool = True) -> Path:
    """Write a folder whole: staged beside the target, with a manifest, then renamed.

    Parameters
    ----------
    path : str or os.PathLike
        The folder.
    content : dict or callable
        ``{relative name: str or bytes}``, or ``content(stage)`` that writes the files into
        the staging folder ``stage`` (a :class:`pathlib.Path`).
    kind : str
        The writer's name, recorded in the manifest.
    private : bool
        Owner-only folders and files (cache entries).
    replace : bool
        Replace an existing output of ``kind`` (checked by :func:`check_folder_target`);
        with ``False`` an existing folder is left as it is and the new one dropped (the
        first writer wins: cache entries).
    ignore, owned
        See :func:`check_folder_target`.
    meta : dict, optional
        Recorded in the manifest beside the files (e.g. a cache key's parts).
    manifest : bool
        Write the manifest (``False`` only for a writer recognised by ``owned``).

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    OutputError
        Where the folder may not or cannot be written; the target is unchanged then.
    """
    target = (check_folder_target(path, kind, ignore, owned) if replace
              else Path(os.path.realpath(os.fspath(path))))
    try:
        _mkdirs(target.parent, private)
        stage = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        os.mkdir(stage, 0o700 if private else 0o777)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    try:
        if callable(content):
            content(stage)
        else:
            for name, data in content.items():
                dest = stage / name
                if dest.parent != stage:
                    dest.parent.mkdir(parents=True, exist_ok=True, mode=0o700 if private else 0o777)
                _create(dest, data.encode("utf-8") if isinstance(data, str) else bytes(data),
                        0o600 if private else 0o666)
        if manifest:
            digests = {name: file_digest(stage / name) for name in _listing(stage)}
            _create(stage / MANIFEST, manifest_text(kind, digests, meta).encode("utf-8"),
                    0o600 if private else 0o666)
        if not replace:
            try:
                os.rename(stage, target)
            except OSError as exc:
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                remove_folder(stage)
            return target
        check_folder_target(path, kind, ignore, owned)     # again: it may have changed meanwhile
        old = None
        if target.exists():
            old = target.parent / f".{target.name}.{secrets.token_hex(4)}.old"
            os.rename(target, old)
        try:
            os.rename(stage, target)
        except BaseException:
            if old is not None:
                os.rename(old, target)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as exc:
        remove_folder(stage)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        remove_folder(stage)
        raise
    return target


def remove_folder(path) -> None:
    """Remove a folder this module staged or a cache entry that failed verification.

    It is first renamed aside, so a reader never sees it half removed.
    """
    path = Path(path)
    if not path.exists() and not path.is_symlink():
        return
    aside = path.parent / f".{path.name}.{secrets.token_hex(4)}.del"
    try:
        os.rename(path, aside)
    except OSError:
        aside = path
    if aside.is_symlink() or not aside.is_dir():
        _unlink(aside)
    else:
        shutil.rmtree(aside, ignore_errors=True)


# ------------------------------------------------------------------------------- formats

def to_jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return {"re": obj.real, "im": obj.imag}
    return obj


def dumps(obj) -> str:
    return json.dumps(to_jsonable(obj), indent=2) + "\n"


def csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
    return buf.getvalue()
