"""Model configs: TOML files with units, validated against the parameter spec into SI values.

A value is a string with a unit (``"358.5 N/mm"``, ``"5 deg"``) or a bare number in SI units
(kg, kg*m^2, m, N/m, N*s/m, rad). A string without a unit is refused for every kind. Which
keys a config has, their kinds, defaults and plausible ranges all come from the spec
(:mod:`isoride.core.spec`). Every problem is reported as a
:class:`~isoride.core.errors.ConfigError` naming the file, the key and what is wrong.

Shipped files (models, studies, target sets: :data:`SHIPPED`) are found by name wherever a
path is taken, by one rule (:func:`resolve_path`).
"""
from __future__ import annotations

import os
import re
import stat
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .contacts import CONTACT_TABLES, parse_contacts
from .engine import parse_engine
from .errors import ConfigError
from .extras import STRUCTURAL_KEYS, parse_extras
from .mounts import MOUNT_KEYS, mount_layout, mount_values, parse_mounts
from .points import parse_points
from .spec import CONFIG_FIELDS, SPEC, Spec, format_key
from .topology import KINEMATICS, MAX_ISOLATORS, MOUNTS, Topology
from .units import DimensionError, UnitSyntaxError, parse_quantity

__all__ = ["ModelConfig", "load_config", "parse_config", "read_toml", "read_scalar", "shipped_models",
           "resolve_model_path", "resolve_path", "shipped_names", "shipped_dir", "SHIPPED", "ShippedKind",
           "MAX_CONFIG_BYTES"]

MODEL_TABLE = {"name": True, "kinematics": True, "powertrain": True, "description": False, "extends": False}
MAX_EXTENDS = 4                # depth of a chain of configs extending one another
# Tables validated by their own modules from ModelConfig.raw (isoride.core.engine reads [engine],
# isoride.core.contacts the nonlinear elements and load cases).
EXTENSION_TABLES = ("engine", "points", *CONTACT_TABLES)
DEFAULT_SEAT = (0.0, 0.0)
MAX_CONFIG_BYTES = 1 << 20     # a config is a few kB; anything past 1 MiB is not one
MAX_TEXT = 200                 # characters in a name or description line


