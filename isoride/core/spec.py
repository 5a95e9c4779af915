"""The parameter spec: the one place that states every parameter of every topology.

Each parameter has a name (as the kernels know it), a physical kind (which fixes its SI unit,
sign rule, plausible range, display unit and default bounds), its key in a config file, a
description, and bounds for identification (calibration's search space) and for design
(layout studies and the tests' random models). Config validation, config writing,
calibration, sweeps, the batched analyses, the generated kernels' parameter tables and the
parameter reference (docs/parameters.md) all read it.

Adding a parameter to a body or connector is one :class:`Entry` here, plus its energy term in
``derive/energies.py``. This module is pure Python (NumPy is imported only to check arrays).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from .errors import InputError

__all__ = ["Kind", "KINDS", "Entry", "Group", "Less", "Parameter", "Spec", "SPEC", "CONFIG_FIELDS",
           "format_key", "check_parameter_sets", "parameter_set_problems", "extra_parameter_entries",
           "mount_parameter_entries", "MOUNT_PARAMETERS"]


@dataclass(frozen=True)
class Kind:
    """A physical kind of parameter: its SI unit and the rules every parameter of it follows.

    ``sign`` is "positive", "non-negative" or "any"; ``limits`` the plausible range (of the
    value for signed kinds, of its magnitude for "any"), SI; ``log`` whether bounds are
    searched in log space; ``scatter`` the default production scatter, a normal whose three
    sigma is ("relative", a fraction of the value) or ("absolute", SI).
    """

    name: str
    unit: str                  # SI unit, in the syntax configs use
    what: str                  # "a mass", for messages
    example: str               # a config value, for messages
    sign: str
    limits: tuple              # (lo, hi), SI: outside is physically absurd
    display: tuple             # (unit shown in written configs, its size in SI units)
    id_bounds: tuple           # default identification bounds, SI
    design_bounds: tuple       # default design bounds, SI
    log: bool
    scatter: tuple             # ("relative" | "absolute", three sigma): production tolerance


DEG = math.pi / 180.0
KINDS = {k.name: k for k in (
    Kind("mass", "kg", "a mass", "200 kg", "positive", (1e-2, 1e5), ("kg", 1.0),
         (1e-2, 1e4), (1.0, 1e3), True, ("relative", 0.02)),
    Kind("inertia", "kg*m^2", "an inertia", "38 kg*m^2", "positive", (1e-4, 1e4), ("kg*m^2", 1.0),
         (1e-3, 1e3), (1e-2, 1e2), True, ("relative", 0.02)),
    Kind("length", "m", "a length", "325 mm", "any", (0.0, 10.0), ("mm", 1e-3),
         (-2.0, 2.0), (-0.4, 0.4), False, ("absolute", 2e-3)),
    Kind("stiffness", "N/m", "a stiffness (force/length)", "358.5 N/mm", "positive", (1.0, 1e11),
         ("N/m", 1.0), (1e2, 1e10), (1e4, 1e6), True, ("relative", 0.15)),
    Kind("damping", "N*s/m", "a damping constant (force*time/length)", "500 N*s/m", "non-negative",
         (0.0, 1e7), ("N*s/m", 1.0), (1.0, 1e5), (10.0, 10**3.5), True, ("relative", 0.15)),
    Kind("angle", "rad", "an angle", "5 deg", "any", (0.0, math.pi), ("deg", DEG),
         (-math.pi / 4, math.pi / 4), (-0.6, 0.6), False, ("absolute", DEG)),
    # a mount's own parameters (isoride.core.mounts)
    Kind("time", "s", "a time", "0.5 ms", "positive", (1e-9, 1e3), ("ms", 1e-3), (1e-7, 10.0), (1e-5, 1.0),
         True, ("relative", 0.15)),
    Kind("order", "1", "a fractional order, between 0 and 1", "0.25", "positive", (1e-6, 1 - 1e-6), ("", 1.0),
         (1e-3, 0.999), (0.05, 0.6), False, ("absolute", 0.03)),
    Kind("area", "m^2", "an area", "30 cm^2", "positive", (1e-8, 1.0), ("cm^2", 1e-4), (1e-6, 0.1), (1e-4, 1e-2),
         True, ("relative", 0.02)),
    Kind("compliance", "m^5/N", "a fluid compliance (volume/pressure)", "3e-11 m^5/N", "positive", (1e-20, 1e-3),
         ("m^5/N", 1.0), (1e-16, 1e-6), (1e-13, 1e-8), True, ("relative", 0.15)),
    Kind("inertance", "kg/m^4", "a fluid inertance", "5e5 kg/m^4", "positive", (1.0, 1e12), ("kg/m^4", 1.0),
         (1e2, 1e10), (1e4, 1e8), True, ("relative", 0.1)),
    Kind("resistance", "N*s/m^5", "a fluid resistance", "1e7 N*s/m^5", "non-negative", (0.0, 1e14),
         ("N*s/m^5", 1.0), (1e3, 1e12), (1e5, 1e10), True, ("relative", 0.15)),
)}


def format_key(path) -> str:
    """A config path as written in messages: ``("isolators", 0, "stiffness", 1)`` ->
    ``isolators[0].stiffness[1]``. Odd key names are quoted, so a message stays one line."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f"[{part}]"
            continue
        text = str(part)
        if not text.replace("_", "").replace("-", "").isalnum() or not text.isascii() or len(text) > 40:
            text = repr(text[:40] + ("..." if len(text) > 40 else ""))
        out += f".{text}" if out else text
    return out


