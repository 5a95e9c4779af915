"""Modal targets for calibration, and how a target is tied to a model's mode.

A target names its mode by a description in the words of the model's DOF descriptions (the
paper's: "Powertrain pitch with some rear unsprung hop") or by a shape (one value per DOF). A
description becomes a shape template: the first body-motion named dominates, those after
"coupled with" are strong, those after "with some" weak. Targets are assigned to modes
one-to-one by MAC against those templates, never by sort order.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.errors import ConfigError
from ..core.mechanism import standard_mechanism
from ..core.spec import format_key
from ..analysis.modal import mac

__all__ = ["Target", "TargetSet", "load_targets", "resolve_targets_path", "shipped_targets", "template", "assign",
           "match", "phrases", "PHRASES", "MIN_MAC"]


def phrases(mechanism) -> dict:
    """{description, lower case: DOF name} of every DOF a mechanism's bodies and nodes have, a
    body fixed by a joint included (its motions are named, though it has no DOF of its own)."""
    dofs = [d for b in mechanism.bodies for d in b.dofs]
    dofs += [d for d in mechanism.dofs if d not in dofs]                  # the connectors' nodes
    return {d.description.lower(): d.name for d in dofs}


PHRASES = phrases(standard_mechanism("paper", True, 1))     # the paper's words for each DOF
WEIGHTS = {"main": 1.0, "strong": 0.7, "weak": 0.3}
MIN_MAC = 0.5            # a target whose best mode scores lower matches no mode
QUANTITIES = ("undamped_hz", "damped_hz", "damping_ratio")


@dataclass(frozen=True)
class Target:
    twin: str                    # "isolated" or "rigid"
    index: int                   # position in the file's list
    description: str
    shape: tuple | None          # explicit shape, per DOF, or None
    values: dict                 # quantity -> target value
    fit: bool = True
    note: str = ""

    @property
    def key(self) -> str:
        table = "mode" if self.twin == "isolated" else "rigid_mode"
        return f"{table}[{self.index}]"


@dataclass(frozen=True)
class TargetSet:
    source: str
    title: str
    targets: tuple

    def for_twin(self, twin):
        return [t for t in self.targets if t.twin == twin]


def _phrases(text, vocabulary):
    """(DOF, role) for each body motion named in a description, in order."""
    low = text.lower()
    found = []
    for phrase, dof in vocabulary.items():
        for m in re.finditer(re.escape(phrase), low):
            found.append((m.start(), dof))
    found.sort()
    out = []
    for pos, dof in found:
        before = low[:pos]
        role = "main" if not out else ("weak" if before.rfind("with some") > before.rfind("coupled with") else "strong")
        if dof not in [d for d, _ in out]:
            out.append((dof, role))
    return out


def template(description: str, dofs, mechanism=None) -> np.ndarray:
    """Shape template of a description over ``dofs``, in the words of ``mechanism``'s DOF
    descriptions (default: the paper's motorcycle's, :data:`PHRASES`); raises ValueError if it
    names none."""
    vocabulary = PHRASES if mechanism is None else phrases(mechanism)
    named = _phrases(description, vocabulary)
    if not named:
        raise ValueError(f"names no body motion (use the words: {', '.join(vocabulary)})")
    missing = [d for d, _ in named if d not in dofs]
    if missing:
        raise ValueError(f"names {', '.join(missing)}, which this model does not have")
    t = np.zeros(len(dofs))
    for dof, role in named:
        t[list(dofs).index(dof)] = WEIGHTS[role]
    return t


def assign(targets, shapes, dofs, strict=True, mechanism=None):
    """Mode index for each target (one-to-one, by MAC of |shape| with the template; descriptions
    read in the words of ``mechanism``, as :func:`template` does).

    Returns (indices, macs); with ``strict``, raises ValueError naming a target that matches
    no mode.
    """
    from scipy.optimize import linear_sum_assignment

    temps = []
    for t in targets:
        if t.shape is not None:
            if len(t.shape) != len(dofs):
                raise ValueError(f"{t.key}: shape has {len(t.shape)} values, the model {len(dofs)} DOFs")
            temps.append(np.asarray(t.shape, float))
            continue
        try:
            temps.append(template(t.description, dofs, mechanism))
        except ValueError as exc:
            raise ValueError(f"{t.key} ({t.description!r}) {exc}") from None
    temps = np.array(temps)
    score = mac(np.abs(temps).T, np.abs(shapes).T)          # (targets, modes)
    rows, cols = linear_sum_assignment(-score)
    idx = np.empty(len(targets), int)
    idx[rows] = cols
    for k, t in enumerate(targets):
        if strict and score[k, idx[k]] < MIN_MAC:
            best = int(np.argmax(score[k]))
            raise ValueError(f"{t.key} ({t.description!r}) matches no mode of the model "
                             f"(best MAC {score[k, best]:.2f}, with mode {best + 1})")
    return idx, score[np.arange(len(targets)), idx]


def match(targets, modes, dofs, strict=True, mechanism=None):
    """[(target, mode index, {quantity: the model's value})] for modes (a ModalResult); the
    descriptions read in the words of ``mechanism`` (default the paper's motorcycle's)."""
    idx, _ = assign(targets, modes.mode_shapes, dofs, strict=strict, mechanism=mechanism)
    return [(t, int(k), {"undamped_hz": float(modes.undamped_hz[k]), "damped_hz": float(modes.damped_hz[k]),
                         "damping_ratio": float(modes.damping_ratio[k])}) for t, k in zip(targets, idx)]


def shipped_targets() -> list:
    """Names of the target sets shipped with isoride (e.g. ``"paper-table1"``)."""
    from ..core.config import shipped_names

    return shipped_names("targets")


def resolve_targets_path(name_or_path) -> Path:
    """The targets file a name or path means: an existing path, else a shipped set's file
    (``"paper-table1"``), by :func:`isoride.core.config.resolve_path`'s rule."""
    from ..core.config import resolve_path

    return resolve_path(name_or_path, "targets")


def load_targets(path) -> TargetSet:
    """Read a targets file (``[[mode]]`` and ``[[rigid_mode]]`` tables); every problem is a
    :class:`ConfigError` naming the file, the key and what is wrong."""
    from ..core.config import read_toml

    path = resolve_targets_path(path)     # a path, or a shipped set's name
    data = read_toml(path)

    def fail(key, problem):
        raise ConfigError(path, key, problem)

    for key in data:
        if key not in ("source", "mode", "rigid_mode"):
            fail(format_key((key,)), "unknown table; allowed: source, mode, rigid_mode")
    source = data.get("source", {})
    if not isinstance(source, dict):
        fail("source", "expected a table")
    for k in source:
        if k != "title":
            fail(format_key(("source", k)), "unknown key; allowed: title")
    title = source.get("title", path.stem)
    if not isinstance(title, str) or len(title) > 200 or "\n" in title:
        fail("source.title", "expected a one-line text")
    targets = []
    allowed = {"description", "shape", *QUANTITIES, "fit", "note"}
    for table, twin in (("mode", "isolated"), ("rigid_mode", "rigid")):
        entries = data.get(table, [])
        if not isinstance(entries, list):
            fail(table, f"expected an array of tables [[{table}]]")
        for i, entry in enumerate(entries):
            key = f"{table}[{i}]"
            if not isinstance(entry, dict):
                fail(key, f"expected a table, got {str(entry)[:40]!r}")
            for k in entry:
                if k not in allowed:
                    fail(f"{key}.{format_key((k,))}", f"unknown key; allowed: {', '.join(sorted(allowed))}")
            if "description" not in entry and "shape" not in entry:
                fail(key, "needs a description or a shape to tie it to a mode")
            for k in ("description", "note"):
                if not isinstance(entry.get(k, ""), str):
                    fail(f"{key}.{k}", "expected a string")
            if not isinstance(entry.get("fit", True), bool):
                fail(f"{key}.fit", "expected true or false")
            values = {}
            for q in QUANTITIES:
                if q in entry:
                    v = entry[q]
                    if isinstance(v, str) and q.endswith("_hz"):           # a frequency with its unit
                        from ..core.units import UnitSyntaxError, parse_quantity

                        try:
                            v = parse_quantity(v, "Hz")
                        except (UnitSyntaxError, ValueError) as exc:
                            fail(f"{key}.{q}", f"a bare number in Hz or a value with its unit ('1.59 Hz'): {exc}")
                    if isinstance(v, bool) or not isinstance(v, (int, float)) or abs(v) > 1e12 \
                            or not math.isfinite(v):      # (abs first: math.isfinite overflows on huge ints)
                        fail(f"{key}.{q}", f"must be a finite number{' (a ratio, no unit)' if q == 'damping_ratio' else ''}, "
                                           f"got {str(v)[:40]!r}")
                    if q.endswith("_hz") and v <= 0:
                        fail(f"{key}.{q}", f"a frequency must be positive, got {v!r}")
                    if q == "damping_ratio" and v < 0:
                        fail(f"{key}.{q}", f"must not be negative, got {v!r}")
                    values[q] = float(v)
            if not values:
                fail(key, f"gives none of {', '.join(QUANTITIES)}")
            if values.get("damping_ratio", 0) >= 1 and "damped_hz" in values:
                fail(f"{key}.damping_ratio", f"{values['damping_ratio']:g} >= 1 means no oscillation, but the "
                                             f"mode has a damped frequency of {values['damped_hz']:g} Hz")
            shape = entry.get("shape")
            if shape is not None:
                if (not isinstance(shape, list) or not shape or len(shape) > 64
                        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in shape)
                        or not all(math.isfinite(v) and abs(v) < 1e12 for v in shape)
                        or not any(v != 0 for v in shape)):
                    fail(f"{key}.shape", "must be a list of finite numbers, one per DOF, not all zero")
                shape = tuple(float(v) for v in shape)
            targets.append(Target(twin, i, str(entry.get("description", "")), shape, values,
                                  entry.get("fit", True), entry.get("note", "")))
    if not targets:
        fail(None, "no [[mode]] or [[rigid_mode]] targets")
    return TargetSet(str(path), title, tuple(targets))
