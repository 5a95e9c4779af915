"""Topologies: which bodies, degrees of freedom and parameters a model has.

A topology is the structure of a model without its values: the kinematics ("paper" or
"rigid-body"), the powertrain mount ("isolated" or "rigid"), the number of isolators, and
what a config adds (bodies and connectors, :class:`~isoride.core.mechanism.Extras`). It
expands into a :class:`~isoride.core.mechanism.Mechanism`, the data the derivation reads.
One symbolic derivation serves every parameter set of a topology. Its parameters come from
the spec (:mod:`isoride.core.spec`) and from the added bodies and connectors. This module is
pure Python: the runtime and the derivation both use it.
"""
from __future__ import annotations

import numbers
import re
from dataclasses import dataclass, field
from functools import cached_property, lru_cache

from .errors import InputError
from .mechanism import Extras, Mechanism, standard_mechanism
from .spec import SPEC, Parameter, Spec, extra_parameter_entries, mount_parameter_entries

__all__ = ["KINEMATICS", "MOUNTS", "MAX_ISOLATORS", "Parameter", "Topology", "names_added_bodies"]

KINEMATICS = ("paper", "rigid-body")
MOUNTS = ("isolated", "rigid")
MAX_ISOLATORS = 8


_ADDED_BODIES_NAME = re.compile(r"(paper|rigidbody)_(rigid|iso[0-9]+)_[a-z0-9_]+")


def names_added_bodies(name) -> bool:
    """Whether ``name`` is a topology name with a config's added bodies
    (``paper_iso2_rider_b4cb2d``): such a topology is known by its config, not its name."""
    return isinstance(name, str) and _ADDED_BODIES_NAME.fullmatch(name) is not None


@dataclass(frozen=True)
class Topology:
    kinematics: str
    powertrain: str
    n_isolators: int
    spec: Spec = field(default=SPEC, compare=False, repr=False)
    extras: Extras = Extras()
    mounts: tuple = ()      # the config's mounts other than Kelvin-Voigt (isoride.core.mounts.mount_layout)

    def __post_init__(self):
        # A config's [model] table is checked before a Topology is made (ConfigError, naming
        # the key); these are the API's own arguments.
        if not isinstance(self.kinematics, str) or self.kinematics not in KINEMATICS:
            raise InputError(f"kinematics must be one of {', '.join(KINEMATICS)}, got {self.kinematics!r}")
        if not isinstance(self.powertrain, str) or self.powertrain not in MOUNTS:
            raise InputError(f"powertrain must be one of {', '.join(MOUNTS)}, got {self.powertrain!r}")
        n = self.n_isolators
        if isinstance(n, bool) or not isinstance(n, numbers.Integral):
            raise InputError(f"n_isolators must be an integer, got {n!r}")
        if self.powertrain == "rigid" and n != 0:
            raise InputError(f"a rigid powertrain has no isolators, got n_isolators={n}")
        if self.powertrain == "isolated" and not 1 <= n <= MAX_ISOLATORS:
            raise InputError(f"an isolated powertrain needs 1 to {MAX_ISOLATORS} isolators, got n_isolators={n}")
        if not isinstance(self.extras, Extras):
            raise InputError(f"extras must be an isoride.core.mechanism.Extras, got {type(self.extras).__name__}")
        if self.mounts and not self.isolated:
            raise InputError("a rigid powertrain has no isolators to mount")

    @property
    def name(self) -> str:
        """Identifier used for generated files, e.g. ``paper_iso2``, ``rigidbody_rigid``, or with
        added bodies ``paper_iso2_rider_3fa9c1`` (their names and a hash of their structure)."""
        kin = self.kinematics.replace("-", "")
        mount = "rigid" if self.powertrain == "rigid" else f"iso{self.n_isolators}"
        return f"{kin}_{mount}" + (f"_{self.extras.tag}" if self.extras else "")

    @classmethod
    def from_name(cls, name: str) -> "Topology":
        """The topology named ``name`` (:attr:`name`), else an InputError naming it."""
        m = re.fullmatch(r"(paper|rigidbody)_(rigid|iso([1-9][0-9]*))", name) if isinstance(name, str) else None
        if m is None:
            raise InputError(f"not a topology name: {name!r} (e.g. paper_iso2, rigidbody_rigid)" +
                             ("; a topology with added bodies is known by its config, not its name"
                              if names_added_bodies(name) else ""))
        kinematics = {"paper": "paper", "rigidbody": "rigid-body"}[m[1]]
        if m[2] == "rigid":
            return cls(kinematics, "rigid", 0)
        return cls(kinematics, "isolated", int(m[3]))

    @classmethod
    def of_kernel(cls, module) -> "Topology":
        """The topology a generated kernel module was derived for (its KINEMATICS,
        POWERTRAIN, N_ISOLATORS and EXTRAS)."""
        extras = Extras.from_json(getattr(module, "EXTRAS", Extras().structure()))
        return cls(module.KINEMATICS, module.POWERTRAIN, module.N_ISOLATORS, extras=extras)

    @property
    def isolated(self) -> bool:
        return self.powertrain == "isolated"

    @property
    def has_cg_offset(self) -> bool:
        """Paper kinematics takes the powertrain CoM at the sprung CoM (d = 0)."""
        return self.kinematics == "rigid-body"

    @property
    def mechanism(self) -> Mechanism:
        """Bodies, points, joints and connectors: what the derivation reads."""
        return _mechanism(self.kinematics, self.isolated, self.n_isolators, self.extras)

    @property
    def dofs(self) -> tuple[str, ...]:
        return self.mechanism.dof_names

    @property
    def dof_units(self) -> tuple[str, ...]:
        return self.mechanism.dof_units

    @property
    def dof_descriptions(self) -> tuple[str, ...]:
        return self.mechanism.dof_descriptions

    def rigid_twin(self) -> "Topology":
        """The same bike with the powertrain fixed to the sprung body (no isolators)."""
        return Topology(self.kinematics, "rigid", 0, self.spec, self.extras)

    def without_mounts(self) -> "Topology":
        """The topology the kernel is derived for: the mounts' laws are the runtime's."""
        return Topology(self.kinematics, self.powertrain, self.n_isolators, self.spec, self.extras) if self.mounts \
            else self

    @cached_property                 # (a frozen topology's: formed once)
    def parameters(self) -> tuple[Parameter, ...]:
        """The parameter vector's entries (spec entries: ``.name``, ``.unit``, ``.path``,
        ``.bounds``, ``.id_bounds`` ...), in kernel order."""
        return self.kernel_parameters + mount_parameter_entries(self.mounts)

    @property
    def kernel_parameters(self) -> tuple[Parameter, ...]:
        """The entries the generated kernels take: every parameter but the mounts' own, which
        follow them in the parameter vector."""
        return self.spec.parameters(self) + extra_parameter_entries(self.extras)

    @cached_property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)


@lru_cache(maxsize=128)
def _mechanism(kinematics, isolated, n_isolators, extras) -> Mechanism:
    return standard_mechanism(kinematics, isolated, n_isolators, extras)
