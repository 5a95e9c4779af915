"""Batches of designs evaluated on Dask: an in-process local cluster by default, or an
existing ``dask.distributed`` cluster named by ``--scheduler tcp://HOST:PORT`` or
``$ISORIDE_SCHEDULER``.

A batch (B, ...) is cut into fixed-size chunks; each chunk is one task. Tasks carry a small
picklable description of the work (the config and study documents, not a model): each
worker builds the model once, loading or compiling the C kernel into its own cache, and
keeps it. Results stream back as they complete (``as_completed``) and are placed by chunk
index, so at most the finished results are held, and the answer does not depend on the
number of workers or the order tasks finish in. Without Dask installed and no scheduler
asked for, the chunks run in this process, with the same results.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..core.errors import InputError, MissingDependency

__all__ = ["SCHEDULER_ENV", "ModelSpec", "StudySpec", "Pool", "resolve_scheduler", "study_spec", "model_spec"]

SCHEDULER_ENV = "ISORIDE_SCHEDULER"
DEFAULT_CHUNK = 256


@dataclass(frozen=True)
class ModelSpec:
    """A model as a worker rebuilds it: the config document and where it came from."""

    raw: dict
    source: str
    rigid: bool = False

    def token(self) -> str:
        import hashlib
        import json

        blob = json.dumps([self.raw, self.source, self.rigid], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class StudySpec:
    model: ModelSpec
    raw: dict
    source: str

    def token(self) -> str:
        import hashlib
        import json

        blob = json.dumps([self.model.token(), self.raw, self.source], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def model_spec(model) -> ModelSpec:
    cfg = model.config
    return ModelSpec(cfg.raw, cfg.source, rigid=not model.topology.isolated and bool(cfg.raw.get("isolators")))


def study_spec(study) -> StudySpec:
    return StudySpec(model_spec(study.model), study.raw, study.source)


_BUILT = {}


def _build_model(spec: ModelSpec):
    key = ("model", spec.token())
    if key not in _BUILT:
        from ..core.config import parse_config
        from ..model import Model, check_restrained

        model = Model(parse_config(spec.raw, spec.source))
        check_restrained(model)
        _BUILT[key] = model.rigid() if spec.rigid else model
    return _BUILT[key]


def _build_study(spec: StudySpec):
    key = ("study", spec.token())
    if key not in _BUILT:
        from .study import parse_study

        _BUILT[key] = parse_study(spec.raw, _build_model(spec.model), spec.source)
    return _BUILT[key]


def evaluate_chunk(spec: StudySpec, X):
    """Objectives and margins of the designs ``X`` of one chunk (runs on a worker)."""
    e = _build_study(spec).evaluate(X)
    return e.objectives, e.margins


def sweep_chunk(spec: ModelSpec, P, f_hz, speed, road, comfort, route):
    """rms (B, n) and, with ``comfort``, a_v (B,) of one chunk of parameter sets."""
    model = _build_model(spec)
    rms = model.psd(f_hz, speed, road, params=P, rms_only=True, route=route).rms
    av = None
    if comfort:
        from ..analysis.comfort import comfort_batch

        av = comfort_batch(model, P, speed, road, route=route)
    return rms, av


def resolve_scheduler(scheduler=None):
    """The scheduler address to use: ``scheduler``, else ``$ISORIDE_SCHEDULER``, else None (local)."""
    if scheduler is None:
        scheduler = os.environ.get(SCHEDULER_ENV, "").strip() or None
    if scheduler is not None and (not isinstance(scheduler, str) or "://" not in scheduler):
        raise InputError(f"a scheduler address looks like tcp://HOST:PORT, got {scheduler!r}")
    return scheduler


def _dask():
    try:
        from dask import distributed
    except ImportError:
        raise MissingDependency("a Dask cluster needs dask.distributed, which is not installed: "
                                "pip install 'isoride[distributed]'") from None
    return distributed


class Pool:
    """Where chunks of a batch run: a Dask client (local in-process cluster or a scheduler's),
    or this process. Use as a context manager.

    Parameters
    ----------
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running scheduler; default ``$ISORIDE_SCHEDULER``, else a
        local in-process cluster (or this process when Dask is not installed).
    workers : int, optional
        Threads of the local cluster (default 1); ignored with a scheduler.
    chunk : int
        Rows per task. Fixed, so the results do not depend on the worker count.
    local : {"auto", "dask", "process"}
        For no scheduler: "dask" insists on the in-process cluster, "process" skips it.
    """

    def __init__(self, scheduler=None, workers=None, chunk=DEFAULT_CHUNK, local="auto"):
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise InputError(f"chunk must be a positive integer, got {chunk!r}")
        self.address = resolve_scheduler(scheduler)
        self.workers = workers or 1
        self.chunk = chunk
        self.local = local
        self.client = None
        self._cluster = None

    def __enter__(self):
        if self.address is not None:
            distributed = _dask()
            try:
                self.client = distributed.Client(self.address, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
        elif self.local != "process":
            try:
                distributed = _dask()
            except MissingDependency:
                if self.local == "dask":
                    raise
                return self
            self._cluster = distributed.LocalCluster(processes=False, n_workers=1,
                                                     threads_per_worker=self.workers,
                                                     dashboard_address=None)
            self.client = distributed.Client(self._cluster)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
        self.client = self._cluster = None

    @property
    def where(self) -> str:
        if self.client is None:
            return "this process"
        if self._cluster is not None:
            return f"a local Dask cluster ({self.workers} thread{'s' if self.workers > 1 else ''})"
        return f"the Dask cluster at {self.address}"

    def map_rows(self, func, spec, rows, *args):
        """``func(spec, rows[chunk], *args)`` for every chunk, results in chunk order.

        ``func`` returns a tuple of arrays (or None) with the chunk's rows first; the results
        are concatenated per position.
        """
        rows = np.asarray(rows)
        starts = list(range(0, rows.shape[0], self.chunk))
        parts = [None] * len(starts)
        if self.client is None:
            for i, s in enumerate(starts):
                parts[i] = func(spec, rows[s:s + self.chunk], *args)
        else:
            distributed = _dask()
            # The spec travels with each task (it is small): a worker lost mid-run then costs a
            # retry of its chunks, not the loss of scattered data every task depends on.
            futures = {self.client.submit(func, spec, rows[s:s + self.chunk], *args, pure=False, retries=2): i
                       for i, s in enumerate(starts)}
            for fut in distributed.as_completed(futures):
                parts[futures[fut]] = fut.result()
                fut.release()
        return tuple(None if parts[0][k] is None else np.concatenate([p[k] for p in parts])
                     for k in range(len(parts[0])))

    def evaluate(self, study, X):
        """(objectives, margins) of the designs ``X`` (B, n_var) of ``study``."""
        return self.map_rows(evaluate_chunk, study_spec(study), X)
