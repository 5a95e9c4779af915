"""Exact sensitivities of the signal matrices (``model.signal_jacobians``: dB/dp of ``loads``,
dCq/dp ... dDud/dp of ``outputs``) against central differences of the generated matrices for
every committed topology; the exact gradients of the engine-order force, the rms of a named
output and the isolators' sag against central differences of their batched values."""
import dataclasses

import numpy as np
import pytest

import isoride
from isoride.core.errors import InputError
from isoride.core.topology import Topology
from isoride.studies.objectives import read_quantity
from isoride.studies.optimize import polish
from isoride.studies.study import parse_study
from conftest import random_values

TOPOLOGIES = ("paper_iso2", "paper_iso3", "paper_iso4", "paper_rigid", "rigidbody_iso2", "rigidbody_rigid")
POINTS = np.array([[0.35, 0.42], [-0.6, 0.1], [0.0, -0.25]])      # sprung-body points, m


def _model(top, seed=7):
    """kaul2019's config (its seat and [engine]) on another topology, with random values."""
    cfg = isoride.load("kaul2019").config
    t = Topology.from_name(top)
    values = {n: cfg.values.get(n, 0.0) for n in t.parameter_names}
    values.update(random_values(t, np.random.default_rng(seed)))
    return isoride.Model(dataclasses.replace(cfg, topology=t, values=values))


def _signal(model, p, points):
    mod = model.kernel.module
    return (mod.loads(p), *mod.outputs(p, points))


def _central(f, p):
    h = 1e-6 * np.maximum(np.abs(p), 1e-2)
    cols = []
    for k in range(p.size):
        up, dn = p.copy(), p.copy()
        up[k] += h[k]
        dn[k] -= h[k]
        cols.append([(a - b) / (2 * h[k]) for a, b in zip(f(up), f(dn))])
    return [np.stack([c[m] for c in cols]) for m in range(len(cols[0]))]


@pytest.mark.parametrize("top", TOPOLOGIES)
def test_against_finite_differences_of_the_generated_signal_matrices(top):
    model = _model(top)
    p = model.parameter_vector()
    S = model.signal_jacobians(p, POINTS)
    n, P = len(model.dofs), p.size
    rows = len(model.kernel.module.OUTPUTS) + 2 * len(POINTS)
    assert S._fields == ("B", "Cq", "Cv", "Ca", "Du", "Dud")
    assert S.B.shape == (P, n, 3) and S.Cq.shape == (P, rows, n) and S.Dud.shape == (P, rows, 5)
    fd = _central(lambda q: _signal(model, q, POINTS), p)
    for name, a, b, m in zip(S._fields, S, fd, _signal(model, p, POINTS)):
        # relative to |matrix| / |parameter|: what a unit relative change of p does
        scale = np.abs(m).max() / np.maximum(np.abs(p), 1e-2)[:, None, None]
        assert np.all(np.abs(a - b) <= 1e-6 * scale + 1e-9), name
    # the derivatives are not all trivially zero
    assert np.abs(S.Cq).max() > 0 and np.abs(S.Cv).max() > 0 and np.abs(S.Du).max() > 0
    if not model.topology.isolated:          # bolted: the loads act through the CoM offset
        assert (np.abs(S.B).max() > 0) == model.topology.has_cg_offset


def test_rows_follow_the_models_outputs_and_batches():
    model = isoride.load("kaul2019")
    rng = np.random.default_rng(3)
    P = np.array([model.parameter_vector() * (1 + 0.05 * rng.uniform(-1, 1, model.parameter_vector().size))
                  for _ in range(3)])
    S = model.signal_jacobians(P)                 # default points: the config's (seat, handlebar, footpegs)
    assert S.Cq.shape == (3, P.shape[1], len(model.outputs), len(model.dofs))
    for b in range(3):
        single = model.signal_jacobians(P[b], list(model.points.values()))
        for a, s in zip(S, single):
            np.testing.assert_array_equal(a[b], s)
    none = model.signal_jacobians(P[0], [])
    assert none.Cq.shape[1] == len(model.kernel.module.OUTPUTS)
    for bad in (np.ones((2, 3)), [[0.1, np.nan]], "seat"):
        with pytest.raises(InputError):
            model.signal_jacobians(P[0], bad)
    with pytest.raises(InputError):
        model.signal_jacobians(np.ones(3))


# --- objective gradients ------------------------------------------------------------------

def _designs(model, n, seed):
    """The config's parameters and ``n - 1`` designs near it (within the spec's ranges)."""
    rng = np.random.default_rng(seed)
    p0 = model.parameter_vector()
    out = [p0]
    for _ in range(n - 1):
        p = p0.copy()
        for k, par in enumerate(model.parameters):
            lo, hi = par.bounds
            p[k] = p0[k] * (1 + 0.08 * rng.uniform(-1, 1)) if par.log else p0[k] + 0.02 * (hi - lo) * rng.uniform(-1, 1)
        out.append(model.check_params(p))
    return out


def _steps(model, p):
    """Central-difference steps by each parameter's scale: relative for positive kinds, a
    fraction of the design range otherwise."""
    return np.array([1e-5 * abs(v) if par.log else 1e-5 * (par.bounds[1] - par.bounds[0])
                     for v, par in zip(p, model.parameters)])