def _show(value) -> str:
    """A config value for a message: its repr, cut short."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class ModelConfig:
    """A validated config: its topology and every parameter value in SI units."""

    name: str
    topology: Topology
    values: dict
    isolator_names: tuple = ()
    seat: tuple = DEFAULT_SEAT
    description: str = ""
    source: str = "<config>"
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    def parameter_vector(self):
        import numpy as np

        return np.array([self.values[n] for n in self.topology.parameter_names], dtype=float)


def read_scalar(source, path, value, par) -> float:
    """One config value of the spec entry ``par``, in SI units (raises :class:`ConfigError`).

    A string needs a unit; a bare number is SI. The value must be finite, follow the kind's
    sign rule and lie in its plausible range.
    """
    kind = par.kind
    where = format_key(path)
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ConfigError(source, where, f"expected {kind.what} such as '{kind.example}', got {_show(value)}")
    if isinstance(value, str):
        try:
            number = parse_quantity(value, kind.unit)
        except DimensionError as exc:
            raise ConfigError(source, where, f"expected {kind.what} such as '{kind.example}', got "
                                             f"{_show(value)}: it is {exc.got}") from None
        except UnitSyntaxError as exc:
            hint = (f"; for degrees write '{value.strip()} deg'" if kind.name == "angle" and str(exc) == "has no unit"
                    else "")
            raise ConfigError(source, where, f"cannot read {_show(value)} as {kind.what} such as "
                                             f"'{kind.example}': {exc}{hint}") from None
    elif isinstance(value, int) and abs(value) > 1 << 64:
        raise ConfigError(source, where, f"the number {str(value)[:12]}... ({len(str(abs(value)))} digits) "
                                         f"is not {kind.what}")
    else:
        number = float(value)
    problem = par.problem(number)
    if problem:
        shown = _show(value) if isinstance(value, str) else f"{number:g} {kind.unit}"
        hint = ""
        if kind.name == "angle" and not isinstance(value, str) and problem.startswith("is not"):
            hint = f"; a bare number is in radians, for degrees write '{number:g} deg'"
        raise ConfigError(source, where, f"{problem}, got {shown}{hint}")
    return number


class _Reader:
    def __init__(self, source):
        self.source = source

    def fail(self, path, problem):
        raise ConfigError(self.source, format_key(path), problem)

    def table(self, path, node, allowed, what="table"):
        if not isinstance(node, dict):
            self.fail(path, f"expected a {what}, got {_show(node)}")
        for key in node:
            if key not in allowed:
                self.fail((*path, key), f"unknown key; allowed: {', '.join(allowed)}")
        return node

    def text(self, path, value, required=True):
        if not isinstance(value, str):
            self.fail(path, f"expected a string, got {_show(value)}")
        if (required and not value.strip()) or len(value) > MAX_TEXT or any(c in value for c in "\r\n\x00"):
            self.fail(path, f"expected a one-line text of at most {MAX_TEXT} characters")
        return value


def _layout(entries):
    """{table path: {key: [entry or None per component] or entry}} for a list of (path, entry)."""
    tables = {}
    for path, item in entries:
        *table, key = path
        index = None
        if isinstance(key, int):
            *table, key = table
            index = path[-1]
        keys = tables.setdefault(tuple(table), {})
        if index is None:
            keys[key] = item
        else:
            slots = keys.setdefault(key, [])
            slots.extend([None] * (index + 1 - len(slots)))
            slots[index] = item
    return tables


def _read_tables(r: _Reader, data: dict, items) -> dict:
    """{path: SI value} for every (path, entry) in ``items``, with the spec's defaults."""
    out = {}
    for table, keys in _layout(items).items():
        node = data
        for k, part in enumerate(table):
            node = node.get(part) if isinstance(node, dict) else node[part]
            if node is None:
                break
        if node is None:
            required = [p for e in keys.values() for p in (e if isinstance(e, list) else [e]) if p.default is None]
            if required:
                r.fail(table, "missing table")
            node = {}
        structural = STRUCTURAL_KEYS.get(table[0], ()) if len(table) == 2 else ()
        r.table(table, node, [*keys, *(["name", *MOUNT_KEYS] if table[:1] == ("isolators",) else []), *structural])
        for key, slot in keys.items():
            path = (*table, key)
            parts = slot if isinstance(slot, list) else [slot]
            if key not in node:
                if any(p.default is None for p in parts):
                    r.fail(path, "missing")
                values = [p.default for p in parts]
            elif isinstance(slot, list):
                raw = node[key]
                if not isinstance(raw, list) or len(raw) != len(slot):
                    shape = "two values [x, y]" if len(slot) == 2 else f"{len(slot)} values"
                    r.fail(path, f"expected a list of {shape}, got {_show(raw)}")
                values = [read_scalar(r.source, (*path, i), v, p) for i, (v, p) in enumerate(zip(raw, slot))]
            else:
                values = [read_scalar(r.source, path, node[key], slot)]
            if isinstance(slot, list):
                out.update({(*path, i): v for i, v in enumerate(values)})
            else:
                out[path] = values[0]
    return out


def parse_config(data: dict, source="<config>", spec: Spec = SPEC) -> ModelConfig:
    """Validate a config already read from TOML (a dict) into a :class:`ModelConfig`.

    Parameters
    ----------
    data : dict
        The TOML document.
    source : str or Path
        Where it came from, for messages.
    spec : Spec, optional
        The parameter spec (default: isoride's).

    Raises
    ------
    ConfigError
        Naming the file, the key and the problem.
    """
    r = _Reader(source)
    if not isinstance(data, dict):
        r.fail((), f"expected a TOML document (a table), got {_show(data)}")
    merged = with_base(data, source)
    if merged is data:
        return _parse_merged(data, source, spec)
    try:
        return _parse_merged(merged, source, spec)
    except ConfigError as exc:
        base = _faulty_base(data, source, exc, spec)
        if base is not None:
            raise ConfigError(base.source, base.key, f"{base.problem} (inherited by {Path(str(source)).name})") from None
        inherited = _inherited_entry(data, source, exc)
        if inherited is None:
            raise
        table, entry, base = inherited
        drop = f", or drop it there with {entry} = \"none\"" if table in ("snubbers", "bump_stops") else ""
        here = Path(str(source)).name
        raise ConfigError(exc.source, exc.key, f"{exc.problem}; {table}.{entry} comes from {Path(base).name}, "
                          f"which {here} extends: give {table}.{entry} in {here}{drop}") from None


