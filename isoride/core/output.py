"""Writing outputs whole or not at all, with the permissions the user's umask gives.

A file is written to a temporary file in its folder and renamed over the target (large
tables are streamed into it: :func:`write_csv`, and :func:`write_json` to a stream). A folder
is built in a staging folder beside the target and renamed into place, with a manifest
(:data:`MANIFEST`) that lists every file and its SHA-256: a later run knows the folder as its
own output and may replace it, and the kernel cache verifies an entry before loading it. A
non-empty folder without such a manifest, or holding anything the manifest does not list, is
never replaced: an output command deletes nothing it did not write. Private folders (the
cache's) and everything in them are owner-only whatever the umask, and no output may be an
input of the same command unless the command updates that input in place (:func:`check_apart`).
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

__all__ = ["OutputError", "MANIFEST", "write_text_atomic", "write_bytes_atomic", "write_chunks_atomic",
           "write_files_atomic",
           "check_file_target", "check_folder_target", "check_apart", "write_folder", "verify_folder",
           "read_manifest", "manifest_text", "file_digest", "remove_folder", "make_private",
           "private_mkdirs", "to_jsonable", "dumps", "write_json", "csv_text", "write_csv",
           "count_numbers", "write_result", "terminal_bar"]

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


def private_mkdirs(folder) -> Path:
    """Create ``folder`` and every missing ancestor 0700, whatever the umask.

    (``Path.mkdir(parents=True)`` gives the ancestors the umask's permissions.)
    """
    folder = Path(folder)
    _make_levels(folder, private=True)
    return folder


def _make_levels(folder: Path, private: bool, made=None) -> list:
    """Make each missing level of ``folder`` (0700 whatever the umask where ``private``, else
    0777 less the umask); returns the levels this call made, deepest first, in ``made`` where
    given, as they are made (one made meanwhile by another is not counted: its owner and mode
    are checked by its user)."""
    missing, up = [], Path(folder)
    while not os.path.lexists(up) and up != up.parent:
        missing.append(up)
        up = up.parent
    made = [] if made is None else made
    for level in reversed(missing):
        try:
            os.mkdir(level, 0o700 if private else 0o777)
        except FileExistsError:
            continue
        made.insert(0, level)
        if private:
            os.chmod(level, 0o700)     # mkdir's mode is masked by the umask
    return made


def make_private(folder) -> None:
    """Owner-only permissions on ``folder`` and everything below it (no links followed):
    folders 0700, files their owner bits only (a library keeps its execute bit)."""
    folder = Path(folder)
    os.chmod(folder, 0o700)
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            p = os.path.join(root, name)
            if not os.path.islink(p):
                os.chmod(p, 0o700)
        for name in files:
            p = os.path.join(root, name)
            st = os.lstat(p)
            if stat.S_ISREG(st.st_mode):
                os.chmod(p, stat.S_IMODE(st.st_mode) & 0o700)


def _mkdirs(folder: Path, private: bool) -> list:
    """Make ``folder`` and its missing parents; returns those it made, deepest first (for
    :func:`_remove_made` should the write they serve fail)."""
    made = []
    try:
        _make_levels(folder, private, made)
    except (FileExistsError, NotADirectoryError):          # a file where a folder is wanted
        _remove_made(made)
        raise OutputError(f"cannot write into {folder}: it is a file, not a folder") from None
    except BaseException:
        _remove_made(made)
        raise
    if not folder.is_dir():
        _remove_made(made)
        raise OutputError(f"cannot write into {folder}: it is a file, not a folder")
    return made


def _remove_made(made) -> None:
    """Remove the folders a failed write made (deepest first), where they are still empty."""
    for folder in made:
        try:
            os.rmdir(folder)
        except OSError:
            pass


def _create(path: Path, data, mode: int, keep_mode=None) -> None:
    """Create ``path`` (which must not exist) holding ``data`` (bytes, or an iterable of
    bytes written as it comes); the umask applies to ``mode``."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), mode)
    try:
        if keep_mode is not None:
            os.fchmod(fd, keep_mode)
        for chunk in ((data,) if isinstance(data, (bytes, bytearray, memoryview)) else data):
            view = memoryview(chunk)
            while view:
                view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _stage(target: Path, data, private: bool, made=None) -> Path:
    """A new file beside ``target`` holding ``data`` (bytes or chunks of them), with the mode the
    target has if it exists; its folders made (and added to the list ``made``, deepest first). The
    file, and the folders made for it, removed again if writing it fails."""
    mine = _mkdirs(target.parent, private)
    if made is not None:
        made[:0] = mine
    try:
        keep = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        keep = None
    tmp = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
    try:
        _create(tmp, data, 0o600 if private else 0o666, keep)
    except BaseException:
        _unlink(tmp)
        _remove_made(mine)
        raise
    return tmp


def write_chunks_atomic(path, chunks, *, private: bool = False) -> Path:
    """Write the bytes of the iterable ``chunks`` to ``path`` whole or not at all, as they
    come (the whole content is never held in memory); otherwise as :func:`write_bytes_atomic`."""
    target = check_file_target(path)
    try:
        if _is_stream(target):
            with open(target, "wb") as fh:
                for chunk in chunks:
                    fh.write(chunk)
            return target
        made = []
        tmp = _stage(target, chunks, private, made)
        try:
            os.replace(tmp, target)
        except BaseException:
            _unlink(tmp)
            _remove_made(made)
            raise
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return target


def write_files_atomic(files) -> list:
    """Write each ``(path, bytes)`` of ``files`` whole, and all of them or none: every file is
    staged beside its target first and put in place only once all are staged (a stream such as
    ``/dev/stdout`` is written last, as it cannot be staged). Returns the targets.

    Raises
    ------
    OutputError
        Where a file cannot be written; no target is changed then.
    """
    staged, streams, targets, made = [], [], [], []
    try:
        for path, data in files:
            target = check_file_target(path)
            targets.append(target)
            if _is_stream(target):
                streams.append((target, data))
                continue
            try:
                staged.append((_stage(target, bytes(data), False, made), target))
            except OSError as exc:
                raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        for tmp, target in staged:
            os.replace(tmp, target)
        staged = []
        for target, data in streams:
            with open(target, "wb") as fh:
                fh.write(data)
    except OSError as exc:
        raise OutputError(f"cannot write: {exc.strerror or exc}") from None
    finally:
        if staged:                      # not all put in place: the rest removed, and the folders
            for tmp, _ in staged:       # made for them where empty
                _unlink(tmp)
            _remove_made(made)
    return targets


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
    return write_chunks_atomic(path, (bytes(data),), private=private)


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
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {path}: permission denied in {parent}")
    return target


def _same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file or folder (hard and symbolic links included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def check_apart(inputs, outputs, in_place=()) -> None:
    """Refuse outputs that would overwrite an input of the same command, or each other.

    Parameters
    ----------
    inputs : iterable of (str, path)
        What the command reads, as (label for the message, e.g. ``"CONFIG"``, path). Paths
        that do not exist, and streams (a pipe, ``/dev/stdin``), are skipped.
    outputs : iterable of (str, path, bool)
        What it writes, as (label, e.g. ``"--csv"``, path, whether it is a folder). A folder
        may not hold an input; streams are skipped.
    in_place : collection of (str, str)
        The (output label, input label) pairs where the output may be the input's file: the
        command updates that input in place (``("--out", "CONFIG")`` of ``calibrate``). Only
        these pairs are let through.

    Raises
    ------
    OutputError
        Naming both paths; nothing has been written then.
    """
    ins = []
    for label, path in inputs:
        p = Path(os.fspath(path))
        try:
            if not p.exists() or _is_stream(p):
                continue
        except OSError:
            continue
        ins.append((label, path, Path(os.path.realpath(p))))
    outs = [(label, path, folder) for label, path, folder in outputs
            if path is not None and str(path).strip() and not _is_stream(Path(os.fspath(path)))]
    for k, (label, path, folder) in enumerate(outs):
        target = Path(os.path.realpath(os.fspath(path)))
        for in_label, in_path, real in ins:
            if _same_file(real, target) and (label, in_label) not in in_place:
                raise OutputError(f"refusing to write {label} {path}: it is {in_label} {in_path}, which this "
                                  "command reads; give another output name (nothing was written)")
            if folder and any(_same_file(a, target) for a in real.parents if a.exists()):
                raise OutputError(f"refusing to write the folder {label} {path}: it holds {in_label} {in_path}, "
                                  "which this command reads; give another folder (nothing was written)")
        for other_label, other, _ in outs[:k]:
            if _same_file(Path(os.path.realpath(os.fspath(other))), target):
                raise OutputError(f"{other_label} {other} and {label} {path} are the same file: give each "
                                  "output its own name (nothing was written)")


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
    made = []
    try:
        made = _mkdirs(target.parent, private)
        stage = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        os.mkdir(stage, 0o700 if private else 0o777)
        if private:
            os.chmod(stage, 0o700)
    except OSError as exc:
        _remove_made(made)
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
        if private:                     # whatever the umask, and whatever content(stage) made
            make_private(stage)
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
        _remove_made(made)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        remove_folder(stage)
        _remove_made(made)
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


def count_numbers(obj) -> int:
    """How many numbers the JSON of ``obj`` holds (a complex counts two), without converting it."""
    if isinstance(obj, np.ndarray):
        return int(obj.size) * (2 if np.iscomplexobj(obj) else 1)
    if isinstance(obj, dict):
        return sum(count_numbers(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return sum(count_numbers(v) for v in obj)
    if isinstance(obj, complex):
        return 2
    return 1 if isinstance(obj, (int, float, np.number)) and not isinstance(obj, bool) else 0


_ROWS = 1 << 15                 # numbers formatted per write of a streamed array


def _scalar_json(v) -> str:
    v = to_jsonable(v.item() if isinstance(v, np.generic) else v)
    if isinstance(v, float):
        return float.__repr__(v)
    return json.dumps(v)


def _array_chunks(a: np.ndarray, level: int):
    """The JSON of array ``a`` (nested lists, two-space indent, as :func:`json.dumps`) in pieces."""
    if a.ndim == 0:
        yield _scalar_json(a[()])
        return
    if a.shape[0] == 0:
        yield "[]"
        return
    inner = "\n" + "  " * (level + 1)
    yield "[" + inner
    if a.ndim > 1:
        for k in range(a.shape[0]):
            if k:
                yield "," + inner
            yield from _array_chunks(a[k], level + 1)
    elif a.dtype.kind == "f":
        for s in range(0, a.shape[0], _ROWS):
            part = a[s:s + _ROWS].tolist()
            yield ("," + inner if s else "") + ("," + inner).join(
                float.__repr__(v) if v - v == 0 else "null" for v in part)
    else:
        for k, v in enumerate(a.tolist()):
            yield ("," + inner if k else "") + _json_text(v, level + 1)
    yield "\n" + "  " * level + "]"


def _json_text(v, level: int) -> str:
    return "".join(_json_chunks(v, level))


def _json_chunks(obj, level: int):
    if isinstance(obj, np.ndarray):
        yield from _array_chunks(obj, level)
    elif isinstance(obj, dict):
        if not obj:
            yield "{}"
            return
        inner = "\n" + "  " * (level + 1)
        for k, (key, v) in enumerate(obj.items()):
            yield ("," if k else "{") + inner + json.dumps(str(key)) + ": "
            yield from _json_chunks(v, level + 1)
        yield "\n" + "  " * level + "}"
    elif isinstance(obj, (list, tuple)):
        if not obj:
            yield "[]"
            return
        inner = "\n" + "  " * (level + 1)
        for k, v in enumerate(obj):
            yield ("," if k else "[") + inner
            yield from _json_chunks(v, level + 1)
        yield "\n" + "  " * level + "]"
    elif isinstance(obj, complex):
        yield from _json_chunks({"re": obj.real, "im": obj.imag}, level)
    else:
        yield _scalar_json(obj)


def write_json(obj, stream) -> None:
    """Write the JSON of ``obj`` (as :func:`dumps` gives it) to the text ``stream`` piece by
    piece: an array is formatted a block of rows at a time, never held whole as text or
    Python lists, so its memory is bounded whatever its size."""
    for chunk in _json_chunks(obj, 0):
        stream.write(chunk)
    stream.write("\n")


def dumps(obj) -> str:
    """The JSON of ``obj``: two-space indent, NaN and infinity as ``null``, NumPy arrays as
    nested lists, complex numbers as ``{"re", "im"}``.

    Raises
    ------
    InputError
        Where the text would need more memory than the machine has (checked before it is
        built; :func:`write_json` streams it instead).
    """
    from .limits import check_serialisation

    check_serialisation(count_numbers(obj), "json", "the JSON output")
    buf = io.StringIO()
    write_json(obj, buf)
    return buf.getvalue()


def _csv_chunks(header, rows):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for k, row in enumerate(rows, 1):
        w.writerow([repr(float(v)) if isinstance(v, (float, np.floating)) else v for v in row])
        if k % 4096 == 0:
            yield buf.getvalue()
            buf.seek(0)
            buf.truncate()
    yield buf.getvalue()


def csv_text(header, rows) -> str:
    """The CSV of ``header`` and ``rows`` (floats in full precision).

    Raises
    ------
    InputError
        Where the text would need more memory than the machine has (checked before it is
        built, for a sized ``rows``; :func:`write_csv` streams it instead).
    """
    if hasattr(rows, "__len__"):
        from .limits import check_serialisation

        check_serialisation(len(rows) * max(len(header), 1), "csv", "the CSV output")
    return "".join(_csv_chunks(header, rows))


def write_csv(path, header, rows) -> Path:
    """Write the CSV of ``header`` and ``rows`` (any iterable) to ``path`` whole or not at
    all, streamed: the text is never held in memory whole."""
    return write_chunks_atomic(path, (c.encode("utf-8") for c in _csv_chunks(header, rows)))


def write_result(result, csv_path=None, json_stream=None) -> None:
    """Write a result's table to ``csv_path`` (:func:`write_csv`) and its JSON to the text
    ``json_stream`` (:func:`write_json`), each streamed; ``result`` has ``csv_rows()`` ->
    (header, rows) and ``to_dict()``.

    Raises
    ------
    InputError
        Where the CSV's rows would need more memory than the machine has, before they are built.
    """
    if csv_path:
        from .limits import check_serialisation

        check_serialisation(count_numbers(result.to_dict()), "csv", f"the CSV file {csv_path}")
        header, rows = result.csv_rows()
        write_csv(csv_path, header, rows)
    if json_stream is not None:
        write_json(result.to_dict(), json_stream)


def terminal_bar(total: int, label: str, unit: str, quiet: bool = False):
    """A tqdm progress bar on stderr (done of ``total``, rate, time left), or None where
    ``quiet``, where stderr is not a terminal or where tqdm is not installed."""
    import sys

    if quiet or not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=label, unit=unit, file=sys.stderr, leave=False)