def _check_gradient(model, quantity, p, rtol=1e-5):
    idx = list(range(p.size))
    value, grad = quantity.gradient(model, p, idx)
    assert value == pytest.approx(quantity.values(model, p[None])[0], rel=1e-10)
    h = _steps(model, p)
    X = np.concatenate([p + np.diag(h), p - np.diag(h)])
    v = quantity.values(model, X)
    fd = (v[:p.size] - v[p.size:]) / (2 * h)
    # compared as elasticities (the change per unit relative change, or per design range)
    scale = np.array([abs(x) if par.log else par.bounds[1] - par.bounds[0] for x, par in zip(p, model.parameters)])
    e, e_fd = grad * scale, fd * scale
    np.testing.assert_allclose(e, e_fd, rtol=rtol, atol=1e-6 * abs(value))   # atol: the rounding of stiff K
    assert np.abs(e).max() > 1e-3 * abs(value)
    return grad


SRC = "signal-gradients.toml"
ENGINE = [
    {"quantity": "frame_force", "rpm": [1300, 9000], "points": 40},
    {"quantity": "frame_force", "rpm": [1300, 9000], "points": 30, "statistic": "rms"},
    {"quantity": "frame_force", "rpm": [2000, 8000], "points": 30, "order": 2, "mount": "iso2"},
    {"quantity": "frame_force", "rpm": [1300, 9000], "points": 30, "order": 1, "mount": "iso1", "statistic": "rms"},
]
OUTPUTS = [
    {"quantity": "rms_output", "output": "tyre_rear", "speed": "20 m/s", "road": "B", "points": 120},
    {"quantity": "rms_output", "output": "susp_front", "speed": "15 m/s", "road": "C", "points": 120},
    {"quantity": "rms_output", "output": "seat_ay", "speed": "25 m/s", "road": "A", "points": 120},
    {"quantity": "rms_output", "output": "iso1_fy", "speed": "20 m/s", "road": "B", "points": 120},
]
SAG = [{"quantity": "sag", "axis": "y"}, {"quantity": "sag", "axis": "x"}, {"quantity": "sag", "axis": "both"}]


def _quantity(model, table):
    return read_quantity(SRC, "objectives[0]", table, model)


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


@pytest.mark.parametrize("table", ENGINE + OUTPUTS + SAG,
                         ids=lambda t: "-".join(str(t[k]) for k in ("quantity", "output", "mount", "order", "statistic", "axis")
                                                if k in t))
def test_objective_gradient_against_central_differences(kaul, table):
    q = _quantity(kaul, table)
    assert q.smooth
    for p in _designs(kaul, 3, seed=11):
        _check_gradient(kaul, q, p)


@pytest.mark.parametrize("config, tables", [
    ("kaul2019-rigid", [ENGINE[0], ENGINE[1], OUTPUTS[0], OUTPUTS[2]]),
    ("kaul2019-rigid-body", [ENGINE[0], ENGINE[2], OUTPUTS[3], SAG[2]]),
])
def test_gradients_on_other_topologies(config, tables):
    """A bolted powertrain (the frame force includes its inertia) and rigid-body kinematics
    (the powertrain CoM offset d_x, d_y enters B and the outputs)."""
    model = isoride.load(config)
    base = isoride.load("kaul2019").config
    if "engine" not in model.config.raw:            # the engine quantities read the config's [engine]
        model = isoride.Model(dataclasses.replace(model.config, raw={**model.config.raw, "engine": base.raw["engine"]}))
    p = _designs(model, 2, seed=5)[1]
    if model.topology.has_cg_offset:
        names = model.parameter_names
        p[names.index("d_x")], p[names.index("d_y")] = 0.04, -0.03
    for table in tables:
        grad = _check_gradient(model, _quantity(model, table), p)
        if model.topology.has_cg_offset:
            assert grad[model.parameter_names.index("d_x")] != 0


def test_a_study_of_these_quantities_is_polished_with_exact_gradients(kaul):
    study = parse_study({
        "variables": {"iso1_ky": ["0.5x", "2x"], "iso2_ky": ["0.5x", "2x"], "iso1_x": ["250 mm", "400 mm"]},
        "objectives": [{"quantity": "frame_force", "rpm": [1300, 9000], "points": 30, "order": 2}],
        "constraints": [{"quantity": "sag", "axis": "y", "max": "2.5 mm"},
                        {"quantity": "rms_output", "output": "tyre_rear", "speed": "20 m/s", "road": "B",
                         "points": 100, "max": "2000 N"}]}, kaul, SRC)
    assert study.smooth
    x0 = study.start()
    f, df, g, dg = study.gradients(x0)
    e = study.evaluate(x0[None])
    np.testing.assert_allclose(f, e.objectives[0], rtol=1e-10)
    np.testing.assert_allclose(g, e.margins[0], rtol=1e-10)
    x, record = polish(study, x0, maxiter=8)
    assert record["exact_gradients"] and record["gradient_calls"] > 0
    assert record["end"] <= record["start"]