def _inherited_entry(data, source, exc):
    """(table, entry, the base config that sets it) of the key ``exc`` names where the config
    ``data`` itself does not set it, as a table's entries are merged from its base one by one
    (``snubbers.rear``); else None (its own key, or one of an array of tables, which a config
    replaces whole)."""
    if exc.source != str(source) or not exc.key:
        return None
    parts = re.split(r"[.\[]", exc.key)
    if len(parts) < 2 or not re.fullmatch(r"[A-Za-z0-9_-]+", parts[1]):
        return None
    table, entry = parts[0], parts[1]
    own = data.get(table)
    if own is not None and (not isinstance(own, dict) or entry in own):
        return None
    for path, raw in _bases(data, source):               # the nearest base that sets it
        if raw is None:
            return None
        if isinstance(raw.get(table), dict) and entry in raw[table]:
            return table, entry, path
    return None


def _bases(raw, source):
    """(path, document or None where it cannot be read) of each config down the ``extends`` chain
    of the document ``raw`` read from ``source``, nearest first, at most MAX_EXTENDS, up to the first
    that cannot be found or read."""
    for _ in range(MAX_EXTENDS):
        model = raw.get("model")
        name = model.get("extends") if isinstance(model, dict) else None
        if not isinstance(name, str) or not name.strip():
            return
        try:
            path = _base_path(name, source, "model.extends")
        except ConfigError:
            return
        try:
            raw = read_toml(path) if path.is_file() else None
        except (ConfigError, OSError):
            raw = None
        yield path, raw
        if raw is None:
            return
        source = path


def _faulty_base(data, source, exc, spec):
    """The ConfigError the config that ``data`` extends gives on its own, where it is ``exc``'s
    (the same key, the same problem): the fault is the base's, not the value's the config sets;
    else None."""
    if exc.source != str(source) or not exc.key:
        return None
    try:
        path = _base_path(data["model"]["extends"], source, "model.extends")
        parse_config(read_toml(path), source=path, spec=spec)
    except ConfigError as own:
        if own.key == exc.key and own.problem.startswith(exc.problem):
            return own
    return None


