"""The model as a state-space system for python-control or SciPy.

Eq. 10 with the named inputs and outputs of :mod:`isoride.analysis.transfer`, and the road's
rate as an input of its own:

    x = [q, qd],   w = [u_f, u_r, ud_f, ud_r, F_x, F_y, M_p]
    x' = A x + B w,   A = [[0, I], [-M^-1 K, -M^-1 C]]
    y  = C x + D w    (every output of ``model.outputs``: DOFs, velocities, accelerations,
                       isolator forces and deflections, frame loads, tyre loads, travel, points)

u_f, u_r are the road heights under the front and the rear tyre (m), ud_f, ud_r their vertical
velocities (m/s): the inputs ``road_front``, ``road_rear``, ``road_front_rate``,
``road_rear_rate``, as the FMU takes them; then ``engine_fx``, ``engine_fy`` (N) and
``engine_m`` (N*m) at the powertrain CoM. Taking the road's rate as an input keeps every output
proper: the tyre damping passes the road's rate straight to the unsprung accelerations, so an
acceleration output of the road height alone would need a derivative of the input. The
response to a road displacement u is that to the pair (u, s u):

    H_road(s) = H(s)[:, road] + s H(s)[:, road_rate]

which is :func:`isoride.analysis.transfer.transfer` (and :func:`isoride.analysis.frf.frf`).

The wheelbase delay, u_r(t) = u_f(t - p/V), is not a finite-dimensional system (its transfer
function e^(-s p/V) is transcendental). With ``pade=N`` (and a ``speed``) the rear input is
made from the front one by the [N/N] Pade approximant of that delay, realised as a cascade of
all-pass sections (N more states); the system then takes the front road only. The
approximant's gain is exactly 1 at every frequency; its phase is within ``tol`` of the delay's
for omega p/V up to :func:`pade_band` (in Hz, :func:`pade_band_hz`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError, IsorideError

__all__ = ["ROAD_INPUTS", "StateSpaceMatrices", "signals", "input_map", "state_space", "state_space_matrices",
           "pade_delay", "pade_band", "pade_band_hz", "MAX_PADE_ORDER"]

ROAD_INPUTS = ("road_front", "road_rear", "road_front_rate", "road_rear_rate")
MAX_PADE_ORDER = 16
LIBRARIES = ("control", "scipy")


@dataclass(frozen=True)
class StateSpaceMatrices:
    """x' = A x + B w, y = C x + D w with the names and SI units of every signal."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple
    inputs: tuple
    outputs: tuple
    input_units: tuple
    output_units: tuple

    def select(self, inputs=None, outputs=None) -> "StateSpaceMatrices":
        """The same system restricted to some inputs and outputs (by name, in the order given)."""
        ii = _indices(inputs, self.inputs, "input")
        oo = _indices(outputs, self.outputs, "output")
        return StateSpaceMatrices(self.A, self.B[:, ii], self.C[oo], self.D[np.ix_(oo, ii)], self.states,
                                  tuple(self.inputs[i] for i in ii), tuple(self.outputs[i] for i in oo),
                                  tuple(self.input_units[i] for i in ii), tuple(self.output_units[i] for i in oo))

    def frequency_response(self, f_hz) -> np.ndarray:
        """C (j w I - A)^-1 B + D, shape (len(f_hz), n_outputs, n_inputs)."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        n = self.A.shape[0]
        X = np.linalg.solve(s[:, None, None] * np.eye(n) - self.A, np.broadcast_to(self.B, (s.size, *self.B.shape)))
        return self.C @ X + self.D


def _indices(names, available, kind):
    if names is None:
        return list(range(len(available)))
    if isinstance(names, str):
        names = [names]
    out = []
    for name in names:
        if name not in available:
            raise InputError(f"unknown {kind} {name!r}; the {kind}s are: {', '.join(available)}")
        out.append(available.index(name))
    if not out:
        raise InputError(f"choose at least one {kind}")
    return out


def signals(model):
    """The state-space inputs (name, unit, description): each road height, then each road
    rate, then the model's other inputs (engine forces); and ``model.outputs``."""
    ins = list(model.inputs)
    road = [s for s in ins if s.name.startswith("road_")]
    rates = [type(s)(f"{s.name}_rate", f"{s.unit}/s", f"{s.description}: its rate") for s in road]
    return (*road, *rates, *(s for s in ins if not s.name.startswith("road_"))), tuple(model.outputs)


