"""The study quantities of the load cases: the excursion and the snubber force of many parameter
sets, by the C or the Python integrator."""
from __future__ import annotations

import numpy as np

from ...core.contacts import contacts_of
from ...core.errors import InputError
from ...core.limits import check_number
from .batch import _peaks_c
from .cases import load_case
from .prepare import MIN_DT, AtMost
from .results import _peaks_python


ENGINES = ("auto", "c", "python")


def case_peaks(model, case, P, engine="auto", threads=None, dt=None) -> list:
    """Each parameter set's peaks over one load case (a :class:`CasePeaks` per row of ``P``).

    ``engine``: "c" the batched C integrator (csrc/isoride_events.c, the sets split over
    ``threads``), "python" :func:`integrate` set by set, "auto" C where a compiler builds it.
    Both integrate the same piecewise-linear system exactly between changes of contact state;
    where a change falls inside a step, Python fits the inputs' cubic again over the rest of the
    step, C restricts the step's cubic to it (the two differ by the cubic's interpolation error).
    ``dt``: the sample interval at most, s (default: a tenth of the period of each set's highest
    mode in any contact state, as :func:`event`; a set whose fastest contact needs a finer step
    gets a quarter of its period, :class:`isoride.analysis.events.prepare.AtMost`); the peaks are
    over the samples (and each change of state), so a coarser one is faster and may miss a peak
    between samples by up to about 1 - cos(pi f dt) of the motion at f.
    """
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    return peaks_of(load_case(model, case), P)


def _peaks_route(model, P, engine, threads, dt=None):
    """(lc, P -> [CasePeaks], P checked (B, n_par)): the route ``engine`` picks, checked once for
    any number of load cases."""
    from ...kernels.threads import resolve_threads

    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if dt is not None:                     # at most: each set's fastest contact may need a finer one
        dt = AtMost(check_number(dt, "dt", MIN_DT, 1.0, "s"))
    P = np.atleast_2d(model.check_params(P))
    spec = contacts_of(model.config)
    if engine != "python":
        from ...kernels.eventkernel import events_library

        if events_library() is not None:
            n_threads, memo = resolve_threads(threads), {}      # the memo serves every load case of this call
            return (lambda lc, P: _peaks_c(model, lc, P, spec, n_threads, memo, dt)), P
        if engine == "c":
            raise InputError("engine='c': the load cases' C integrator could not be built (no C compiler?)")
    return (lambda lc, P: _peaks_python(model, lc, P, spec, dt)), P


def _isolator_named(model, mount) -> str:
    """``mount`` as an isolator's name ("all" stays), from its name or ``iso<i>``; an InputError
    naming the choices for anything else."""
    names = tuple(model.config.isolator_names) or tuple(f"iso{i}" for i in range(1, model.topology.n_isolators + 1))
    aliases = {f"iso{i + 1}": n for i, n in enumerate(names)}
    if mount == "all" or mount in names:
        return mount
    if mount in aliases:
        return aliases[mount]
    raise InputError(f"mount must be \"all\", an isolator's name ({', '.join(names)}) or iso1..iso{len(names)}, "
                     f"got {mount!r}")


def snubber_forces(model, cases, P, mount="all", engine="auto", threads=None, dt=None) -> np.ndarray:
    """The largest snubber force (N) of ``mount`` (an isolator's name or ``iso<i>``, or "all"),
    any axis and side, over the load ``cases`` (as for :func:`excursions`), for each
    parameter set of ``P`` (B, P): (B,). ``engine``, ``threads``, ``dt``: as :func:`case_peaks`."""
    wanted = _isolator_named(model, mount)
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    lcs = [load_case(model, c) for c in cases]           # every case checked before any work
    out = np.zeros(P.shape[0])
    for lc in lcs:
        for b, peaks in enumerate(peaks_of(lc, P)):
            for label, force in peaks.snubbers.items():
                if wanted in ("all", label.rsplit(" ", 1)[0]):
                    out[b] = max(out[b], force)
    return out


def excursions(model, cases, P, mount="all", axis="any", engine="auto", threads=None, dt=None) -> np.ndarray:
    """The largest deflection (m) of ``mount`` (an isolator's name or ``iso<i>``, or "all") along
    ``axis`` ("x", "y": the largest size either way; "any": in any direction) over the load
    ``cases`` (names of the config's [load_cases] or load cases), for each parameter set of
    ``P`` (B, P): (B,). ``engine``, ``threads``, ``dt``: as :func:`case_peaks`."""
    wanted = _isolator_named(model, mount)
    if axis not in ("x", "y", "any"):
        raise InputError(f'axis must be "x", "y" or "any", got {axis!r}')
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    lcs = [load_case(model, c) for c in cases]           # every case checked before any work
    out = np.zeros(P.shape[0])
    for lc in lcs:
        for b, peaks in enumerate(peaks_of(lc, P)):
            for j, (index, name) in enumerate(peaks.isolators):
                if wanted not in ("all", name):
                    continue
                if axis == "any":
                    value = peaks.largest[j]
                else:
                    k = "xy".index(axis)
                    value = max(abs(peaks.least[j, k]), abs(peaks.largest_xy[j, k]))
                out[b] = max(out[b], value)
    return out
