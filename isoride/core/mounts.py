"""The ``mount`` keys of a config's ``[[isolators]]`` tables: frequency-dependent isolator axes.

An isolator axis is a spring k beside a damper c (Kelvin-Voigt) unless its table says otherwise:

    mount = { model = "fractional", tau = "0.5 ms", alpha = 0.25 }     # both axes
    mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"], ["60 N/mm", "20 N*s/m"]] }

``mount`` applies to both axes, ``mount_x`` / ``mount_y`` to one (and win over ``mount`` there).
The axis' stiffness (``stiffness = [kx, ky]``) stays its static stiffness K*(0), which statics
and the mass-spring check of every model use; its damping is replaced by the mount's.

- ``"kelvin-voigt"``: the axis' k and c (the default; no other keys).
- ``"fractional"``: K* = k (1 + (i w tau)^alpha): ``tau`` (a time), ``alpha`` (0 < alpha < 1).
- ``"maxwell"``: K* = k + sum k_i i w tau_i / (1 + i w tau_i), tau_i = c_i / k_i: ``branches``,
  a list of [stiffness, damping] pairs.
- ``"hydraulic"``: the inertia-track mount of :mod:`isoride.analysis.mounts`: ``c_r``, ``A_p``,
  ``C1``, ``C2``, ``I_i``, ``R_i``; its rubber stiffness k_r = k - A_p^2 / (C1 + C2) must be positive.
- ``"table"``: measured |K*| and delta from ``file`` (a CSV, relative to the config's folder, as
  ``isoride mount fit`` reads it), refused outside its band unless ``extrapolate = true``.

Values are strings with units or bare SI numbers, as everywhere in a config. Every problem is a
:class:`~isoride.core.errors.ConfigError` naming the file and the key.

Each value is a parameter of the model (:func:`isoride.core.spec.mount_parameter_entries`:
``iso1_tau``, ``iso1y_k2`` ...), after the kernel's in its parameter vector, so that it can be
calibrated, swept and scattered like any other; :func:`mount_layout` is the structure that
names them, :func:`mount_values` their values.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .errors import ConfigError
from .units import UnitSyntaxError, parse_quantity

__all__ = ["MOUNT_KEYS", "MOUNT_MODELS", "AxisMount", "parse_mounts", "axis_mounts", "mount_layout", "mount_values"]

MOUNT_KEYS = ("mount", "mount_x", "mount_y")
MAX_BRANCHES = 16

# model: {key: (SI unit, required)}; "branches" is read apart
MOUNT_MODELS = {
    "kelvin-voigt": {},
    "fractional": {"tau": ("s", True), "alpha": ("1", True)},
    "maxwell": {"branches": (None, True)},
    "hydraulic": {"c_r": ("N*s/m", True), "A_p": ("m^2", True), "C1": ("m^5/N", True), "C2": ("m^5/N", True),
                  "I_i": ("kg/m^4", True), "R_i": ("N*s/m^5", True)},
    "table": {"file": (None, True), "extrapolate": (None, False)},
}
_MAY_BE_ZERO = {"c_r", "R_i"}


@dataclass(frozen=True)
class AxisMount:
    """One isolator axis' mount: ``isolator`` 1-based, ``axis`` "x" or "y", ``values`` SI (a
    Maxwell model's ``branches`` a tuple of (k_i N/m, c_i N*s/m)); ``key`` the config key it came from."""

    isolator: int
    name: str
    axis: str
    model: str
    values: dict
    key: str
    source: str = ""          # the config file it came from, for messages

    @property
    def frequency_dependent(self) -> bool:
        return self.model != "kelvin-voigt"

    @property
    def prefix(self) -> str:
        """The start of its parameters' names: ``iso1`` (key ``mount``), ``iso1y`` (``mount_y``)."""
        return f"iso{self.isolator}" + ("" if self.key.endswith(".mount") else self.key[-1])

    def parameter_names(self) -> dict:
        """{value key: parameter name}; a Maxwell model's ``branches``: ((k name, c name), ...). A
        table's file and its ``extrapolate`` are no parameters."""
        from .spec import MOUNT_PARAMETERS

        out = {k: f"{self.prefix}_{k}" for k, _, _ in MOUNT_PARAMETERS[self.model] if k in self.values}
        if "branches" in self.values:
            out["branches"] = tuple((f"{self.prefix}_k{j + 1}", f"{self.prefix}_c{j + 1}")
                                    for j in range(len(self.values["branches"])))
        return out

    def at(self, lookup) -> "AxisMount":
        """The same mount with every parameter's value ``lookup(name)`` (SI)."""
        values = dict(self.values)
        for key, name in self.parameter_names().items():
            values[key] = (tuple((float(lookup(a)), float(lookup(b))) for a, b in name) if key == "branches"
                           else float(lookup(name)))
        return AxisMount(self.isolator, self.name, self.axis, self.model, values, self.key, self.source)


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _quantity(source, key, value, unit, may_be_zero=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ConfigError(source, key, f"expected a value with a unit of {unit}, got {_show(value)}")
    if isinstance(value, str):
        try:
            number = parse_quantity(value, unit)
        except UnitSyntaxError as exc:
            raise ConfigError(source, key, f"cannot read {_show(value)} as a value in {unit}: {exc}") from None
    else:
        number = float(value)
    if not (number == number and abs(number) != float("inf")) or number < 0 or (number == 0 and not may_be_zero):
        raise ConfigError(source, key, f"must be {'non-negative' if may_be_zero else 'positive'} and finite, "
                                       f"got {_show(value)}")
    return number


def _read_mount(source, key, node) -> tuple:
    """(model, values) of one ``mount`` table."""
    if not isinstance(node, dict):
        raise ConfigError(source, key, f"expected an inline table such as {{ model = \"fractional\", tau = \"0.5 ms\", "
                                       f"alpha = 0.25 }}, got {_show(node)}")
    model = node.get("model")
    if not isinstance(model, str) or model not in MOUNT_MODELS:
        raise ConfigError(source, f"{key}.model", f"must be one of {', '.join(MOUNT_MODELS)}, got {_show(model)}")
    allowed = MOUNT_MODELS[model]
    for k in node:
        if k != "model" and k not in allowed:
            raise ConfigError(source, f"{key}.{k}", f"unknown key for a {model} mount; allowed: "
                                                    f"{', '.join(['model', *allowed]) }")
    values = {}
    for k, (unit, required) in allowed.items():
        where = f"{key}.{k}"
        if k not in node:
            if required:
                raise ConfigError(source, where, "missing")
            continue
        if k == "branches":
            raw = node[k]
            if not isinstance(raw, list) or not 1 <= len(raw) <= MAX_BRANCHES:
                raise ConfigError(source, where, f"expected a list of 1 to {MAX_BRANCHES} [stiffness, damping] "
                                                 f"pairs, got {_show(raw)}")
            pairs = []
            for i, pair in enumerate(raw):
                if not isinstance(pair, list) or len(pair) != 2:
                    raise ConfigError(source, f"{where}[{i}]", f"expected [stiffness, damping], got {_show(pair)}")
                pairs.append((_quantity(source, f"{where}[{i}][0]", pair[0], "N/m"),
                              _quantity(source, f"{where}[{i}][1]", pair[1], "N*s/m")))
            values[k] = tuple(pairs)
        elif k == "file":
            name = node[k]
            if not isinstance(name, str) or not name.strip():
                raise ConfigError(source, where, f"expected the path of a CSV of measured |K*| and delta, "
                                                 f"got {_show(name)}")
            folder = Path(str(source)).parent if str(source) != "<config>" else Path.cwd()
            path = folder / name
            if not path.is_file():
                raise ConfigError(source, where, f"no file {str(path)!r} (a path relative to the config's folder)")
            values[k] = str(path)
        elif k == "extrapolate":
            if not isinstance(node[k], bool):
                raise ConfigError(source, where, f"expected true or false, got {_show(node[k])}")
            values[k] = node[k]
        elif k == "alpha":
            a = node[k]
            if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 < a < 1:
                raise ConfigError(source, where,
                                  f"expected a number above 0 and below 1 (the fractional order), got {_show(a)}")
            values[k] = float(a)
        else:
            values[k] = _quantity(source, where, node[k], unit, k in _MAY_BE_ZERO)
    return model, values


def _check_shadowed(source, i, iso) -> None:
    """A ``mount`` beside both ``mount_x`` and ``mount_y`` applies to no axis: refused."""
    if all(k in iso for k in MOUNT_KEYS):
        raise ConfigError(source, f"isolators[{i}].mount", "applies to no axis: mount_x and mount_y give both "
                                                          "axes their own; remove it")


def parse_mounts(data: dict, source="<config>") -> tuple:
    """Every axis with a ``mount`` key in the ``[[isolators]]`` tables of a TOML document, as
    :class:`AxisMount` (isolator order, x before y); axes without one are left out."""
    isolators = data.get("isolators", []) if isinstance(data, dict) else []
    out = []
    for i, iso in enumerate(isolators if isinstance(isolators, list) else []):
        if not isinstance(iso, dict) or not any(k in iso for k in MOUNT_KEYS):
            continue
        name = iso.get("name", f"iso{i + 1}")
        _check_shadowed(source, i, iso)
        read = {k: _read_mount(source, f"isolators[{i}].{k}", iso[k]) for k in MOUNT_KEYS if k in iso}
        for axis in ("x", "y"):
            key = f"mount_{axis}" if f"mount_{axis}" in read else "mount"
            if key in read:
                model, values = read[key]
                out.append(AxisMount(i + 1, str(name), axis, model, values, f"isolators[{i}].{key}", str(source)))
    return tuple(out)


def mount_layout(data: dict, source="<config>") -> tuple:
    """((isolator index, key, model, branches), ...): the structure of the config's mounts other
    than Kelvin-Voigt, one per ``mount`` / ``mount_x`` / ``mount_y`` key, in isolator order."""
    out = []
    isolators = data.get("isolators", []) if isinstance(data, dict) else []
    for i, iso in enumerate(isolators if isinstance(isolators, list) else []):
        if not isinstance(iso, dict):
            continue
        _check_shadowed(source, i, iso)
        for key in MOUNT_KEYS:
            if key in iso:
                model, values = _read_mount(source, f"isolators[{i}].{key}", iso[key])
                if model != "kelvin-voigt":
                    out.append((i, key, model, len(values.get("branches", ()))))
    return tuple(out)


def mount_values(data: dict, source="<config>") -> dict:
    """{parameter name: SI value} of the config's mounts (the names of :func:`mount_layout`'s
    entries, :func:`isoride.core.spec.mount_parameter_entries`)."""
    out = {}
    for m in parse_mounts(data, source):
        for key, name in m.parameter_names().items():
            if key == "branches":
                for (kn, cn), (k, c) in zip(name, m.values["branches"]):
                    out[kn], out[cn] = k, c
            else:
                out[name] = m.values[key]
    return out


def axis_mounts(config) -> tuple:
    """The frequency-dependent axes of a :class:`~isoride.core.config.ModelConfig` (none for a
    rigid powertrain), each with the axis' static stiffness ``k`` (N/m) among its values.

    Raises
    ------
    ConfigError
        Where a hydraulic mount's chambers alone are stiffer than the axis (k_r <= 0).
    """
    if not config.topology.isolated:
        return ()
    out = []
    for m in parse_mounts(config.raw, config.source):
        if not m.frequency_dependent:
            continue
        k = config.values[f"iso{m.isolator}_k{m.axis}"]
        values = {**m.at(config.values.__getitem__).values, "k": k}
        if m.model == "hydraulic":
            k_r = k - values["A_p"] ** 2 / (values["C1"] + values["C2"])
            if not k_r > 0:
                raise ConfigError(config.source, m.key,
                                  f"the fluid path alone, A_p^2/(C1 + C2) = {k - k_r:.6g} N/m, is at least the "
                                  f"axis' static stiffness {k:.6g} N/m: the rubber's k_r would not be positive")
        out.append(AxisMount(m.isolator, m.name, m.axis, m.model, values, m.key, m.source))
    return tuple(out)