@dataclass(frozen=True)
class Entry:
    """One declared parameter; ``{i}`` in a per-isolator entry is the isolator's index (from 0),
    ``{n}`` its number (from 1). Bounds and sign left as ``None`` come from the kind."""

    name: str
    kind: str
    path: str                  # config key, e.g. "isolators[{i}].stiffness[0]"
    description: str
    bounds: tuple | None = None
    id_bounds: tuple | None = None
    sign: str | None = None
    limits: tuple | None = None
    default: float | None = None   # value when the config leaves the key out (None: required)


@dataclass(frozen=True)
class Group:
    """Entries that a topology has together: always, with rigid-body kinematics only
    ("cg-offset"), or once per isolator ("per-isolator"). ``unused`` says why a topology that
    lacks the group refuses a non-zero value for its keys."""

    entries: tuple
    when: str = "always"
    unused: str = ""
    title: str = ""            # for the parameter reference
    note: str = ""


@dataclass(frozen=True)
class Less:
    """A rule between two parameters: ``values[small] < values[large]``; ``small`` is blamed."""

    small: str
    large: str
    message: str


def _parse_path(text: str, i: int | None = None) -> tuple:
    if i is not None:
        text = text.format(i=i)
    out = []
    for part in text.split("."):
        name, _, rest = part.partition("[")
        out.append(name)
        while rest:
            idx, _, rest = rest.partition("]")
            out.append(int(idx))
            rest = rest.lstrip("[")
    return tuple(out)


