"""The model a user loads: a validated config bound to its topology's kernels."""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import os
from collections import namedtuple

import numpy as np

from .analysis.frf import DEFAULT_KIND
from .core.config import ModelConfig, load_config
from .core.errors import ConfigError, InputError
from .core.spec import check_parameter_sets
from .kernels.loader import get_kernel
from .kernels.options import ROUTES, check_route
from .kernels.system import _real_array

__all__ = ["Model", "Matrices", "load", "ROUTES", "DEFAULT_KIND"]

Matrices = namedtuple("Matrices", "M C K Khat Chat")


class Model:
    """A motorcycle model: parameter values, DOFs and the generated kernels.

    Parameters
    ----------
    config : ModelConfig
        A validated config (see :func:`isoride.core.config.load_config`).

    Raises
    ------
    InputError
        For anything but a ModelConfig, or values the parameter spec refuses.
    ConfigError
        For a model nothing restrains or whose modes are lost to rounding
        (:func:`check_restrained`), naming the key to change.
    """

    def __init__(self, config: ModelConfig):
        if not isinstance(config, ModelConfig):
            raise InputError(f"Model() takes a ModelConfig, got {type(config).__name__}; "
                             "isoride.load() takes a config's path or a shipped model's name")
        top = config.topology
        missing = [n for n in top.parameter_names if n not in config.values]
        if missing:
            raise InputError(f"values lacks {', '.join(missing)} ({top.name} needs every parameter)")
        check_parameter_sets(top.parameters, [config.values[n] for n in top.parameter_names], label="values")
        self.config = config
        self.topology = top
        self.kernel = get_kernel(top.without_mounts())
        self._kernel_count = len(top.kernel_parameters)
        check_restrained(self)
        if top.mounts:                # each mount's values and tables: a ConfigError where they leave no mount
            from .analysis.mounts import axis_model

            for m in self.mount_definitions:
                if m.model == "table":
                    try:
                        axis_model(m, m.values["k"])
                    except InputError as exc:
                        raise ConfigError(config.source, f"{m.key}.file", str(exc)) from None

    # --- description -------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.config.name

    @property
    def dofs(self) -> tuple:
        return self.topology.dofs

    @property
    def dof_units(self) -> tuple:
        return self.topology.dof_units

    @property
    def dof_descriptions(self) -> tuple:
        return self.topology.dof_descriptions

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
        """The parameter values in the order of :attr:`parameter_names`, SI units."""
        return self.config.parameter_vector()

    def kernel_params(self, params) -> np.ndarray:
        """The kernels' part of parameter vector(s) (..., P): all but the mounts' own parameters,
        which follow them (:func:`isoride.core.spec.mount_parameter_entries`)."""
        return params[..., :self._kernel_count]

    def __repr__(self):
        return f"<isoride.Model {self.name!r}: {self.topology.name}, {len(self.dofs)} DOF>"

    # --- parameters --------------------------------------------------------------------
    def check_params(self, params=None, restrained=True) -> np.ndarray:
        """``params`` as a float array of shape (P,) or (B, P), checked; default: the config's.

        ``restrained``: refuse a set that leaves a motion unrestrained (as a config is), except
        inside :func:`study_sets`, and one that leaves a frequency-dependent mount no model (a
        hydraulic mount without a rubber path), inside too; :meth:`matrices` and the Jacobians
        take any valid values, so that such a set's K can be looked at.

        Raises
        ------
        InputError
            For anything but a real array of that shape, values the parameter spec refuses, or
            (``restrained``) a set that leaves a motion free, naming the first such set.
        """
        if params is None:
            return self.parameter_vector()
        P = len(self.parameter_names)
        p = _real_array(params, "params")
        if p.ndim not in (1, 2) or p.shape[-1] != P or p.size == 0:
            raise InputError(f"params must have shape ({P},) or (B, {P}) in the order of "
                             f"model.parameter_names, got {p.shape}")
        # The same rules as a config's values (signs, plausible ranges, 0 < b < p), and as a model's
        # restraint (check_restrained): a set that leaves a motion free is named.
        p = np.ascontiguousarray(check_parameter_sets(self.parameters, p))
        if restrained:
            from .analysis.mounts import frequency_dependent_axes, mount_set_problem

            if _REFUSE_UNRESTRAINED.get():
                _refuse_unrestrained(self, p)
            if frequency_dependent_axes(self):          # the whole batch, before any chunk of it runs
                found = mount_set_problem(self, np.atleast_2d(p))
                if found is not None:
                    raise InputError(f"{_set_name(p, found[0])} {found[1]}")
        return p

    # --- matrices ----------------------------------------------------------------------
    def matrices(self, params=None, route: str = "auto") -> Matrices:
        """M, C, K (n×n) and Khat, Chat (n×2, columns front, rear), SI units.

        Parameters
        ----------
        params : array_like, shape (P,) or (B, P), optional
            Parameter vectors in the order of :attr:`parameter_names`, SI units; default: the
            config's. A batch adds a leading axis to every matrix.
        route : str
            One of :data:`ROUTES`. The C routes ("c", "c-lu", "c-modal") assemble with the
            generated C kernel, "modal" and "solve" with the NumPy one; "auto" uses C for
            batches where it builds. Both give the same numbers to rounding. Assembly runs on
            one thread.
        """
        route = check_route(route)
        p = self.check_params(params, restrained=False)
        use_c = route.startswith("c") or (route == "auto" and p.ndim == 2)
        k = self.kernel_params(p)
        out = self.kernel.matrices_c(k) if use_c else self.kernel.matrices_numpy(k)
        return Matrices(*out)

    def matrix_jacobians(self, params=None) -> Matrices:
        """Exact sensitivities dM/dp, dC/dp, dK/dp, dKhat/dp, dChat/dp (generated from the derivation).

        Parameters
        ----------
        params : array_like, shape (P,) or (B, P), optional
            As for :meth:`matrices`; default: the config's.

        Returns
        -------
        Matrices
            Five arrays with a parameter axis before the matrix axes: (P, n, n) and (P, n, 2),
            or (B, P, n, n) and (B, P, n, 2) for a batch; entry [k] is the derivative by
            ``parameter_names[k]``, in the matrix entry's SI unit per the parameter's. P counts
            the kernel's parameters: the mounts' own, last in the vector, move no matrix.
        """
        return Matrices(*_jacobian_module(self.kernel).matrix_jacobians(
            self.kernel_params(self.check_params(params, restrained=False))))

    def signal_jacobians(self, params=None, points=None):
        """Exact sensitivities of the signal matrices: dB/dp of the engine-load matrix
        (``kernel.module.loads``) and dCq/dp, dCv/dp, dCa/dp, dDu/dp, dDud/dp of the output
        matrices (``kernel.module.outputs``), generated from the derivation.

        Parameters
        ----------
        params : array_like, shape (P,) or (B, P), optional
            As for :meth:`matrices`; default: the config's.
        points : array_like, shape (k, 2), optional
            Sprung-body points (forward, up from its CoM, m) whose rows follow the base outputs;
            default: the config's (seat first), so the rows are those of :attr:`outputs`.

        Returns
        -------
        namedtuple (B, Cq, Cv, Ca, Du, Dud)
            Arrays with a parameter axis before the matrix axes, like :meth:`matrix_jacobians`:
            B (P, n, 3), Cq, Cv, Ca (P, n_out, n), Du, Dud (P, n_out, 5), a leading (B,) for a
            batch; entry [k] is the derivative by ``parameter_names[k]``, SI units (the kernel's
            parameters only, as for :meth:`matrix_jacobians`).
        """
        if points is None:
            points = list(self.points.values())
        pts = _real_array(points, "points")
        pts = pts.reshape(0, 2) if pts.size == 0 else np.atleast_2d(pts)
        if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
            raise InputError(f"points must be finite (k, 2) coordinates in m, got shape {pts.shape}")
        return _jacobian_module(self.kernel).signal_jacobians(
            self.kernel_params(self.check_params(params, restrained=False)), pts)

    def system(self, params=None):
        """The :class:`~isoride.kernels.system.LinearSystem` at one parameter vector."""
        from .kernels.system import LinearSystem

        p = self.check_params(params)
        if p.ndim != 1:
            raise InputError("system() takes one parameter vector (P,); use matrices() for batches")
        mats = self.matrices(p, route="modal")
        return LinearSystem(*mats, dofs=self.dofs, wheelbase=float(p[self.parameter_names.index("p")]),
                            dof_units=self.dof_units, dof_descriptions=self.dof_descriptions, name=self.name,
                            mounts=self.mount_axes(p))

    @functools.cached_property
    def mount_definitions(self) -> tuple:
        """The config's frequency-dependent isolator axes as it states them
        (:func:`isoride.core.mounts.axis_mounts`), read once; none for Kelvin-Voigt mounts.

        Raises
        ------
        ConfigError
            Where a mount's values leave no mount (a hydraulic one's rubber path k_r <= 0)."""
        from .core.mounts import axis_mounts

        return axis_mounts(self.config)

    def mount_axes(self, params=None) -> tuple:
        """The frequency-dependent isolator axes at one parameter vector, as
        :class:`~isoride.kernels.system.MountAxis` (none for Kelvin-Voigt mounts)."""
        from .analysis.mounts import frequency_dependent_axes, mount_axes
        from .analysis.transfer import point_array

        if not frequency_dependent_axes(self):
            return ()
        p = self.check_params(params)
        return mount_axes(self, p, self.kernel.module.outputs(self.kernel_params(p), point_array(self))[0])[0]

    # --- variants ----------------------------------------------------------------------
    def with_values(self, **values) -> "Model":
        """A copy with some parameter values replaced (SI units, names of :attr:`parameter_names`).

        Raises
        ------
        InputError
            For an unknown name, a value the parameter spec refuses, or where the new values leave a motion unrestrained (:func:`check_restrained`) or a
            mount without rubber: named as the call (its values), not as the config's file.
        """
        from .core.limits import check_number

        unknown = set(values) - set(self.parameter_names)
        if unknown:
            raise InputError(f"unknown parameters: {', '.join(sorted(unknown))} "
                             f"(see model.parameter_names)")
        new = {**self.config.values, **{k: check_number(v, k) for k, v in values.items()}}
        try:
            return Model(dataclasses.replace(self.config, values=new))  # checks the values and the restraint
        except ConfigError as exc:                                      # the values given, not the file, did it
            given = ", ".join(f"{k}={new[k]:.6g}" for k in values)
            raise InputError(f"with_values({given}): {exc.key + ': ' if exc.key else ''}{exc.problem}") from None

    def rigid(self) -> "Model":
        """The rigid-mount twin: same values, powertrain bolted to the frame (checked as every
        Model is: :func:`check_restrained`)."""
        if not self.topology.isolated:
            return self
        twin = self.topology.rigid_twin()
        values = {n: self.config.values[n] for n in twin.parameter_names}
        cfg = dataclasses.replace(self.config, name=f"{self.name} (rigid mount)", topology=twin,
                                  values=values, isolator_names=())
        return Model(cfg)

    def rigid_params(self, params=None) -> np.ndarray:
        """The rigid twin's parameter vector(s) taken from this model's (P,) or (B, P)."""
        p = self.check_params(params)
        twin = self.topology.rigid_twin().parameter_names
        return p[..., [self.parameter_names.index(n) for n in twin]]

    # --- analyses (each in its own module) ----------------------------------------------
    def modal(self, params=None, route="auto", threads=None):
        """Natural modes; see :func:`isoride.analysis.modal.modal`."""
        from .analysis.modal import modal

        return modal(self, params=params, route=route, threads=threads)

    def decoupling(self, params=None, powertrain=None, engine=None, route="auto", threads=None):
        """Kinetic-energy shares, the powertrain modes and the idle firing margin; see
        :func:`isoride.analysis.decoupling.decoupling`."""
        from .analysis.decoupling import decoupling

        return decoupling(self, params=params, powertrain=powertrain, engine=engine, route=route, threads=threads)

    def frf(self, f_hz, kind=DEFAULT_KIND, speed=None, params=None, route="auto", threads=None):
        """Frequency response to road input; see :func:`isoride.analysis.frf.frf`."""
        from .analysis.frf import frf

        return frf(self, f_hz, kind=kind, speed=speed, params=params, route=route, threads=threads)

    def psd(self, f_hz, speed, road="A", params=None, rms_only=False, route="auto", threads=None):
        """Acceleration PSD on a random road; see :func:`isoride.analysis.psd.psd`."""
        from .analysis.psd import psd

        return psd(self, f_hz, speed, road=road, params=params, rms_only=rms_only, route=route,
                   threads=threads)

    def time_response(self, t, road, params=None, route="auto", threads=None):
        """Time response to a road; see :func:`isoride.analysis.timeresp.time_response`."""
        from .analysis.timeresp import time_response

        return time_response(self, t, road, params=params, route=route, threads=threads)

    def comfort(self, speed, road="A", seat=None, f_hz=None, params=None, route="auto", threads=None, at=None):
        """ISO 2631-1 comfort where the rider sits (``at`` the seat, by default) or at a DOF such
        as an added rider's (``at="y_rider"``); see :func:`isoride.analysis.comfort.comfort`."""
        from .analysis.comfort import comfort

        return comfort(self, speed, road=road, seat=seat, f_hz=f_hz, params=params, route=route,
                       threads=threads, at=at)

    def state_space(self, inputs=None, outputs=None, params=None, library="control", pade=None, speed=None):
        """A python-control or SciPy state-space system; see :func:`isoride.export.statespace.state_space`."""
        from .export.statespace import state_space

        return state_space(self, inputs=inputs, outputs=outputs, params=params, library=library,
                           pade=pade, speed=speed)

    # --- named inputs and outputs, engine excitation, statics (analysis.transfer, engine, static)
    # Each is built once per model: the analyses look names up in them per call.
    @functools.cached_property
    def inputs(self) -> tuple:
        """Named inputs ``(name, unit, description)``: road_front, road_rear, engine_fx, engine_fy, engine_m."""
        from .analysis.transfer import input_signals

        return input_signals(self)

    @functools.cached_property
    def points(self):
        """Named sprung-body points ``{name: (x, y)}`` (m from the sprung CoM, forward and up), seat
        first, then the config's ``[points]`` (read-only)."""
        from types import MappingProxyType

        from .core.points import sprung_points

        return MappingProxyType(sprung_points(self.config))

    @functools.cached_property
    def outputs(self) -> tuple:
        """Named outputs ``(name, unit, description)``; see :func:`isoride.analysis.transfer.transfer`."""
        from .analysis.transfer import output_signals

        return output_signals(self)

    def transfer(self, f_hz, inputs=None, outputs=None, params=None, route="auto", threads=None):
        """Complex response (N, n_out, n_in) between named signals; see :func:`isoride.analysis.transfer.transfer`."""
        from .analysis.transfer import transfer

        return transfer(self, f_hz, inputs=inputs, outputs=outputs, params=params, route=route, threads=threads)

    @property
    def engine(self):
        """The validated ``[engine]`` table (:class:`isoride.core.engine.EngineSpec`)."""
        from .core.engine import engine_of

        return engine_of(self.config)

    def engine_response(self, rpm, outputs=None, params=None, engine=None, route="auto", threads=None):
        """Response to the engine's shaking orders; see :func:`isoride.analysis.engine.engine_response`."""
        from .analysis.engine import engine_response

        return engine_response(self, rpm, outputs=outputs, params=params, engine=engine, route=route,
                               threads=threads)

    def exposure(self, rpm, speed, road="A", points=None, hours=8.0, params=None, f_hz=None, route="auto",
                 threads=None):
        """Hand-arm (grips, pegs) and whole-body (seat) vibration exposure from the road and the
        engine orders; see :func:`isoride.analysis.exposure.exposure`."""
        from .analysis.exposure import exposure

        return exposure(self, rpm, speed, road=road, points=points, hours=hours, params=params, f_hz=f_hz,
                        route=route, threads=threads)

    def static(self, loads=None, gravity=True, params=None):
        """Static equilibrium under gravity (and extra loads); see :func:`isoride.analysis.static.static`."""
        from .analysis.static import static

        return static(self, loads=loads, gravity=gravity, params=params)

    def event(self, case, params=None, duration=None, dt=None, contacts=None):
        """Response in time to a load case (a bump, a launch ... or a name of the config's
        ``[load_cases]``) with the config's snubbers, bump stops and tyre lift-off; see
        :func:`isoride.analysis.events.event`."""
        from .analysis.events import event

        return event(self, case, params=params, duration=duration, dt=dt, contacts=contacts)


