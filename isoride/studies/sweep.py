"""Parameter sweeps: a grid of parameter sets through the batched PSD, rms per DOF.

Each varied parameter gets values ``LO:HI:N`` in SI units, as multiples of the config's value
with an ``x`` suffix (``iso1_ky=0.5x:2x:31``) or with their unit (``iso1_ky=100 N/mm:400 N/mm:7``);
the sets are the Cartesian product. Every
value and every set is checked against the parameter spec (sign, plausible range, ``0 < b < p``)
before anything is computed.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.spec import parameter_set_problems

__all__ = ["SweepResult", "sweep", "parse_vary", "parse_varied", "MAX_SETS"]

MAX_SETS = 1_000_000


def parse_vary(model, spec: str):
    """``NAME=LO:HI:N`` -> (name, values); ``x`` marks multiples of the config's value, and a
    value with a unit is converted to the parameter's SI unit."""
    if not isinstance(spec, str):
        raise InputError(f"--vary: expected NAME=LO:HI:N, got {spec!r}")
    try:
        name, rng = spec.split("=", 1)
        lo, hi, n = rng.split(":")
        n = int(n)
    except ValueError:
        raise InputError(f"--vary {spec!r}: expected NAME=LO:HI:N, e.g. iso1_ky=0.5x:2x:31") from None
    name = name.strip()
    if name not in model.parameter_names:
        raise InputError(f"--vary {spec!r}: unknown parameter {name!r}; this model has "
                         f"{', '.join(model.parameter_names)}")
    if not 1 <= n <= MAX_SETS:
        raise InputError(f"--vary {spec!r}: N must be from 1 to {MAX_SETS}")
    base = model.config.values[name]
    par = next(p for p in model.parameters if p.name == name)

    def value(text):
        from ..core.units import UnitSyntaxError, parse_quantity

        text = text.strip()
        if text.endswith("x") and base == 0:
            raise InputError(f"--vary {spec!r}: the config's value of {name} is 0, so every multiple of it is "
                             f"0: give {text!r} in SI or with its unit")
        try:
            return float(text[:-1]) * base if text.endswith("x") else float(text)
        except ValueError:
            pass
        try:                                   # a value with its unit, e.g. 100 N/mm
            return parse_quantity(text, par.unit)
        except (UnitSyntaxError, ValueError) as exc:
            raise InputError(f"--vary {spec!r}: cannot read {text!r} as a number (SI), a multiple of the "
                             f"config's value (2x) or a value in {par.unit}: {exc}") from None

    ends = np.array([value(lo), value(hi)])          # each end checked first: inf - inf is no value
    problems = parameter_set_problems([par], ends[:, None], relations=())
    if problems:
        raise InputError(f"--vary {spec!r}: {next(iter(problems.values()))}")
    with np.errstate(all="ignore"):
        values = np.linspace(ends[0], ends[1], n)
    problems = parameter_set_problems([par], values[:, None], relations=())
    if problems:
        raise InputError(f"--vary {spec!r}: {next(iter(problems.values()))}")
    return name, values


def parse_varied(model, specs) -> dict:
    """{name: values} for several ``NAME=LO:HI:N`` items; a name given twice is an error."""
    varied = {}
    for spec in specs:
        name, values = parse_vary(model, spec)
        if name in varied:
            raise InputError(f"--vary {spec!r}: {name} is varied twice; give each parameter once")
        varied[name] = values
    return varied


@dataclass(frozen=True)
class SweepResult:
    names: tuple             # varied parameters
    values: np.ndarray       # (B, len(names)), SI
    rms: np.ndarray          # (B, n_dof): m/s², rad/s²
    dofs: tuple
    speed: float
    road: str
    comfort: np.ndarray | None = None   # (B,): ISO 2631-1 total a_v at the seat, m/s²
    where: str | None = None            # where the chunks ran (Pool.where)
    units: tuple = ()                   # SI unit of each varied parameter
    dof_units: tuple = ()               # unit of each DOF (m, rad): the rms is in it per s²

    def _units(self):
        """(units of the varied parameters, units of the rms per DOF)."""
        from ..kernels.system import default_dof_units

        params = self.units or ("SI",) * len(self.names)
        dofs = self.dof_units or default_dof_units(self.dofs)
        return list(params), [f"{u}/s²" for u in dofs]

    def best(self, dof: str) -> int:
        """Index of the set with the lowest rms of ``dof`` (a name of :attr:`dofs`)."""
        if dof not in self.dofs:
            raise InputError(f"unknown DOF {dof!r}; this sweep has {', '.join(self.dofs)}")
        return int(np.argmin(self.rms[:, self.dofs.index(dof)]))

    def to_dict(self) -> dict:
        params, rms = self._units()
        return {"varied": list(self.names), "values": self.values, "dofs": list(self.dofs),
                "rms": self.rms, "speed": self.speed, "road": self.road, "comfort_av": self.comfort,
                "units": {"values": params, "rms": rms, "speed": "m/s", "comfort_av": "m/s²"}}

    def csv_rows(self):
        from ..core.units import column

        params, rms = self._units()
        extra = [] if self.comfort is None else [column("comfort_av", "m/s²")]
        rows = [[*v, *r, *([] if self.comfort is None else [self.comfort[k]])]
                for k, (v, r) in enumerate(zip(self.values, self.rms))]
        return [*map(column, self.names, params), *(column(f"rms_{d}", u) for d, u in zip(self.dofs, rms)),
                *extra], rows


