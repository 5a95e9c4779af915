"""The model a user loads: a validated config bound to its topology's kernels."""
from __future__ import annotations

import dataclasses
from collections import namedtuple

import numpy as np

from .core.config import ModelConfig, load_config
from .core.errors import ConfigError
from .kernels.loader import get_kernel
from .core.topology import DOF_DESCRIPTIONS, DOF_UNITS

__all__ = ["Model", "Matrices", "load", "BACKENDS"]

Matrices = namedtuple("Matrices", "M C K Khat Chat")
BACKENDS = ("auto", "c", "numpy")


class Model:
    """A motorcycle model: parameter values, DOFs and the generated kernels.

    Parameters
    ----------
    config : ModelConfig
        A validated config (see :func:`isoride.config.load_config`).
    """

    def __init__(self, config: ModelConfig):
        self.config = config
        self.topology = config.topology
        self.kernel = get_kernel(config.topology.name)

    # --- description -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.config.name

    @property
    def dofs(self) -> tuple:
        return self.topology.dofs

    @property
    def dof_units(self) -> tuple:
        return tuple(DOF_UNITS.get(d, "m") for d in self.dofs)

    @property
    def dof_descriptions(self) -> tuple:
        return tuple(DOF_DESCRIPTIONS[d] for d in self.dofs)

    @property
    def parameters(self) -> tuple:
        """The parameter spec entries (``.name``, ``.unit``, ``.path``, ``.bounds`` …), in kernel order."""
        return self.topology.parameters

    @property
    def parameter_names(self) -> tuple:
        return self.topology.parameter_names

    @property
    def wheelbase(self) -> float:
        return self.config.values["p"]

    @property
    def seat(self) -> tuple:
        return self.config.seat

    def parameter_vector(self) -> np.ndarray:
        """The parameter values in kernel order, SI units."""
        return self.config.parameter_vector()

    def __repr__(self):
        return f"<isoride.Model {self.name!r}: {self.topology.name}, {len(self.dofs)} DOF>"

    # --- matrices ----------------------------------------------------------------------
    def matrices(self, params=None, backend: str = "numpy") -> Matrices:
        """M, C, K (n×n) and Khat, Chat (n×2, columns front, rear), SI units.

        Parameters
        ----------
        params : array_like, shape (P,) or (B, P), optional
            Parameter vectors in the order of :attr:`parameter_names`; default: the config's.
        backend : {"numpy", "c", "auto"}
            Which generated kernel assembles them ("auto" and "c" use C where it builds).
        """
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        p = self.parameter_vector() if params is None else np.asarray(params, dtype=float)
        if p.ndim not in (1, 2) or p.shape[-1] != len(self.parameter_names):
            raise ValueError(f"params must have shape ({len(self.parameter_names)},) or "
                             f"(B, {len(self.parameter_names)}), got {p.shape}")
        out = self.kernel.matrices_numpy(p) if backend == "numpy" else self.kernel.matrices_c(p)
        return Matrices(*out)

    def system(self, params=None):
        """The :class:`~isoride.system.LinearSystem` at ``params`` (default: the config's)."""
        from .kernels.system import LinearSystem

        if params is not None and np.ndim(params) != 1:
            raise ValueError("system() takes one parameter vector; use matrices() for batches")
        mats = self.matrices(params)
        return LinearSystem(*mats, dofs=self.dofs, wheelbase=float(
            self.wheelbase if params is None else params[self.parameter_names.index("p")]),
            dof_units=self.dof_units, dof_descriptions=self.dof_descriptions, name=self.name)

    # --- variants ----------------------------------------------------------------------
    def with_values(self, **values) -> "Model":
        """A copy with some parameter values replaced (SI units, kernel names)."""
        unknown = set(values) - set(self.parameter_names)
        if unknown:
            raise KeyError(f"unknown parameters: {', '.join(sorted(unknown))}")
        cfg = dataclasses.replace(self.config, values={**self.config.values, **values})
        return Model(cfg)

    def rigid(self) -> "Model":
        """The rigid-mount twin: same values, powertrain bolted to the frame."""
        if not self.topology.isolated:
            return self
        twin = self.topology.rigid_twin()
        values = {n: self.config.values[n] for n in twin.parameter_names}
        cfg = dataclasses.replace(self.config, name=f"{self.name} (rigid mount)", topology=twin,
                                  values=values, isolator_names=())
        return Model(cfg)

    # --- analyses (each in its own module) ----------------------------------------------
    def modal(self, params=None):
        from .analysis.modal import modal

        return modal(self, params)

    def frf(self, f_hz, kind="displacement", speed=None, params=None, **kwargs):
        from .analysis.frf import frf

        return frf(self, f_hz, kind=kind, speed=speed, params=params, **kwargs)

    def psd(self, f_hz, speed, road="A", params=None, **kwargs):
        from .analysis.psd import psd

        return psd(self, f_hz, speed, road=road, params=params, **kwargs)

    def time_response(self, t, road):
        from .analysis.timeresp import time_response

        return time_response(self, t, road)


def check_restrained(model: Model) -> None:
    """Raise a ConfigError if K is singular (e.g. isolators that leave the powertrain free)."""
    K = model.matrices().K
    d = np.sqrt(np.abs(np.diag(K)))
    if np.any(d == 0):
        free = [model.dofs[i] for i in np.flatnonzero(d == 0)]
        raise ConfigError(model.config.source, "isolators", f"nothing restrains {', '.join(free)}")
    scaled = K / np.outer(d, d)
    w, v = np.linalg.eigh(scaled)
    if w[0] < 1e-10 * w[-1]:
        shape = v[:, 0]
        dom = [model.dofs[i] for i in np.argsort(-np.abs(shape))[:3] if abs(shape[i]) > 0.1]
        key = "isolators" if model.topology.isolated else "swingarm"
        raise ConfigError(model.config.source, key,
                          "the stiffness matrix is singular: the layout leaves a rigid-body motion "
                          f"unrestrained (mostly {', '.join(dom)}); move or add isolators")


def load(name_or_path) -> Model:
    """Load a config file, or a shipped model by name (e.g. ``"kaul2019"``)."""
    model = Model(load_config(name_or_path))
    check_restrained(model)
    return model