@functools.lru_cache(maxsize=None)
def _jacobian_module(kernel):
    """The generated ``<topology>_jacobians`` module of a kernel (committed, cached or derived now)."""
    from .kernels.loader import sensitivities

    return sensitivities(kernel)


RESTRAINT_FLOOR_HZ = 0.01     # a mode below this is a motion nothing restrains (check_restrained)
RESTRAINT_SPREAD = 1e-12      # the least ratio of the lowest to the highest eigenvalue the arithmetic resolves
RESTRAINT_CHUNK = 4096        # sets checked at once: the check's memory stays bounded whatever the batch

# Whether check_params refuses a set that leaves a motion unrestrained: yes for a caller's params=,
# no inside a study's quantities (study_sets), whose designs and scattered sets are taken as they come.
_REFUSE_UNRESTRAINED = contextvars.ContextVar("isoride_refuse_unrestrained", default=True)


@contextlib.contextmanager
def study_sets():
    """Within: :meth:`Model.check_params` applies the value rules alone. A study's quantities
    evaluate its designs so (an optimiser may propose a design that leaves a motion free; it gets
    that design's numbers, a 0 Hz mode among them, not an error that stops the run), and without
    the restraint check's cost on every call of a generation."""
    token = _REFUSE_UNRESTRAINED.set(False)
    try:
        yield
    finally:
        _REFUSE_UNRESTRAINED.reset(token)