@dataclass(frozen=True)
class Parameter:
    """One entry of a topology's parameter vector, with everything known about it.

    Attributes
    ----------
    name : str
        The kernels' name (``"iso1_ky"``).
    kind : Kind
        Physical kind; ``unit`` is its SI unit.
    path : tuple
        Where the value lives in a config: table names, isolator indices and vector
        components, e.g. ``("isolators", 0, "stiffness", 1)``.
    description : str
        What it is.
    bounds : tuple of float
        Design bounds (SI): the range layout studies and random test models draw from.
    id_bounds : tuple of float
        Identification bounds (SI): calibration's search space.
    sign : str
        "positive", "non-negative" or "any".
    limits : tuple of float
        Plausible range (SI; of the magnitude where ``sign`` is "any").
    default : float or None
        The value a config may leave out (``None``: required).
    """

    name: str
    kind: Kind
    path: tuple
    description: str
    bounds: tuple
    id_bounds: tuple
    sign: str
    limits: tuple
    default: float | None = field(default=None, compare=False)

    @property
    def unit(self) -> str:
        """SI unit (``"N/m"``)."""
        return self.kind.unit

    @property
    def display_unit(self) -> str:
        """The unit written into configs (``"mm"`` for lengths, ``"deg"`` for angles)."""
        return self.kind.display[0]

    @property
    def display_scale(self) -> float:
        """Size of one display unit in SI units (1e-3 for mm)."""
        return self.kind.display[1]

    @property
    def log(self) -> bool:
        """Whether bounds are searched in log space."""
        return self.kind.log

    @property
    def scatter(self) -> tuple:
        """Default production scatter: ("relative", fraction) or ("absolute", SI), the three
        sigma of a normal about the value (a robustness study's ``[scatter]`` may override it)."""
        return self.kind.scatter

    @property
    def toml_key(self) -> str:
        """The config key as text: ``isolators[0].stiffness[1]``."""
        return format_key(self.path)

    def problem(self, value: float) -> str | None:
        """Why ``value`` (SI) is not acceptable, or ``None``."""
        if not math.isfinite(value):
            return "must be finite"
        if self.sign == "positive" and not value > 0:
            return "must be positive"
        if self.sign == "non-negative" and value < 0:
            return "must not be negative"
        lo, hi = self.limits
        size = abs(value) if self.sign == "any" else value
        if not lo <= size <= hi:
            return f"is not a plausible {self.kind.name}: expected {self.plausible_text()}"
        return None

    def plausible_text(self) -> str:
        lo, hi = self.limits
        u = self.unit
        if self.kind.name == "angle":
            return f"at most {hi:.6g} rad ({hi / DEG:.6g} deg) either way"
        if self.sign == "any":
            return f"at most {hi:g} {u} either way"
        return f"{lo:g} to {hi:g} {u}"


@dataclass(frozen=True)
class Spec:
    """Every parameter of every topology, grouped as the topologies take them, in kernel order."""

    groups: tuple
    relations: tuple = ()

    def parameters(self, topology) -> tuple:
        """The parameter vector's entries of ``topology``, in kernel order."""
        return _parameters(self, topology.has_cg_offset, topology.n_isolators)

    def unused(self, topology) -> tuple:
        """(parameter, group) for the entries of the groups ``topology`` lacks (other than the
        per-isolator ones): a config may state them only as zero."""
        if topology.has_cg_offset:
            return ()
        return tuple((_make(e), g) for g in self.groups if g.when == "cg-offset" for e in g.entries)


def _make(e: Entry, i: int | None = None) -> Parameter:
    kind = KINDS[e.kind]
    fmt = (lambda s: s) if i is None else (lambda s: s.format(i=i, n=i + 1))
    return Parameter(fmt(e.name), kind, _parse_path(e.path, i), fmt(e.description),
                     e.bounds or kind.design_bounds, e.id_bounds or kind.id_bounds,
                     e.sign or kind.sign, e.limits or kind.limits, e.default)


@lru_cache(maxsize=64)
def _parameters(spec: Spec, cg_offset: bool, n_isolators: int) -> tuple:
    out = []
    for g in spec.groups:
        if g.when == "always" or (g.when == "cg-offset" and cg_offset):
            out += [_make(e) for e in g.entries]
        elif g.when == "per-isolator":
            out += [_make(e, i) for i in range(n_isolators) for e in g.entries]
    return tuple(out)


def _connector(tag: str, table: str, what: str, k_bounds=None, k_id=None) -> tuple:
    return (Entry(f"k_{tag}", "stiffness", f"{table}.stiffness", f"{what} stiffness", bounds=k_bounds,
                  id_bounds=k_id),
            Entry(f"c_{tag}", "damping", f"{table}.damping", f"{what} damping"))