def _parse_merged(data: dict, source, spec: Spec) -> ModelConfig:
    """:func:`parse_config` of a config with its base merged in."""
    r = _Reader(source)
    tables = {p.path[0] for p in spec.parameters(Topology("rigid-body", "isolated", 1, spec))}
    tables |= {p.path[0] for p in CONFIG_FIELDS}
    allowed = ["model", *sorted(tables - {"isolators"}, key=_table_order(spec)), "isolators", *STRUCTURAL_KEYS,
               *EXTENSION_TABLES]
    for key in data:
        if key not in allowed:
            r.fail((key,), f"unknown table; allowed: {', '.join(allowed)}")
    if "model" not in data:
        r.fail(("model",), "missing table")
    model = r.table(("model",), data["model"], list(MODEL_TABLE))
    for key, required in MODEL_TABLE.items():
        if key not in model:
            if required:
                r.fail(("model", key), "missing")
            continue
        r.text(("model", key), model[key], required)
    if model["kinematics"] not in KINEMATICS:
        r.fail(("model", "kinematics"), f"must be one of {', '.join(KINEMATICS)}, got {_show(model['kinematics'])}")
    if model["powertrain"] not in MOUNTS:
        r.fail(("model", "powertrain"), f"must be one of {', '.join(MOUNTS)}, got {_show(model['powertrain'])}")

    raw_isolators = data.get("isolators", [])
    if not isinstance(raw_isolators, list):
        r.fail(("isolators",), "expected an array of tables [[isolators]]")
    if model["powertrain"] == "rigid" and raw_isolators:
        r.fail(("isolators",), "a rigid powertrain has no isolators: remove them or set powertrain = \"isolated\"")
    if model["powertrain"] == "isolated" and not raw_isolators:
        r.fail(("isolators",), "an isolated powertrain needs at least one [[isolators]] entry")
    if len(raw_isolators) > MAX_ISOLATORS:
        r.fail(("isolators",), f"at most {MAX_ISOLATORS} isolators are supported, got {len(raw_isolators)}")
    names = {}
    for i, iso in enumerate(raw_isolators):
        if not isinstance(iso, dict):
            r.fail(("isolators", i), f"expected a table, got {_show(iso)}")
        if "name" not in iso:
            r.fail(("isolators", i, "name"), "missing")
        name = r.text(("isolators", i, "name"), iso["name"])
        if name in names:
            r.fail(("isolators", i, "name"), f"duplicate isolator name {name!r} (also isolators[{names[name]}])")
        names[name] = i

    extras = parse_extras(data, source, model["kinematics"], model["powertrain"] == "isolated", len(raw_isolators))
    layout = mount_layout(data, source) if model["powertrain"] == "isolated" else ()
    topology = Topology(model["kinematics"], model["powertrain"], len(raw_isolators), spec, extras, layout)
    params = topology.kernel_parameters
    unused = spec.unused(topology)
    items = [(p.path, p) for p in (*params, *(p for p, _ in unused), *CONFIG_FIELDS)]
    read = _read_tables(r, data, items)
    for par, group in unused:
        if read[par.path] != 0:
            r.fail(par.path[:2] if isinstance(par.path[-1], int) else par.path, group.unused)

    values = {p.name: read[p.path] for p in params}
    mounted = mount_values(data, source)
    for par in topology.parameters[len(params):]:
        problem = par.problem(mounted[par.name])
        if problem:
            r.fail(par.path, f"{problem}, got {mounted[par.name]:g} {par.unit}")
        values[par.name] = mounted[par.name]
    for rel in spec.relations:
        if rel.small in values and rel.large in values and not values[rel.small] < values[rel.large]:
            par = next(p for p in params if p.name == rel.small)
            r.fail(par.path, f"{rel.message} ({values[rel.large]:g} {par.unit}), got {values[rel.small]:g} {par.unit}")

    seat = tuple(read[f.path] for f in CONFIG_FIELDS)
    b, p = values.get("b", 0.0), values.get("p", 0.0)
    if "p" in values and not -b < seat[0] < p - b:
        r.fail(("seat", "position", 0), f"the seat must lie within the wheelbase: {-b:g} m < x < {p - b:g} m "
                                        "from the sprung CoM")
    _check_extension_tables(data, source)
    return ModelConfig(
        name=model["name"], topology=topology, values=values, isolator_names=tuple(names), seat=seat,
        description=model.get("description", ""), source=str(source), raw=data,
    )


def _base_path(name: str, source, where: str) -> Path:
    """The config that ``extends = name`` in ``source`` names: a file beside it, or a shipped model."""
    folder = Path(str(source)).parent if str(source) != "<config>" else Path.cwd()
    try:
        if (folder / name).is_file():
            return folder / name
    except OSError:             # a name too long for a path: not a file
        pass
    try:
        return resolve_model_path(name)
    except ConfigError as exc:
        raise ConfigError(source, where, f"{name!r}: {exc.problem}") from None


def with_base(data: dict, source, depth: int = 0) -> dict:
    """The config with the one it names in ``[model] extends`` under it.

    ``extends`` is a shipped model's name or a path relative to the config's folder. The
    config's tables override the base's key by key; its arrays of tables (``[[isolators]]``,
    ``[[bodies]]`` ...) replace the base's whole.
    """
    model = data.get("model")
    if not isinstance(model, dict) or "extends" not in model:
        return data
    where = "model.extends"
    name = model["extends"]
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(source, where, f"expected the name or path of a config, got {_show(name)}")
    if depth >= MAX_EXTENDS:
        raise ConfigError(source, where, f"configs extend one another more than {MAX_EXTENDS} deep (a cycle?)")
    path = _base_path(name, source, where)
    try:
        raw = read_toml(path)
    except ConfigError as exc:                  # not a config: say which key named it
        raise ConfigError(source, where, f"{name!r} is not a config: {exc}") from None
    base = _files_rebased(with_base(raw, path, depth + 1), Path(path).resolve().parent)
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    merged["model"] = {k: v for k, v in merged["model"].items() if k != "extends"}
    return merged