def _set_name(p, b) -> str:
    """How an error names set ``b`` of ``p``: "params" for one vector, "params[b]" in a batch."""
    return "params" if np.ndim(p) == 1 else f"params[{b}]"


def _refuse_unrestrained(model: Model, p) -> None:
    """An InputError naming the first parameter set of ``p`` ((P,) or (B, P), checked values) whose
    stiffness leaves a motion unrestrained or whose modes span more than the arithmetic resolves
    (:func:`restraint_problem`)."""
    found = restraint_problem(model, p)
    if found is not None:
        b, text = found
        raise InputError(f"{_set_name(p, b)}: {text}")


def restraint_problem(model: Model, p):
    """(index, what is wrong) of the first set of ``p`` ((P,) or (B, P), checked values) that
    leaves a motion unrestrained or whose modes span more than the arithmetic resolves, by the
    rules of :func:`check_restrained` (which names the key to blame, for one model); None where
    every set is restrained. In chunks of :data:`RESTRAINT_CHUNK` sets."""
    P = np.atleast_2d(p)
    for start in range(0, P.shape[0], RESTRAINT_CHUNK):
        found = _restraint_chunk(model, P[start:start + RESTRAINT_CHUNK])
        if found is not None:
            return start + found[0], found[1]
    return None


def _restraint_chunk(model: Model, P):
    """:func:`restraint_problem` of the sets ``P`` (b, P)."""
    floor = (2 * np.pi * RESTRAINT_FLOOR_HZ) ** 2
    with np.errstate(all="ignore"):
        M, _, K, *_ = model.kernel.matrices_numpy(model.kernel_params(P))
        # A screen without eigenvalues: K - s M positive definite, s the larger of the floor and
        # the spread times trace(M^-1 K) >= the highest eigenvalue, means every eigenvalue passes
        # both rules; only a batch that fails it is decided by the eigenvalues themselves.
        try:
            top = np.trace(np.linalg.solve(M, K), axis1=-2, axis2=-1)
            shift = np.maximum(floor, RESTRAINT_SPREAD * top)
            if np.all(np.isfinite(top)):
                np.linalg.cholesky(K - shift[:, None, None] * M)
                return None
        except np.linalg.LinAlgError:
            pass
        try:
            L = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            return None                                   # (values the spec accepts keep M positive definite)
        A = np.linalg.solve(L, np.swapaxes(np.linalg.solve(L, K), -1, -2))       # L^-1 K L^-T
        lam, vec = np.linalg.eigh((A + np.swapaxes(A, -1, -2)) / 2)
    lo, hi = lam[:, 0], lam[:, -1]
    bad = np.flatnonzero(~np.isfinite(lam).all(axis=1) | (lo < floor) | (lo < RESTRAINT_SPREAD * hi))
    if not bad.size:
        return None
    b = int(bad[0])
    freq = lambda x: np.sqrt(max(x, 0.0)) / (2 * np.pi)   # noqa: E731
    if not np.isfinite(lam[b]).all():
        return b, "the stiffness matrix is not finite"
    if lo[b] < floor:
        shape = np.abs(np.linalg.solve(np.swapaxes(L[b], -1, -2), vec[b, :, 0]))      # the mode, L^-T v
        dofs = [model.dofs[i] for i in np.argsort(-shape) if shape[i] > 0.3 * shape.max()]
        return b, (f"the stiffness matrix is singular: nothing restrains a motion of mostly {', '.join(dofs[:3])} "
                   f"(lowest mode {freq(lo[b]):.2g} Hz)")
    return b, (f"the modes span too wide a range ({freq(lo[b]):.3g} Hz to {freq(hi[b]):.3g} Hz): the lowest are "
               "lost to rounding")