BODIES = Group((
    Entry("m", "mass", "sprung.mass", "sprung mass (chassis + rider)", bounds=(100.0, 400.0)),
    Entry("I", "inertia", "sprung.inertia", "sprung pitch inertia about its CoM", bounds=(19.0, 76.0)),
    Entry("p", "length", "sprung.wheelbase", "wheelbase", bounds=(1.2, 1.6), id_bounds=(0.2, 5.0),
          sign="positive", limits=(0.1, 10.0)),
    Entry("b", "length", "sprung.rear_contact_to_cg", "rear contact point to sprung CoM, horizontal",
          bounds=(0.4, 1.0), id_bounds=(0.05, 4.0), sign="positive", limits=(1e-3, 10.0)),
    Entry("m_f", "mass", "front_unsprung.mass", "front unsprung mass", bounds=(7.5, 30.0)),
    Entry("m_r", "mass", "rear_unsprung.mass", "rear unsprung mass", bounds=(9.0, 36.0)),
    *_connector("f", "front_suspension", "front suspension"),
    *_connector("r", "rear_suspension", "rear suspension"),
    *_connector("tf", "front_tyre", "front tyre"),
    *_connector("tr", "rear_tyre", "rear tyre"),
    Entry("m_p", "mass", "powertrain.mass", "powertrain mass", bounds=(62.5, 250.0)),
    Entry("I_p", "inertia", "powertrain.inertia", "powertrain pitch inertia about its CoM", bounds=(4.0, 16.0)),
), title="Bodies, suspensions and tyres", note="Every topology has these.")
CG_OFFSET = Group((
    Entry("d_x", "length", "powertrain.cg_offset[0]", "powertrain CoM from sprung CoM, forward", default=0.0),
    Entry("d_y", "length", "powertrain.cg_offset[1]", "powertrain CoM from sprung CoM, up", default=0.0),
), when="cg-offset", unused="paper kinematics takes the powertrain CoM at the sprung CoM: "
                            "use kinematics = \"rigid-body\" or set cg_offset to zero",
   title="Powertrain centre of mass",
   note="Rigid-body kinematics only; paper kinematics takes the powertrain CoM at the sprung CoM "
        "(a config may state `cg_offset` only as zero).")
SWINGARM = Group((
    Entry("sa_x", "length", "swingarm.pivot[0]", "swing-arm pivot from powertrain CoM, forward"),
    Entry("sa_y", "length", "swingarm.pivot[1]", "swing-arm pivot from powertrain CoM, up"),
    Entry("k_sa", "stiffness", "swingarm.stiffness", "swing-arm axial stiffness", bounds=(1e7, 10**8.5)),
    Entry("c_sa", "damping", "swingarm.damping", "swing-arm axial damping"),
    Entry("alpha_sa", "angle", "swingarm.angle", "axle-to-pivot line above horizontal"),
), title="Swing arm", note="Every topology has these: the axial link from the rear axle to its pivot on the powertrain.")
ISOLATOR = Group((
    Entry("iso{n}_x", "length", "isolators[{i}].position[0]", "isolator {n} position from powertrain CoM, forward"),
    Entry("iso{n}_y", "length", "isolators[{i}].position[1]", "isolator {n} position from powertrain CoM, up"),
    Entry("iso{n}_kx", "stiffness", "isolators[{i}].stiffness[0]", "isolator {n} stiffness along its own x axis"),
    Entry("iso{n}_ky", "stiffness", "isolators[{i}].stiffness[1]", "isolator {n} stiffness along its own y axis"),
    Entry("iso{n}_cx", "damping", "isolators[{i}].damping[0]", "isolator {n} damping along its own x axis"),
    Entry("iso{n}_cy", "damping", "isolators[{i}].damping[1]", "isolator {n} damping along its own y axis"),
    Entry("iso{n}_angle", "angle", "isolators[{i}].angle", "isolator {n} axes, counter-clockwise rotation",
          default=0.0),
), when="per-isolator", title="Isolators (shown for the first; repeated per `[[isolators]]` entry)",
   note="An isolated powertrain has 1 to 8; a rigid one none.")