def files_read(path) -> list:
    """[(what, path)] of the files loading the config ``path`` reads besides itself: each config
    down its ``extends`` chain, and every ``file = "..."`` any of them names (a road profile, a
    mount's table), each resolved as loading resolves it, so that no output overwrites one. What
    cannot be read is left out, and so is a stream (a pipe is read once, by the command itself):
    loading the config says what is wrong with it."""
    source = Path(path)
    try:
        if not source.is_file():
            return []
        raw = read_toml(source)
    except (ConfigError, OSError):
        return []
    out = _files_named(raw, source.name, source.parent)         # from its folder as named
    for base, base_raw in _bases(raw, source):
        out.append((f"the config {source.name} extends", base))
        if base_raw is not None:                                   # a base's from its real folder (_files_rebased)
            out += _files_named(base_raw, base.name, base.resolve().parent)
        source = base
    return out


def _files_named(node, name, folder, where="") -> list:
    """[(what, path)] of every ``file = "..."`` in the document ``node`` of the config ``name``,
    from ``folder``."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            if k == "file" and isinstance(v, str) and v.strip():
                out.append((f"{where + '.' if where else ''}file in {name}", folder / v))
            else:
                out += _files_named(v, name, folder, f"{where}.{k}" if where else k)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _files_named(v, name, folder, f"{where}[{i}]")
    return out


def is_relative_file(key, value) -> bool:
    """Whether a config entry ``key = value`` names a file by a path relative to the config's folder
    (a road profile's CSV, a mount's measured table: ``file = "..."``)."""
    return key == "file" and isinstance(value, str) and bool(value.strip()) and not Path(str(value)).is_absolute()


def _files_rebased(node, folder: Path):
    """``node`` with every relative ``file = "..."`` (:func:`is_relative_file`) made a path from
    ``folder``: a base config's files stay relative to the base, not to the config that extends it."""
    if isinstance(node, dict):
        return {k: (str(folder / v) if is_relative_file(k, v) else _files_rebased(v, folder)) for k, v in node.items()}
    if isinstance(node, list):
        return [_files_rebased(v, folder) for v in node]
    return node


def _check_extension_tables(data: dict, source) -> None:
    """Tables with validators of their own fail when the config loads, not when first used."""
    if "engine" in data:
        parse_engine(data["engine"], source)
    if "points" in data:
        parse_points(data["points"], source)
    if any(t in data for t in CONTACT_TABLES):
        parse_contacts(data, source)
    cases = data.get("load_cases")
    if isinstance(cases, dict) and "engine" not in data:        # a run-down shakes with the engine's orders
        for name, entry in cases.items():
            if isinstance(entry, dict) and entry.get("kind") in ("rundown", "runup"):
                raise ConfigError(source, f"load_cases.{name}.kind", f"a {entry['kind']} needs the config's "
                                  "[engine] table (its shaking orders and idle speed), and this config has none")
    parse_mounts(data, source)


def _table_order(spec):
    order = [p.path[0] for p in spec.parameters(Topology("rigid-body", "isolated", 1, spec))]
    order += [p.path[0] for p in CONFIG_FIELDS]
    return lambda name: order.index(name)


def models_dir() -> Path:
    """The folder of shipped model configs (``models/`` in the source tree)."""
    from importlib.resources import files

    return Path(str(files("isoride.models")))


@dataclass(frozen=True)
class ShippedKind:
    """A kind of file that ships with isoride and is found by name."""

    folder: tuple        # its folder under isoride.models (models/ in the source tree)
    noun: str            # what one is called in messages
    plural: str
    argument: str        # where the command line takes one
    title: tuple         # the TOML key of its one-line description, for `isoride list`


