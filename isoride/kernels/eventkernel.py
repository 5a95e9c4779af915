"""Load cases of many parameter sets at once, in C (csrc/isoride_events.c): arrays in, peaks out.

Each set is a linear plant x' = A x + Bm f with contacts on deflections d = a q + b u, a sample
grid with the inputs' cubic coefficients per step, and a start state; the kernel integrates
every set as :func:`isoride.analysis.events.integrate` does (one set per thread) and returns,
per set, the least and largest values of the tracked outputs, the largest magnitude of pairs of
them and each contact's largest force over the samples. This module takes arrays only;
:mod:`isoride.analysis.events` builds them from a model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["EventArrays", "EventPeaks", "c_events", "events_library"]

STATUS = {1: "chatter", 2: "an exponential that is not finite", 3: "memory", 4: "a step count out of range"}


def events_library():
    """The C batch integrator, or None where no compiler builds it (the caller's Python loop
    serves, with one warning)."""
    import ctypes

    from .loader import solver_function

    return solver_function(["isoride_events.c", "fmu/expm.c"], "isoride_events", "isoride_events_batch",
                           [ctypes.c_int] * 11 + [ctypes.c_void_p] * 13 + [ctypes.c_int] + [ctypes.c_void_p] * 14
                           + [ctypes.c_int] * 2 + [ctypes.c_void_p] * 22,
                           "the load cases' C integrator is unavailable, using Python")


@dataclass
class EventArrays:
    """B sets of one load case, stacked (the set first); see csrc/isoride_events.c.

    A0 (B, ns, ns) the state matrix without contact changes, Minv (B, n, n), Bk, Bc (B, n, m);
    contacts: a (B, k, n), b (B, k, m), sign, offset, damping (B, k), pens, forces (B, k, s + 1)
    (padded past each spring's own points), segments (B, k), baseline (k,);
    the sample grids (G of them: one per set, or as ``grid`` (B,) assigns them): times (G, N + 1)
    (grid g's first steps[g] + 1), nominal (G,) its uniform step, U, UD (G, N, 4, m) the inputs'
    cubic coefficients per step, us, uds (G, N + 1, m) the inputs at the samples; x0 (B, ns),
    state0 (B, k); tracked outputs Tx (B, R, ns), Tu, Tud (B, R, m) and pairs (P, 2) of them; the
    contacts' names (for messages).

    Blocks (optional, see csrc/isoride_events.c): ``stride`` (at most that many steps in one, 1
    none) and the modal data of up to four contact states per set, state j of set b where
    ``modal[b, j]`` is 1: ``modal_states`` (B, K, k) the contact states, ``cond`` (B, K), ``lam_abs``
    (B, K, ns), ``Vinv`` (B, K, ns, ns) complex, ``TVa`` (B, K, R, ns), ``PV``, ``DV`` (B, K, k, ns)
    complex, ``Xinf`` (B, K, 4, ns, n) the forced motion's maps -A^-(k+1) Bm.
    """

    A0: np.ndarray
    Minv: np.ndarray
    Bk: np.ndarray
    Bc: np.ndarray
    a: np.ndarray
    b: np.ndarray
    sign: np.ndarray
    offset: np.ndarray
    damping: np.ndarray
    pens: np.ndarray
    forces: np.ndarray
    segments: np.ndarray
    baseline: np.ndarray
    steps: np.ndarray
    nominal: np.ndarray
    times: np.ndarray
    U: np.ndarray
    UD: np.ndarray
    us: np.ndarray
    uds: np.ndarray
    x0: np.ndarray
    state0: np.ndarray
    Tx: np.ndarray
    Tu: np.ndarray
    Tud: np.ndarray
    pairs: np.ndarray
    names: tuple = ()        # the contacts' names, for messages
    grid: np.ndarray = None  # (B,) each set's sample grid; None: set b on grid b
    stride: int = 1
    modal: np.ndarray = None
    cond: np.ndarray = None
    lam_abs: np.ndarray = None
    Vinv: np.ndarray = None
    TVa: np.ndarray = None
    PV: np.ndarray = None
    DV: np.ndarray = None
    Xinf: np.ndarray = None
    modal_states: np.ndarray = None


@dataclass(frozen=True)
class EventPeaks:
    """Per set: the tracked outputs' least and largest values (B, R), the pairs' largest
    magnitude (B, P), each contact's largest force (B, k), the changes of contact state (B,) and
    the grid steps covered by blocks (B,), taken as one where nothing could happen inside, and by
    stretches (B,), taken one by one without event checks where no contact could change state."""

    ymin: np.ndarray
    ymax: np.ndarray
    pair_max: np.ndarray
    force_max: np.ndarray
    events: np.ndarray
    blocks: np.ndarray = None
    stretched: np.ndarray = None


def c_events(arrays: EventArrays, threads: int = 1, max_events: int = 20000) -> EventPeaks:
    """Integrate every set of ``arrays`` in C on ``threads`` threads.

    Raises
    ------
    InputError
        A set whose contacts chatter (more than ``max_events`` changes of state), or whose
        exponential is not finite; naming the set.
    RuntimeError
        No C integrator (see :func:`events_library`).
    """
    fn = events_library()
    if fn is None:
        raise RuntimeError("the load cases' C integrator is not built")
    f64 = lambda x: np.ascontiguousarray(x, dtype=np.float64)   # noqa: E731
    i32 = lambda x: np.ascontiguousarray(x, dtype=np.int32)     # noqa: E731
    A0 = f64(arrays.A0)
    B, ns = A0.shape[0], A0.shape[1]
    n, m = arrays.Bk.shape[1], arrays.Bk.shape[2]
    k = arrays.sign.shape[1]
    smax = arrays.pens.shape[2] - 1          # at least one segment, contacts or none (the C refuses less)
    R, P, N = arrays.Tx.shape[1], arrays.pairs.shape[0], arrays.U.shape[1]
    G = arrays.times.shape[0]
    grid = i32(np.arange(B) if arrays.grid is None else arrays.grid)
    sets = [A0, f64(arrays.Minv), f64(arrays.Bk), f64(arrays.Bc), f64(arrays.a), f64(arrays.b), f64(arrays.sign),
            f64(arrays.offset), f64(arrays.damping), f64(arrays.pens), f64(arrays.forces), i32(arrays.baseline),
            i32(arrays.segments)]
    grids = [grid, i32(arrays.steps), f64(arrays.nominal), f64(arrays.times), f64(arrays.U), f64(arrays.UD),
             f64(arrays.us), f64(arrays.uds), f64(arrays.x0), i32(arrays.state0), f64(arrays.Tx), f64(arrays.Tu),
             f64(arrays.Tud), i32(arrays.pairs.reshape(P, 2))]
    if arrays.modal is None or arrays.stride < 2:      # no blocks: the modal data are not read
        stride, K, skip = 1, 0, [np.zeros(B, np.int32), np.zeros(1, np.int32)] + [np.zeros(1)] * 10
    else:
        stride = int(arrays.stride)
        modal, keys = np.asarray(arrays.modal), arrays.modal_states
        cond, lam_abs, Vinv, TVa, PV, DV, Xinf = (arrays.cond, arrays.lam_abs, arrays.Vinv, arrays.TVa, arrays.PV,
                                                  arrays.DV, arrays.Xinf)
        K = modal.shape[1]
        if K > 4:
            raise InputError(f"the load cases' C integrator takes modal data of at most 4 contact states per set, "
                             f"got {K}")
        skip = [i32(modal), i32(keys), f64(cond), f64(lam_abs), f64(Vinv.real), f64(Vinv.imag), f64(TVa),
                f64(PV.real), f64(PV.imag), f64(DV.real), f64(DV.imag), f64(Xinf)]
    ymin, ymax = np.empty((B, R)), np.empty((B, R))
    pmax, fmax = np.empty((B, P)), np.empty((B, k))
    events, status, last = np.zeros(B, np.int32), np.zeros(B, np.int32), np.zeros(B, np.int32)
    when = np.zeros(B)
    blocks, stretched = np.zeros(B, np.int32), np.zeros(B, np.int32)
    outs = [ymin, ymax, pmax, fmax, events, last, when, status, blocks, stretched]
    code = fn(B, n, ns, m, k, smax, R, P, N, int(threads), int(max_events), *(a.ctypes.data for a in sets), G,
              *(a.ctypes.data for a in grids), stride, K, *(a.ctypes.data for a in skip),
              *(a.ctypes.data for a in outs))
    if code != 0:
        raise InputError(f"the load cases' C integrator refused its sizes (n={n}, states={ns}, inputs={m}, "
                         f"contacts={k}, steps={N})")
    bad = np.flatnonzero(status)
    if bad.size:
        b = int(bad[0])
        if status[b] == 1:
            names = arrays.names or tuple(f"contact {c}" for c in range(k))
            raise InputError(f"parameter set {b}: more than {max_events} changes of contact state, the last at "
                             f"t = {when[b]:.6g} s on {names[last[b]]!r}: the contacts chatter (a stiff contact with "
                             "little damping on a light body?)")
        raise InputError(f"parameter set {b}: the load case's integration failed ({STATUS.get(int(status[b]), '?')})")
    return EventPeaks(ymin, ymax, pmax, fmax, events.astype(int), blocks.astype(int), stretched.astype(int))