SPEC = Spec(groups=(BODIES, CG_OFFSET, SWINGARM, ISOLATOR),
            relations=(Less("b", "p", "must lie strictly between 0 and the wheelbase"),))

@lru_cache(maxsize=64)
def extra_parameter_entries(extras) -> tuple:
    """The parameters of the bodies and connectors a config adds
    (:func:`isoride.core.mechanism.extra_parameters`), as spec entries, in kernel order."""
    from .mechanism import extra_parameters

    return tuple(_make(Entry(name, kind, path, what)) for name, kind, path, what in extra_parameters(extras))


# The parameters of each mount model (isoride.core.mounts): {model: ((key, kind, what), ...)};
# a Maxwell model's branches are read apart, two entries each.
MOUNT_PARAMETERS = {
    "kelvin-voigt": (),
    "fractional": (("tau", "time", "relaxation time tau of K* = k (1 + (i w tau)^alpha)"),
                   ("alpha", "order", "fractional order alpha of K* = k (1 + (i w tau)^alpha)")),
    "maxwell": (),
    "hydraulic": (("c_r", "damping", "rubber path damping"), ("A_p", "area", "effective piston area"),
                  ("C1", "compliance", "upper chamber compliance"), ("C2", "compliance", "lower chamber compliance"),
                  ("I_i", "inertance", "inertia track inertance"), ("R_i", "resistance", "inertia track resistance")),
    "table": (),
}


@lru_cache(maxsize=64)
def mount_parameter_entries(layout) -> tuple:
    """The parameters of a config's mounts, in the order of ``layout``: ((isolator index, key,
    model, branches), ...) with key ``mount`` (both axes: names ``iso{n}_tau`` ...) or
    ``mount_x`` / ``mount_y`` (one: ``iso{n}y_tau`` ...); a Maxwell model's branch j has
    ``..._k{j}`` and ``..._c{j}`` (path ``branches[j - 1][0]`` and ``[1]``). They follow the
    kernel's parameters in a model's parameter vector: the kernels never see them."""
    out = []
    for i, key, model, branches in layout:
        prefix = f"iso{i + 1}" + ("" if key == "mount" else key[-1])
        axes = "both axes" if key == "mount" else f"its {key[-1]} axis"
        where = f"isolators[{i}].{key}"
        what = f"isolator {i + 1} {model} mount ({axes}):"
        for name, kind, text in MOUNT_PARAMETERS[model]:
            sign = "non-negative" if name in ("c_r", "R_i") else None
            out.append(_make(Entry(f"{prefix}_{name}", kind, f"{where}.{name}", f"{what} {text}", sign=sign,
                                   limits=(0.0, KINDS[kind].limits[1]) if sign else None)))
        for j in range(branches):
            out.append(_make(Entry(f"{prefix}_k{j + 1}", "stiffness", f"{where}.branches[{j}][0]",
                                   f"{what} branch {j + 1} stiffness")))
            out.append(_make(Entry(f"{prefix}_c{j + 1}", "damping", f"{where}.branches[{j}][1]",
                                   f"{what} branch {j + 1} damping", sign="positive", limits=(1e-9, 1e7))))
    return tuple(out)


# Config values that are not kernel parameters (read by the analyses that need them).
CONFIG_FIELDS = (
    _make(Entry("seat_x", "length", "seat.position[0]", "rider's seat from the sprung CoM, forward (comfort)",
                default=0.0)),
    _make(Entry("seat_y", "length", "seat.position[1]", "rider's seat from the sprung CoM, up (comfort)",
                default=0.0)),
)