def input_map(model):
    """W_u, W_ud with u = W_u w and ud = W_ud w for the state-space inputs w of :func:`signals`.

    Only the road inputs' rates enter the model (through Chat and the outputs' Dud); the
    rates of the other inputs are taken as 0, which the kernels' zero columns make exact.
    """
    names = [s.name for s in model.inputs]
    road = [i for i, n in enumerate(names) if n.startswith("road_")]
    other = [i for i, n in enumerate(names) if not n.startswith("road_")]
    nu, nw = len(names), len(names) + len(road)
    Wu, Wud = np.zeros((nu, nw)), np.zeros((nu, nw))
    for k, i in enumerate(road):
        Wu[i, k] = 1.0
        Wud[i, len(road) + k] = 1.0
    for k, i in enumerate(other):
        Wu[i, 2 * len(road) + k] = 1.0
    return Wu, Wud, other


def state_space_matrices(model, params=None, pade=None, speed=None) -> StateSpaceMatrices:
    """The matrices of the state-space form of ``model`` (see the module docstring).

    Parameters
    ----------
    model : Model
    params : array_like (P,), optional
        One parameter vector (SI, kernel order); default: the config's.
    pade : int, optional
        Order N of the Pade approximant of the wheelbase delay (1 to :data:`MAX_PADE_ORDER`);
        needs ``speed``. The road inputs are then ``road_front`` and ``road_front_rate`` only.
    speed : float, optional
        Forward speed, m/s (only with ``pade``).
    """
    from ..analysis.transfer import signal_matrices
    from ..core.errors import KernelError

    if params is not None and np.ndim(params) != 1:
        raise InputError("state_space takes one parameter vector, shape (P,)")
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = signal_matrices(model, params)
    Wu, Wud, other = input_map(model)
    if np.any(Bc[:, other]) or np.any(Dud[:, other]):
        raise KernelError(f"{model.topology.name}: the rate of a non-road input enters the model")
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    Bq = Minv @ (Bk @ Wu + Bc @ Wud)                    # qdd = Bq w - M^-1 K q - M^-1 C qd
    D = Ca @ Bq + Du @ Wu + Dud @ Wud
    dofs = model.dofs
    states = (*dofs, *(f"{d}_vel" for d in dofs))
    axes, Dd = _mount_axes(model, params, Cq)
    if not axes:
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
        B = np.vstack([np.zeros_like(Bq), Bq])
        Cs = np.hstack([Cq - Ca @ Minv @ K, Cv - Ca @ Minv @ C])
    else:
        A, B, Cs, internal = _with_mount_states(M, C, K, Bq, Cq, Cv, Ca, axes, Dd)
        states = (*states, *internal)
    ins, outs = signals(model)
    out = StateSpaceMatrices(A, B, Cs, D, states, tuple(s.name for s in ins), tuple(s.name for s in outs),
                             tuple(s.unit for s in ins), tuple(s.unit for s in outs))
    if pade is None:
        if speed is not None:
            raise InputError("speed is only used with pade=N (the wheelbase delay's approximant)")
        return out
    from ..kernels.system import check_speed

    if speed is None:
        raise InputError("pade=N needs the forward speed (m/s) that sets the wheelbase delay")
    wheelbase = model.wheelbase if params is None else float(params[model.parameter_names.index("p")])
    return _with_pade(out, pade_delay(pade, wheelbase / check_speed(speed)))


def _mount_axes(model, params, Cq):
    """The model's frequency-dependent axes at ``params`` and the output column of each."""
    from ..analysis.mounts import frequency_dependent_axes, mount_axes

    if getattr(model, "config", None) is None or not frequency_dependent_axes(model):
        return (), None
    return mount_axes(model, model.check_params(params), Cq)


def _with_mount_states(M, C, K, Bq, Cq, Cv, Ca, axes, Dd):
    """A, B, C of x = [q, qd, z] with the mounts' states z (their state forms): each output that an
    axis' force moves (its column of Dd) takes the mount's force in place of k e + c e'.

    Returns (A, B, C, names of the states z)."""
    from ..kernels.system import LinearSystem, mount_force_map

    n = M.shape[0]
    zero = np.zeros((n, 2))
    sys = LinearSystem(M, C, K, zero, zero, tuple(f"q{i}" for i in range(n)), 1.0, ("m",) * n, mounts=axes)
    A = sys.state_matrix()
    ns = A.shape[0]
    B = np.zeros((ns, Bq.shape[1]))
    B[n:2 * n] = Bq
    Cs = np.hstack([Cq, Cv, np.zeros((Cq.shape[0], ns - 2 * n))]) + Ca @ A[n:2 * n]
    Cs += Dd @ mount_force_map(n, axes)               # the mounts' forces beyond k e + c e'
    return A, B, Cs, tuple(name for name, _ in sys.internal_states)


