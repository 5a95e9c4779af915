"""A road profile's CSV file: two columns, distance and height, with units in an optional header.
Read where a config's ``[load_cases]`` load (each problem then a ConfigError naming the case) and
where a profile is given on the command line."""
from __future__ import annotations

import csv
import math
import threading
from pathlib import Path

import numpy as np

from .errors import InputError
from .units import UnitSyntaxError, si_factor

MAX_PROFILE_POINTS = 1_000_000


def profile_path(file, folder=None) -> Path:
    """A profile case's ``file``: from ``folder`` (its config's, as named) where relative."""
    path = Path(file)
    return path if folder is None or path.is_absolute() else Path(folder) / path


_READ = {}          # (path, its modification time and size) -> (x, z): a config's profiles are read once
_READ_KEPT = 8
_READ_LOCK = threading.Lock()


def read_profile_csv(path):
    """(distance (m), height (m)) from a CSV file of two columns, an optional header naming each
    column's unit as isoride writes them (``x (m)``, ``z (mm)``; SI where none); lines that begin
    with ``#`` are comments. Each problem names the file and its line. A file read before and not
    changed since (its modification time and size) is not read again."""
    p = Path(path)
    try:
        st = p.stat()
        key = (str(p.resolve()), st.st_mtime_ns, st.st_size) if p.is_file() else None
    except OSError:
        key = None
    with _READ_LOCK:
        known = _READ.get(key)
    if known is not None:
        return known[0].copy(), known[1].copy()
    x, z = _read(p)
    if key is not None:
        with _READ_LOCK:
            while len(_READ) >= _READ_KEPT:
                _READ.pop(next(iter(_READ)))
            _READ[key] = (x.copy(), z.copy())
    return x, z


def _read(p: Path):
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{p}: cannot read the road profile: {getattr(exc, 'strerror', None) or exc}") from None
    lines = [k for k, r in enumerate(rows, 1)                 # each row's line of the file; a blank line
             if (len(r) > 1 or r and r[0].strip()) and not r[0].lstrip().startswith("#")]   # is no row
    rows = [rows[k - 1] for k in lines]
    for row, line in zip(rows, lines):
        if not any(c.strip() for c in row):                 # ",": not a header, nor a point
            raise InputError(f"{p}, line {line}: an empty row (a spreadsheet's blank row?): every row is a "
                             "distance and a height")
    scale = [1.0, 1.0]

    def number(cell):
        try:
            return float(cell)
        except ValueError:
            return None

    if rows and any(number(c) is None for c in rows[0]):     # a header
        header, rows, line, lines = rows[0], rows[1:], lines[0], lines[1:]
        if len(header) != 2:
            raise InputError(f"{p}, line {line}: the road profile has two columns (distance, height), got "
                             f"{len(header)} ({', '.join(c.strip() for c in header)})")
        names = [c.strip().lower() for c in header]
        if names[0].startswith(("z", "height")) and names[1].startswith(("x", "distance")):
            raise InputError(f"{p}, line {line}: the road profile's columns are distance, then height; the header "
                             f"names them the other way round ({', '.join(c.strip() for c in header)})")
        for i, name in enumerate(header):
            if "(" in name and name.rstrip().endswith(")"):
                unit = name[name.index("(") + 1:name.rstrip().rindex(")")]
                try:
                    scale[i] = si_factor(unit, "m")
                except UnitSyntaxError as exc:
                    raise InputError(f"{p}, line {line}: column {name.strip()!r}: {exc}") from None
    if len(rows) > MAX_PROFILE_POINTS:
        raise InputError(f"{p}: at most {MAX_PROFILE_POINTS} points in a road profile, got {len(rows)}")
    if len(rows) < 2:
        raise InputError(f"{p}: a road profile is two columns (distance, height) of at least two rows, got "
                         f"{len(rows)} row{'s' * (len(rows) != 1)}")
    data = np.empty((len(rows), 2))
    for k, (row, line) in enumerate(zip(rows, lines)):
        if len(row) != 2:
            raise InputError(f"{p}, line {line}: a road profile's row is two values (distance, height), got "
                             f"{len(row)}: {','.join(row)}")
        values = [number(c) for c in row]
        if None in values:
            cell = row[values.index(None)].strip()
            raise InputError(f"{p}, line {line}: " + (f"{cell!r} is not a number" if cell else
                                                      "an empty cell (a row left blank?): every row is a distance "
                                                      "and a height"))
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"{p}, line {line}: the road profile's distances and heights must be finite, got "
                             f"{', '.join(row)}")
        data[k] = values
    x, z = data[:, 0] * scale[0], data[:, 1] * scale[1]
    back = np.flatnonzero(np.diff(x) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise InputError(f"{p}, line {lines[k]}: a road profile's distances must increase, got {rows[k][0].strip()} "
                         f"after {rows[k - 1][0].strip()}")
    far = np.flatnonzero(np.abs(z - z[0]) > 10.0)
    if far.size:
        raise InputError(f"{p}, line {lines[int(far[0])]}: the height {rows[int(far[0])][1].strip()} is more than "
                         "10 m from the first: not a road under a tyre (the column's unit?)")
    return x, z