# --- parameter sets ---------------------------------------------------------------------

def parameter_set_problems(parameters, values, relations=SPEC.relations) -> dict:
    """{set index: message} for every parameter set that breaks a rule of the spec.

    Parameters
    ----------
    parameters : sequence of Parameter
        The topology's parameters (``model.parameters``).
    values : ndarray, shape (B, P)
        Parameter sets, SI units, finite or not.
    relations : sequence of Less, optional
        Rules between parameters (default: the spec's).

    Returns
    -------
    dict
        The first problem of each bad set, e.g. ``{3: "m_f (front_unsprung.mass) = -1 kg:
        must be positive"}``; empty when every set is valid.
    """
    import numpy as np

    V = np.asarray(values, dtype=float)
    out = {}
    signs = [par.sign for par in parameters]                 # every rule on every set at once
    lo, hi = (np.array([par.limits[i] for par in parameters], float) for i in (0, 1))
    size = np.where(np.array([sg == "any" for sg in signs], bool), np.abs(V), V)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(V) & (size >= lo) & (size <= hi)
        ok &= ~np.array([sg == "positive" for sg in signs], bool) | (V > 0)
        ok &= ~np.array([sg == "non-negative" for sg in signs], bool) | (V >= 0)
    bad = ~ok.all(axis=1)
    for k in np.flatnonzero(bad):                             # each bad set's first broken rule
        j = int(np.argmin(ok[k]))
        par, v = parameters[j], float(V[k, j])
        out[int(k)] = f"{par.name} ({par.toml_key}) = {v:.6g} {par.unit}: {par.problem(v)}"
    index = {p.name: j for j, p in enumerate(parameters)}
    for rel in relations:
        if rel.small not in index or rel.large not in index:
            continue
        a, b = V[:, index[rel.small]], V[:, index[rel.large]]
        with np.errstate(invalid="ignore"):
            broken = ~(a < b) & ~bad
        par = parameters[index[rel.small]]
        for k in np.flatnonzero(broken):
            out[int(k)] = (f"{rel.small} ({par.toml_key}) = {a[k]:.6g} {par.unit}: {rel.message} "
                           f"{rel.large} = {b[k]:.6g} {parameters[index[rel.large]].unit}")
        bad |= broken
    return dict(sorted(out.items()))


def check_parameter_sets(parameters, values, *, label: str = "params", relations=SPEC.relations):
    """Check one parameter vector or a batch against the spec; return it as a float array.

    Parameters
    ----------
    parameters : sequence of Parameter
        The topology's parameters (``model.parameters``), in kernel order.
    values : array_like, shape (P,) or (B, P)
        Parameter values, SI units.
    label : str
        How the caller names the array in messages (``"params"``).

    Returns
    -------
    ndarray of float64, shape (P,) or (B, P)

    Raises
    ------
    InputError
        On a wrong shape or type, or naming the first bad set's index, the parameter, its
        config key and the rule it breaks (finite, sign, plausible range, ``0 < b < p`` ...).
    """
    import numpy as np

    n = len(parameters)
    if isinstance(values, (str, bytes)) or np.iscomplexobj(values):
        raise InputError(f"{label} must be real numbers (SI units), got {type(values).__name__}")
    try:
        V = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{label} must be an array of numbers of shape ({n},) or (B, {n})") from None
    if V.ndim not in (1, 2) or V.shape[-1] != n or V.size == 0:
        raise InputError(f"{label} must have shape ({n},) or (B, {n}) for this topology, got {V.shape}")
    problems = parameter_set_problems(parameters, V.reshape(-1, n), relations)
    if problems:
        k, message = next(iter(problems.items()))
        where = label if V.ndim == 1 else f"{label}[{k}]"
        more = f" ({len(problems) - 1} more bad sets)" if len(problems) > 1 else ""
        raise InputError(f"{where}: {message}{more}")
    return V