def _with_pade(ss: StateSpaceMatrices, delay_system) -> StateSpaceMatrices:
    """Feed the rear road inputs from the front ones through a delay system (a, b, c, d).

    With the delay's state z (z' = a z + b u_f): u_r = c z + d u_f and, differentiating,
    ud_r = c a z + c b u_f + d ud_f. So w = Wz z + Wv v, v = w without u_r and ud_r.
    """
    a, b, c, d = delay_system
    N, nx, nw = a.shape[0], ss.A.shape[0], len(ss.inputs)
    i = {name: ss.inputs.index(name) for name in ROAD_INPUTS}
    keep = [k for k in range(nw) if k not in (i["road_rear"], i["road_rear_rate"])]
    col = {k: j for j, k in enumerate(keep)}
    Wz, Wv = np.zeros((nw, N)), np.zeros((nw, len(keep)))
    for k in keep:
        Wv[k, col[k]] = 1.0
    Wz[i["road_rear"]] = c[0]
    Wv[i["road_rear"], col[i["road_front"]]] = d[0, 0]
    Wz[i["road_rear_rate"]] = (c @ a)[0]
    Wv[i["road_rear_rate"], col[i["road_front"]]] = (c @ b)[0, 0]
    Wv[i["road_rear_rate"], col[i["road_front_rate"]]] = d[0, 0]
    drive = np.zeros((N, len(keep)))
    drive[:, col[i["road_front"]]] = b[:, 0]
    A = np.block([[ss.A, ss.B @ Wz], [np.zeros((N, nx)), a]])
    B = np.vstack([ss.B @ Wv, drive])
    C = np.hstack([ss.C, ss.D @ Wz])
    D = ss.D @ Wv
    states = (*ss.states, *(f"pade{k + 1}" for k in range(N)))
    return StateSpaceMatrices(A, B, C, D, states, tuple(ss.inputs[k] for k in keep), ss.outputs,
                              tuple(ss.input_units[k] for k in keep), ss.output_units)


# --- the wheelbase delay -----------------------------------------------------------------
def _check_order(order) -> int:
    if isinstance(order, bool) or int(order) != order or not 1 <= order <= MAX_PADE_ORDER:
        raise InputError(f"pade must be an integer order from 1 to {MAX_PADE_ORDER}, got {order!r}")
    return int(order)


def pade_coefficients(order: int) -> np.ndarray:
    """c_k, k = 0..N, of the [N/N] Pade approximant of e^-x: sum c_k (-x)^k / sum c_k x^k."""
    N = _check_order(order)
    return np.array([math.factorial(2 * N - k) * math.factorial(N)
                     / (math.factorial(2 * N) * math.factorial(k) * math.factorial(N - k)) for k in range(N + 1)])


def pade_delay(order: int, delay: float):
    """State-space (a, b, c, d) of the [N/N] Pade approximant of e^(-s delay), delay in s.

    Realised as a cascade of all-pass sections, one per real pole and one per complex pair of
    poles r of the denominator Q: R(x) = prod (-x - r)/(x - r), x = s * delay.
    """
    N = _check_order(order)
    delay = float(delay)
    if not (np.isfinite(delay) and delay > 0):
        raise InputError(f"the delay must be positive, got {delay!r} s")
    roots = np.roots(pade_coefficients(N)[::-1])
    sections = []
    for r in sorted(roots[roots.imag >= -1e-12 * np.abs(roots)], key=lambda r: r.real):
        if abs(r.imag) <= 1e-9 * abs(r):       # -(x + r)/(x - r) = -1 - 2r/(x - r)
            rr = r.real
            sections.append((np.array([[rr]]), np.array([[1.0]]), np.array([[-2 * rr]]), np.array([[-1.0]])))
        else:                                  # 1 + 4 al x / (x^2 - 2 al x + rho^2), scaled states
            al, rho = r.real, abs(r)
            sections.append((np.array([[0.0, rho], [-rho, 2 * al]]), np.array([[0.0], [1.0]]),
                             np.array([[0.0, 4 * al]]), np.array([[1.0]])))
    a, b, c, d = sections[0]
    for a2, b2, c2, d2 in sections[1:]:        # series: the next section is driven by y
        a = np.block([[a, np.zeros((a.shape[0], a2.shape[0]))], [b2 @ c, a2]])
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        d = d2 @ d
    return a / delay, b / delay, c, d


