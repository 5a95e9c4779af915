"""Topologies: which bodies, degrees of freedom and parameters a model has.

A topology is fixed by the kinematics ("paper" or "rigid-body"), the powertrain mount
("isolated" or "rigid") and the number of isolators. One symbolic derivation serves every
parameter set of a topology. This module is pure Python: the runtime and the derivation
both use it.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["KINEMATICS", "MOUNTS", "MAX_ISOLATORS", "Parameter", "Topology"]

KINEMATICS = ("paper", "rigid-body")
MOUNTS = ("isolated", "rigid")
MAX_ISOLATORS = 8

ISOLATED_DOFS = ("y", "theta", "y_f", "x_r", "y_r", "x_p", "y_p", "gamma")
RIGID_DOFS = ("y", "theta", "y_f", "x_r", "y_r")

DOF_DESCRIPTIONS = {
    "y": "sprung mass bounce",
    "theta": "sprung mass pitch",
    "y_f": "front unsprung hop",
    "x_r": "rear unsprung fore-aft",
    "y_r": "rear unsprung hop",
    "x_p": "powertrain fore-aft",
    "y_p": "powertrain bounce",
    "gamma": "powertrain pitch",
}
DOF_UNITS = {"theta": "rad", "gamma": "rad"}  # all others: m


@dataclass(frozen=True)
class Parameter:
    """One entry of a topology's parameter vector.

    ``key`` is where the value lives in a config file: a tuple of table names, isolator
    indices and vector components, e.g. ``("isolators", 0, "stiffness", 1)``.
    """

    name: str
    unit: str
    description: str
    key: tuple


def _connector(name: str, section: str, what: str) -> list[Parameter]:
    return [
        Parameter(f"k_{name}", "N/m", f"{what} stiffness", (section, "stiffness")),
        Parameter(f"c_{name}", "N*s/m", f"{what} damping", (section, "damping")),
    ]


@dataclass(frozen=True)
class Topology:
    kinematics: str
    powertrain: str
    n_isolators: int

    def __post_init__(self):
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, not {self.kinematics!r}")
        if self.powertrain not in MOUNTS:
            raise ValueError(f"powertrain must be one of {MOUNTS}, not {self.powertrain!r}")
        if self.powertrain == "rigid" and self.n_isolators != 0:
            raise ValueError("a rigid powertrain has no isolators")
        if self.powertrain == "isolated" and not 1 <= self.n_isolators <= MAX_ISOLATORS:
            raise ValueError(f"an isolated powertrain needs 1 to {MAX_ISOLATORS} isolators")

    @property
    def name(self) -> str:
        """Identifier used for generated files, e.g. ``paper_iso2`` or ``rigidbody_rigid``."""
        kin = self.kinematics.replace("-", "")
        mount = "rigid" if self.powertrain == "rigid" else f"iso{self.n_isolators}"
        return f"{kin}_{mount}"

    @classmethod
    def from_name(cls, name: str) -> "Topology":
        try:
            kin, mount = name.split("_")
            kinematics = {"paper": "paper", "rigidbody": "rigid-body"}[kin]
            if mount == "rigid":
                return cls(kinematics, "rigid", 0)
            if mount.startswith("iso"):
                return cls(kinematics, "isolated", int(mount[3:]))
        except (ValueError, KeyError):
            pass
        raise ValueError(f"not a topology name: {name!r}")

    @property
    def isolated(self) -> bool:
        return self.powertrain == "isolated"

    @property
    def has_cg_offset(self) -> bool:
        """Paper kinematics takes the powertrain CoM at the sprung CoM (d = 0)."""
        return self.kinematics == "rigid-body"

    @property
    def dofs(self) -> tuple[str, ...]:
        return ISOLATED_DOFS if self.isolated else RIGID_DOFS

    def rigid_twin(self) -> "Topology":
        return Topology(self.kinematics, "rigid", 0)

    @property
    def parameters(self) -> tuple[Parameter, ...]:
        """The parameter vector's entries, in order, with SI units."""
        P = Parameter
        out = [
            P("m", "kg", "sprung mass (chassis + rider)", ("sprung", "mass")),
            P("I", "kg*m^2", "sprung pitch inertia about its CoM", ("sprung", "inertia")),
            P("p", "m", "wheelbase", ("sprung", "wheelbase")),
            P("b", "m", "rear contact point to sprung CoM, horizontal", ("sprung", "rear_contact_to_cg")),
            P("m_f", "kg", "front unsprung mass", ("front_unsprung", "mass")),
            P("m_r", "kg", "rear unsprung mass", ("rear_unsprung", "mass")),
            *_connector("f", "front_suspension", "front suspension"),
            *_connector("r", "rear_suspension", "rear suspension"),
            *_connector("tf", "front_tyre", "front tyre"),
            *_connector("tr", "rear_tyre", "rear tyre"),
            P("m_p", "kg", "powertrain mass", ("powertrain", "mass")),
            P("I_p", "kg*m^2", "powertrain pitch inertia about its CoM", ("powertrain", "inertia")),
        ]
        if self.has_cg_offset:
            out += [
                P("d_x", "m", "powertrain CoM from sprung CoM, forward", ("powertrain", "cg_offset", 0)),
                P("d_y", "m", "powertrain CoM from sprung CoM, up", ("powertrain", "cg_offset", 1)),
            ]
        out += [
            P("sa_x", "m", "swing-arm pivot from powertrain CoM, forward", ("swingarm", "pivot", 0)),
            P("sa_y", "m", "swing-arm pivot from powertrain CoM, up", ("swingarm", "pivot", 1)),
            P("k_sa", "N/m", "swing-arm axial stiffness", ("swingarm", "stiffness")),
            P("c_sa", "N*s/m", "swing-arm axial damping", ("swingarm", "damping")),
            P("alpha_sa", "rad", "axle-to-pivot line above horizontal", ("swingarm", "angle")),
        ]
        for i in range(self.n_isolators):
            s, n = ("isolators", i), f"isolator {i + 1}"
            out += [
                P(f"iso{i+1}_x", "m", f"{n} position from powertrain CoM, forward", (*s, "position", 0)),
                P(f"iso{i+1}_y", "m", f"{n} position from powertrain CoM, up", (*s, "position", 1)),
                P(f"iso{i+1}_kx", "N/m", f"{n} stiffness along its own x axis", (*s, "stiffness", 0)),
                P(f"iso{i+1}_ky", "N/m", f"{n} stiffness along its own y axis", (*s, "stiffness", 1)),
                P(f"iso{i+1}_cx", "N*s/m", f"{n} damping along its own x axis", (*s, "damping", 0)),
                P(f"iso{i+1}_cy", "N*s/m", f"{n} damping along its own y axis", (*s, "damping", 1)),
                P(f"iso{i+1}_angle", "rad", f"{n} axes, counter-clockwise rotation", (*s, "angle")),
            ]
        return tuple(out)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)
