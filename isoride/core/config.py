"""Model configs: TOML files with units, validated into SI parameter values.

A value is either a string with units ("358.5 N/mm", parsed with pint) or a bare number in SI.
Every problem is reported as a :class:`~isoride.errors.ConfigError` naming the file, the key
and what is wrong.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from .errors import ConfigError
from .topology import KINEMATICS, MAX_ISOLATORS, MOUNTS, Topology

__all__ = ["ModelConfig", "load_config", "parse_config", "shipped_models", "resolve_model_path"]


# kind -> (pint unit the value is converted to, human name, example)
KINDS = {
    "mass": ("kg", "a mass", "200 kg"),
    "inertia": ("kg*m^2", "an inertia", "38 kg*m^2"),
    "length": ("m", "a length", "325 mm"),
    "stiffness": ("N/m", "a stiffness (force/length)", "358.5 N/mm"),
    "damping": ("N*s/m", "a damping constant (force*time/length)", "500 N*s/m"),
    "angle": ("rad", "an angle", "5 deg"),
}

SCHEMA = {
    "model": {"name": "str", "kinematics": "str", "powertrain": "str", "description": "str?"},
    "sprung": {"mass": "mass", "inertia": "inertia", "wheelbase": "length",
               "rear_contact_to_cg": "length"},
    "front_unsprung": {"mass": "mass"},
    "rear_unsprung": {"mass": "mass"},
    "front_suspension": {"stiffness": "stiffness", "damping": "damping"},
    "rear_suspension": {"stiffness": "stiffness", "damping": "damping"},
    "front_tyre": {"stiffness": "stiffness", "damping": "damping"},
    "rear_tyre": {"stiffness": "stiffness", "damping": "damping"},
    "powertrain": {"mass": "mass", "inertia": "inertia", "cg_offset": "length[2]?"},
    "swingarm": {"pivot": "length[2]", "stiffness": "stiffness", "damping": "damping",
                 "angle": "angle"},
    "seat": {"position": "length[2]"},
}
ISOLATOR_SCHEMA = {"name": "str", "position": "length[2]", "stiffness": "stiffness[2]",
                   "damping": "damping[2]", "angle": "angle?"}
OPTIONAL_TABLES = {"seat", "isolators"}
# Tables validated by their own modules from ModelConfig.raw (isoride.core.engine reads [engine]).
EXTENSION_TABLES = ("engine",)
POSITIVE = {"mass", "inertia", "stiffness"}
NON_NEGATIVE = {"damping"}
DEFAULT_SEAT = (0.0, 0.0)


@lru_cache(maxsize=1)
def _units():
    import pint  # imported on first use: keeps `import isoride` fast

    return pint.UnitRegistry()


def _fmt_key(path) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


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


class _Reader:
    def __init__(self, source):
        self.source = source

    def fail(self, path, problem):
        raise ConfigError(self.source, _fmt_key(path), problem)

    def scalar(self, path, value, kind):
        unit, what, example = KINDS[kind]
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.fail(path, f"expected {what} such as '{example}', got {value!r}")
        if isinstance(value, str):
            ureg = _units()
            try:
                q = ureg.Quantity(value)
            except Exception as exc:  # pint raises several unrelated types
                self.fail(path, f"cannot read {value!r} as a quantity ({exc})")
            if not isinstance(q, ureg.Quantity):
                q = ureg.Quantity(q)
            target = ureg.Quantity(1, unit)
            if q.dimensionality != target.dimensionality:
                got = "a pure number" if q.dimensionless else f"{q.dimensionality}"
                self.fail(path, f"expected {what} such as '{example}', got {value!r} ({got})")
            number = float(q.to(unit).magnitude)
        else:
            number = float(value)
        if not math.isfinite(number):
            self.fail(path, f"must be finite, got {value!r}")
        if kind in POSITIVE and number <= 0:
            self.fail(path, f"must be positive, got {value!r}")
        if kind in NON_NEGATIVE and number < 0:
            self.fail(path, f"must not be negative, got {value!r}")
        return number

    def value(self, path, value, spec):
        kind = spec.rstrip("?")
        if kind == "str":
            if not isinstance(value, str):
                self.fail(path, f"expected a string, got {value!r}")
            return value
        if kind.endswith("[2]"):
            if not isinstance(value, list) or len(value) != 2:
                self.fail(path, f"expected a list of two values [x, y], got {value!r}")
            return tuple(self.scalar((*path, i), v, kind[:-3]) for i, v in enumerate(value))
        return self.scalar(path, value, kind)

    def table(self, path, table, schema):
        if not isinstance(table, dict):
            self.fail(path, f"expected a table, got {table!r}")
        for key in table:
            if key not in schema:
                self.fail((*path, key), f"unknown key; allowed: {', '.join(schema)}")
        out = {}
        for key, spec in schema.items():
            if key not in table:
                if not spec.endswith("?"):
                    self.fail((*path, key), "missing")
                continue
            out[key] = self.value((*path, key), table[key], spec)
        return out


def parse_config(data: dict, source="<config>") -> ModelConfig:
    """Validate a config already read from TOML (a dict) into a :class:`ModelConfig`."""
    r = _Reader(source)
    for key in data:
        if key not in SCHEMA and key not in ("isolators", *EXTENSION_TABLES):
            r.fail((key,), f"unknown table; allowed: {', '.join([*SCHEMA, 'isolators', *EXTENSION_TABLES])}")
    tables = {}
    for key, schema in SCHEMA.items():
        if key not in data:
            if key not in OPTIONAL_TABLES:
                r.fail((key,), "missing table")
            continue
        tables[key] = r.table((key,), data[key], schema)

    model = tables["model"]
    if model["kinematics"] not in KINEMATICS:
        r.fail(("model", "kinematics"), f"must be one of {', '.join(KINEMATICS)}, got {model['kinematics']!r}")
    if model["powertrain"] not in MOUNTS:
        r.fail(("model", "powertrain"), f"must be one of {', '.join(MOUNTS)}, got {model['powertrain']!r}")

    raw_isolators = data.get("isolators", [])
    if not isinstance(raw_isolators, list):
        r.fail(("isolators",), "expected an array of tables [[isolators]]")
    isolators = [r.table(("isolators", i), t, ISOLATOR_SCHEMA) for i, t in enumerate(raw_isolators)]
    if model["powertrain"] == "rigid" and isolators:
        r.fail(("isolators",), "a rigid powertrain has no isolators: remove them or set powertrain = \"isolated\"")
    if model["powertrain"] == "isolated" and not isolators:
        r.fail(("isolators",), "an isolated powertrain needs at least one [[isolators]] entry")
    if len(isolators) > MAX_ISOLATORS:
        r.fail(("isolators",), f"at most {MAX_ISOLATORS} isolators are supported, got {len(isolators)}")
    seen = {}
    for i, iso in enumerate(isolators):
        if iso["name"] in seen:
            r.fail(("isolators", i, "name"), f"duplicate isolator name {iso['name']!r} (also isolators[{seen[iso['name']]}])")
        seen[iso["name"]] = i
        iso.setdefault("angle", 0.0)

    sprung = tables["sprung"]
    if sprung["wheelbase"] <= 0:
        r.fail(("sprung", "wheelbase"), f"must be positive, got {data['sprung']['wheelbase']!r}")
    if not 0 < sprung["rear_contact_to_cg"] < sprung["wheelbase"]:
        r.fail(("sprung", "rear_contact_to_cg"), "must lie strictly between 0 and the wheelbase")

    topology = Topology(model["kinematics"], model["powertrain"], len(isolators))
    powertrain = tables["powertrain"]
    powertrain.setdefault("cg_offset", (0.0, 0.0))
    if not topology.has_cg_offset and any(powertrain["cg_offset"]):
        r.fail(("powertrain", "cg_offset"),
               "paper kinematics takes the powertrain CoM at the sprung CoM: "
               "use kinematics = \"rigid-body\" or set cg_offset to zero")

    seat = tables.get("seat", {}).get("position", DEFAULT_SEAT)
    b, p = sprung["rear_contact_to_cg"], sprung["wheelbase"]
    if not -b < seat[0] < p - b:
        r.fail(("seat", "position", 0), f"the seat must lie within the wheelbase: {-b:g} m < x < {p - b:g} m from the sprung CoM")

    values = {}
    for par in topology.parameters:
        node = {**tables, "isolators": isolators}
        for part in par.key:
            node = node[part]
        values[par.name] = float(node)
    return ModelConfig(
        name=model["name"], topology=topology, values=values,
        isolator_names=tuple(iso["name"] for iso in isolators), seat=tuple(seat),
        description=model.get("description", ""), source=str(source), raw=data,
    )


def models_dir() -> Path:
    """The folder of shipped model configs (``models/`` in the source tree)."""
    from importlib.resources import files

    return Path(str(files("isoride.models")))


def shipped_models() -> list[str]:
    """Names of the model configs shipped with isoride."""
    return sorted(p.stem for p in models_dir().glob("*.toml"))


def resolve_model_path(name_or_path) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    shipped = models_dir() / f"{name_or_path}.toml"
    if shipped.exists():
        return shipped
    raise ConfigError(name_or_path, None,
                      f"no such file, and not a shipped model (shipped: {', '.join(shipped_models())})")


def load_config(name_or_path) -> ModelConfig:
    """Read and validate a config file, or a shipped model by name (e.g. ``"kaul2019"``)."""
    path = resolve_model_path(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(path, None, f"cannot read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, None, f"not valid TOML: {exc}") from None
    return parse_config(data, source=path)