# Every kind of shipped file: adding a kind is one line here (and its package in pyproject.toml).
SHIPPED = {
    "model": ShippedKind((), "model", "models", "CONFIG", ("model", "description")),
    "study": ShippedKind(("studies",), "study", "studies", "optimize --study", ("study", "description")),
    "targets": ShippedKind(("targets",), "target set", "target sets", "--targets", ("source", "title")),
}


def _kind(kind: str) -> ShippedKind:
    try:
        return SHIPPED[kind]
    except (KeyError, TypeError):
        raise ValueError(f"unknown kind of shipped file {kind!r}; known: {', '.join(SHIPPED)}") from None


def shipped_dir(kind: str = "model") -> Path:
    """The folder of the shipped files of ``kind`` (a key of :data:`SHIPPED`)."""
    return models_dir().joinpath(*_kind(kind).folder)


def shipped_names(kind: str = "model") -> list[str]:
    """Names of the shipped files of ``kind`` (a key of :data:`SHIPPED`), sorted."""
    return sorted(p.stem for p in shipped_dir(kind).glob("*.toml"))


def shipped_models() -> list[str]:
    """Names of the model configs shipped with isoride."""
    return shipped_names("model")


def resolve_path(name_or_path, kind: str = "model") -> Path:
    """The file a command-line or API argument means, for every kind of shipped file alike.

    An existing path wins. Otherwise a relative path that is a bare name (``kaul2019``,
    ``kaul2019.toml``) or lies where the shipped file lies in the source tree
    (``models/studies/kaul2019-isolators.toml``) means the shipped file of that name.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A path, or the name of a shipped file.
    kind : str
        A key of :data:`SHIPPED`: ``"model"``, ``"study"`` or ``"targets"``.

    Raises
    ------
    ConfigError
        Where neither exists, listing what ships.
    """
    what = _kind(kind)
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise ConfigError(repr(name_or_path), None, f"expected a config path or the name of a shipped {what.noun}")
    path = Path(name_or_path)
    try:
        if path.exists():
            return path
    except OSError:                 # e.g. a name too long: read_toml names the problem
        return path
    names = shipped_names(kind)
    stem = path.name[:-len(".toml")] if path.suffix == ".toml" else path.name
    where = ("models", *what.folder)
    parent = path.parent.parts
    if not path.is_absolute() and (not parent or parent[-len(where):] == where) and stem in names:
        return shipped_dir(kind) / f"{stem}.toml"
    raise ConfigError(name_or_path, None, f"cannot read: No such file, and not the name of a shipped {what.noun} "
                                          f"(shipped: {', '.join(names) or 'none'}; isoride list shows them)")


def resolve_model_path(name_or_path) -> Path:
    """The config file a name or path means (see :func:`resolve_path`)."""
    return resolve_path(name_or_path, "model")


def read_toml(path, limit: int = MAX_CONFIG_BYTES) -> dict:
    """Read a TOML file: at most ``limit`` bytes, UTF-8; every failure is a :class:`ConfigError`.

    Parameters
    ----------
    path : str or Path
        The file (a regular file or a pipe; devices and folders are refused).
    limit : int
        Largest size accepted, bytes.
    """
    path = Path(path)
    try:
        mode = os.stat(path).st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
            raise ConfigError(path, None, "not a regular file")
        with open(path, "rb") as fh:
            blob = fh.read(limit + 1)
    except OSError as exc:
        raise ConfigError(path, None, f"cannot read: {exc.strerror or exc}") from None
    if len(blob) > limit:
        raise ConfigError(path, None, f"larger than {limit // 1024} KiB: not a config file")
    if blob.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(path, None, "is UTF-16 text: save it as UTF-8")
    try:
        text = blob.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(path, None, f"not UTF-8 text (byte 0x{blob[exc.start]:02x} at offset {exc.start}): "
                                      "save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:   # ValueError: integers past 4300 digits
        raise ConfigError(path, None, f"not valid TOML: {str(exc)[:200]}") from None
    except RecursionError:
        raise ConfigError(path, None, "not valid TOML: nested too deeply") from None


def load_config(name_or_path) -> ModelConfig:
    """Read and validate a config file, or a shipped model by name (e.g. ``"kaul2019"``)."""
    path = resolve_model_path(name_or_path)
    return parse_config(read_toml(path), source=path)