def sweep(model, varied: dict, f_hz, speed, road="A", threads=None, route="auto",
          comfort=False, scheduler=None, workers=None, chunk=None, local="auto", progress=None) -> SweepResult:
    """RMS acceleration of every DOF for each combination of the ``varied`` values; with
    ``comfort``, the ISO 2631-1 total a_v at the config's seat as well, both integrated over
    the grid ``f_hz``.

    The sets are evaluated in chunks of ``chunk`` rows (default
    :data:`~isoride.studies.distributed.DEFAULT_CHUNK`) through a
    :class:`~isoride.studies.distributed.Pool`: an in-process local Dask cluster of ``workers``
    threads by default, the Dask cluster at ``scheduler`` (``tcp://HOST:PORT``, default
    ``$ISORIDE_SCHEDULER``), or this process (``local="process"``, and where Dask is not
    installed). Each set's numbers do not depend on the chunk it is in: every way gives the same
    result, in the grid's order, as one batch in this process. Results are placed as chunks
    finish, so only the (B, n) answer is held whole, and a large sweep never needs the memory
    of a single batched call. ``threads`` is each chunk's kernel thread count (None: each
    worker's ``$ISORIDE_THREADS`` or its cores). ``progress(k)``, where given, is called with
    the k sets of each chunk as it finishes (``isoride sweep`` draws a bar with it).
    """
    from .distributed import DEFAULT_CHUNK, Pool, resolve_scheduler

    resolve_scheduler(scheduler)            # a malformed address is refused before the grid is built
    names = tuple(varied)
    unknown = [n for n in names if n not in model.parameter_names]
    if unknown or not names:
        raise InputError(f"sweep: unknown parameters {', '.join(unknown)}" if unknown else "sweep: nothing varied")
    from ..analysis.mounts import unused_parameters

    idle = {n: why for n, why in unused_parameters(model).items() if n in names}
    if idle:
        name, why = next(iter(idle.items()))
        raise InputError(f"sweep: {name} moves nothing: {why}")
    count = int(np.prod([len(v) for v in varied.values()], dtype=float))
    if count > MAX_SETS:
        raise InputError(f"the sweep has {count} parameter sets; at most {MAX_SETS}")
    grid = np.array(list(itertools.product(*varied.values())), dtype=float).reshape(count, len(names))
    P = np.tile(model.parameter_vector(), (count, 1))
    for j, name in enumerate(names):
        P[:, model.parameter_names.index(name)] = grid[:, j]
    problems = parameter_set_problems(model.parameters, P)
    if problems:
        k, message = next(iter(problems.items()))
        at = ", ".join(f"{n} = {v:g}" for n, v in zip(names, grid[k]))
        more = f"; {len(problems) - 1} more sets are invalid" if len(problems) > 1 else ""
        raise InputError(f"sweep: set {k} ({at}): {message}{more}")
    from ..model import restraint_problem

    free = restraint_problem(model, P)                  # the whole grid, before any chunk runs
    if free is not None:
        k, message = free
        at = ", ".join(f"{n} = {v:g}" for n, v in zip(names, grid[k]))
        raise InputError(f"sweep: set {k} ({at}): {message}")
    from ..analysis.roads import road_spectrum
    from ..kernels.options import check_route
    from ..kernels.system import check_frequencies, check_speed
    from ..kernels.threads import resolve_threads

    # Checked here, once, so that bad input is refused before any cluster starts.
    f, v, label, route = check_frequencies(f_hz), check_speed(speed), road_spectrum(road).label, check_route(route)
    if threads is not None:
        resolve_threads(threads)
    if route == "c":                     # the compiled kernels' folder must be trusted: refused here, not in a task
        from ..core.cachedir import cache_dir

        cache_dir()
    with Pool(scheduler=scheduler, workers=workers, chunk=DEFAULT_CHUNK if chunk is None else chunk,
              local=local) as pool:
        rms, av = pool.sweep(model, P, f, v, road, comfort, route, threads, progress=progress)
        where = pool.where
    unit = {p.name: p.unit for p in model.parameters}
    return SweepResult(names, grid, rms, model.dofs, v, label, av if comfort else None, where,
                       tuple(unit[n] for n in names), model.dof_units)