def check_restrained(model: Model) -> None:
    """Raise a ConfigError, naming the key to blame, if the model is singular or absurd.

    Every :class:`Model` runs it when it is made (:func:`load`, ``Model(config)``,
    :meth:`Model.with_values`, :meth:`Model.rigid`).

    The undamped eigenvalues lambda = omega^2 of ``K v = lambda M v`` decide: a mode below
    ``0.01 Hz`` is a motion nothing restrains (isolators that leave the powertrain free, a
    swing arm at 90 deg), and a lowest/highest ratio below ``1e-12`` leaves the lowest modes
    within rounding error. The key blamed is the parameter whose change (x1.5 or /1.5 for a
    positive kind, 5 % of its design range otherwise) moves the offending eigenvalue most.
    """
    floor, spread = (2 * np.pi * RESTRAINT_FLOOR_HZ) ** 2, RESTRAINT_SPREAD
    source, pars = model.config.source, model.topology.kernel_parameters     # what K and M depend on
    p0 = model.kernel_params(model.parameter_vector())

    def eigen(P):
        M, _, K, *_ = model.kernel.matrices_numpy(P)
        L = np.linalg.cholesky(M)
        X = np.linalg.solve(L, K)                                     # L^-1 K
        A = np.linalg.solve(L, np.swapaxes(X, -1, -2))                # L^-1 K L^-T
        return np.linalg.eigh((A + np.swapaxes(A, -1, -2)) / 2), K

    try:
        with np.errstate(all="ignore"):
            (lam, vec), K0 = eigen(p0)
    except np.linalg.LinAlgError:
        raise ConfigError(source, None, "the mass matrix is not positive definite") from None
    lo, hi = lam[0], lam[-1]
    if not (np.isfinite(lam).all() and np.isfinite(K0).all()):
        raise ConfigError(source, None, "the stiffness matrix is not finite")
    if lo >= floor and lo >= spread * hi:
        return
    # Each parameter K depends on, changed a little either way.
    trials, index = [], []
    for j, par in enumerate(pars):
        v = p0[j]
        if par.log:
            steps = (v * 1.5, v / 1.5) if v > 0 else (par.bounds[0], par.bounds[0])
        else:
            d = 0.05 * (par.bounds[1] - par.bounds[0])
            steps = (v + d, v - d)
        for s in steps:
            q = p0.copy()
            q[j] = s
            trials.append(q)
            index.append(j)
    try:
        with np.errstate(all="ignore"):
            (lam_t, _), K_t = eigen(np.array(trials))
    except np.linalg.LinAlgError:
        lam_t, K_t = np.full((len(trials), len(lam)), np.nan), np.broadcast_to(K0, (len(trials), *K0.shape))
    index = np.array(index)
    moves = ~np.all(K_t == K0, axis=(-1, -2))
    freq = lambda x: np.sqrt(max(x, 0.0)) / (2 * np.pi)
    if lo < floor:
        shape = np.abs(vec[:, 0])
        dofs = [model.dofs[i] for i in np.argsort(-shape) if shape[i] > 0.3 * shape.max()]
        gain = np.where(moves, np.nan_to_num(lam_t[:, 0], nan=-np.inf), -np.inf)
        best = int(np.argmax(gain))
        text = (f"the stiffness matrix is singular: nothing restrains a motion of mostly {', '.join(dofs[:3])} "
                f"(lowest mode {freq(lo):.2g} Hz)")
        if gain[best] >= floor:
            par = pars[index[best]]
            raise ConfigError(source, par.toml_key, f"{text}; changing {par.name} restrains it most")
        lead = dofs[0]
        for i, body in enumerate(model.topology.extras.bodies):      # a body the config adds, held too little
            motion = next((m for m, d in body.dofs if d == lead), None)
            if motion is not None:
                along = {"x": "along x", "y": "along y"}.get(motion, "in pitch")
                raise ConfigError(source, f"bodies[{i}]", f"{text}; no connector holds {body.name} {along}: "
                                                          f"add a [[connectors]] entry that does")
        key = "isolators" if model.topology.isolated else "swingarm"
        raise ConfigError(source, key, f"{text}; move or add isolators")
    with np.errstate(all="ignore"):
        spread_t = np.abs(np.log(np.where(moves, lam_t[:, -1], hi) / hi))
    par = pars[index[int(np.argmax(np.nan_to_num(spread_t)))]]
    raise ConfigError(source, par.toml_key,
                      f"the modes span too wide a range ({freq(lo):.3g} Hz to {freq(hi):.3g} Hz): the "
                      f"lowest are lost to rounding; the highest is set mostly by {par.name}")


def load(name_or_path) -> Model:
    """Load a config file, or a shipped model by name (e.g. ``"kaul2019"``).

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A TOML config's path, or the name of a shipped model (``isoride.core.config.shipped_models()``).
    """
    if not isinstance(name_or_path, (str, os.PathLike)):
        raise InputError(f"load() takes a config path or a shipped model's name, got {name_or_path!r}")
    return Model(load_config(name_or_path))