def _pade_error(N, x):
    cf = pade_coefficients(N)
    jx = 1j * np.asarray(x, dtype=float)
    R = np.polyval(cf[::-1], -jx) / np.polyval(cf[::-1], jx)
    return np.abs(R - np.exp(-jx))


def pade_band(order: int, tol: float = 1e-2) -> float:
    """The largest x = omega * delay below which |R(jx) - e^-jx| <= tol (dimensionless).

    For tol = 1e-2: 0.50 for N = 1, 4.24 for N = 4, 10.6 for N = 8, 24.6 for N = 16.
    """
    N = _check_order(order)
    if not 0 < tol < 1:
        raise InputError(f"tol must be in (0, 1), got {tol!r}")
    x = np.linspace(0, 4.0 * N + 4.0, 40001)[1:]
    bad = np.flatnonzero(_pade_error(N, x) > tol)
    lo, hi = (x[bad[0] - 1] if bad[0] else 0.0), x[bad[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _pade_error(N, mid) <= tol else (lo, mid)
    return float(lo)


def pade_band_hz(order: int, speed: float, wheelbase: float, tol: float = 1e-2) -> float:
    """:func:`pade_band` as a frequency, Hz, for the delay wheelbase/speed (m, m/s)."""
    from ..kernels.system import check_speed

    return pade_band(order, tol) * check_speed(speed) / (2 * np.pi * float(wheelbase))


# --- the libraries -----------------------------------------------------------------------
def state_space(model, inputs=None, outputs=None, params=None, library="control", pade=None, speed=None):
    """``model`` as a ``control.StateSpace`` or a ``scipy.signal.StateSpace``.

    Parameters
    ----------
    model : Model
    inputs, outputs : list of str, optional
        Names of the inputs and outputs to keep, in that order (default: all). Inputs:
        ``road_front``, ``road_rear`` (road height under the tyre, m), ``road_front_rate``,
        ``road_rear_rate`` (its vertical velocity, m/s), ``engine_fx``, ``engine_fy`` (N),
        ``engine_m`` (N*m). Outputs: the names of ``model.outputs`` (every DOF ``<dof>``, its
        ``<dof>_vel`` and ``<dof>_acc``, ``iso1_fx`` ..., ``seat_ay`` ...), in their SI units.
    params : array_like (P,), optional
        Parameter vector (SI, kernel order); default: the config's.
    library : {"control", "scipy"}
        python-control (>= 0.10, the extra ``isoride[control]``) with named inputs, outputs and
        states; or SciPy, whose system carries no names: the returned object gets
        ``input_names``, ``output_names`` and ``state_names`` attributes instead.
    pade : int, optional
        The wheelbase delay is not finite-dimensional; ``pade=N`` with ``speed`` (m/s)
        approximates it by the [N/N] Pade approximant (N extra states ``pade1`` ...), feeding
        the rear tyre from the front road: the rear road inputs are then dropped. Within 1e-2
        of the exact delay up to :func:`pade_band_hz`.
    speed : float, optional
        Forward speed, m/s (with ``pade``).

    Returns
    -------
    control.StateSpace or scipy.signal.StateSpace
        States x = [q, qd] (m, rad, m/s, rad/s), then the Pade states.
    """
    if library not in LIBRARIES:
        raise InputError(f"library must be one of {', '.join(LIBRARIES)}, got {library!r}")
    ss = state_space_matrices(model, params, pade=pade, speed=speed).select(inputs, outputs)
    if library == "scipy":
        from scipy import signal

        out = signal.StateSpace(ss.A, ss.B, ss.C, ss.D)
        out.input_names, out.output_names, out.state_names = ss.inputs, ss.outputs, ss.states
        return out
    try:
        import control
    except ImportError:
        raise IsorideError("python-control is not installed: pip install 'isoride[control]'") from None
    return control.ss(ss.A, ss.B, ss.C, ss.D, inputs=list(ss.inputs), outputs=list(ss.outputs),
                      states=list(ss.states), name=model.name)
