"""The C route's mount corrections in factored form (isoride.analysis.mounts.mount_factors into
csrc/isoride_transfer.h's ``transfer_mounts_factored_batch``, which forms each set's Delta in its own
thread): the factors against each set's own closed-form K*, and the route against the per-set Delta
route (``transfer_mounts_batch`` with mount_terms' Delta) and against ``route="solve"``, for every
mount model, with sets whose mounts' own parameters differ (several groups per axis, a different
number on each isolator) and sets that share them; the binding's checks."""
from __future__ import annotations

import numpy as np
import pytest

import isoride
from conftest import ROOT
from isoride.analysis import mounts, transfer
from isoride.analysis.transfer import point_array
from isoride.core.errors import InputError
from isoride.kernels.bindings import c_transfer_mounts_batch, c_transfer_mounts_factored_batch, call
from test_mounts_c import COND_MAX, F, TOL, _close, _cond_max, _perturbed
from test_mounts_c import MOUNTS as C_MOUNTS

KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
TABLE = ROOT / "models" / "mounts" / "rubber-mount.csv"
FRACTIONAL, MAXWELL, HYDRAULIC = (C_MOUNTS[k] for k in ("fractional", "maxwell", "hydraulic"))
MOUNTS = {                                  # name -> (front isolator's line, rear isolator's line)
    "fractional": (FRACTIONAL, FRACTIONAL),
    "maxwell": (MAXWELL, MAXWELL),
    "hydraulic": (HYDRAULIC, HYDRAULIC),
    "table": (f'mount = {{ model = "table", file = "{TABLE}" }}',) * 2,
    "mixed": (FRACTIONAL, 'mount_y = { model = "maxwell", branches = [["50 N/mm", "300 N*s/m"]] }'),
}
F_TABLE = np.geomspace(5.0, 300.0, 157)                          # the table's band
# Sets 0..5: the front isolator's mount parameters in three groups, the rear's in two, each group
# shared by two or more sets, not in order.
FRONT, REAR = (0, 1, 0, 2, 1, 2), (0, 0, 1, 1, 0, 1)
# TOL and COND_MAX as in tests/test_mounts_c.py: both routes factor the same Z(w), each backward
# stable with small growth, so their solutions differ by about n cond(Z) eps times the response's
# peak; the factored and the per-set Delta differ by a few rounding errors of K* (a relative
# perturbation of Z of a few eps), which adds as much again. With cond(Z) below COND_MAX over the
# grid (checked): 8 * 5e5 * 2.2e-16 = 8.9e-10 < TOL = 1e-9, the criterion.


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mounts_factored")
    out = {}
    for name, (front, rear) in MOUNTS.items():
        text = KAUL.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{front}\n', 1)
        head, tail = text.split("[[isolators]]\nname = \"rear\"", 1)
        rear_table = tail.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{rear}\n', 1)
        text = head + "[[isolators]]\nname = \"rear\"" + rear_table
        path = folder / f"{name}.toml"
        path.write_text(text)
        out[name] = isoride.load(path)
    return out


def _grid(name):
    return F_TABLE if name == "table" else F


def _c_or_skip(model):
    if model.kernel.c_library() is None:
        pytest.skip("the C kernel did not build here")


def _own(model):
    """{isolator: the indices of its mounts' own parameters in the parameter vector}."""
    out = {}
    for axis in mounts.frequency_dependent_axes(model):
        names = axis.parameter_names()
        flat = [n for key, v in names.items() for n in ([x for pair in v for x in pair] if key == "branches" else [v])]
        out.setdefault(axis.isolator, set()).update(model.parameter_names.index(n) for n in flat)
    return {i: sorted(v) for i, v in out.items()}


def _grouped_sets(model, rng, spread=0.2):
    """Six sets: the kernel's positive parameters scaled by up to +-spread per set; each isolator's
    mounts' own parameters scaled by 1 + 0.15 g for its group g (FRONT, REAR)."""
    P = _perturbed(model, rng, len(FRONT), spread)
    for isolator, idx in _own(model).items():
        g = np.array(FRONT if isolator == 1 else REAR)
        P[:, idx] *= (1 + 0.15 * g)[:, None]
    return P


def _terms(model, P, f):
    k = model.kernel_params(P)
    return k, model.kernel.module.outputs(k, point_array(model))[0]


def _delta(f, G, group, coef):
    """Delta (B, N, r) of the factors, in NumPy."""
    w = 2 * np.pi * f
    r = np.arange(group.shape[1])
    return (coef[:, None, :, 0] * G[group, :, r].transpose(0, 2, 1) + coef[:, None, :, 1]
            - 1j * w[:, None] * coef[:, None, :, 2])


@pytest.mark.parametrize("name", list(MOUNTS))
def test_the_factors_give_each_sets_own_dynamic_stiffness(models, name, rng):
    """s G + t - i w c against each set's own mount built from its own values (K* of the closed form
    at its k, less k + i w c). Each side is a few operations on numbers no larger than
    M = |k| + |K*| + |K*(k_ref)| + k_ref + w c, each rounded to eps: 1e-14 M (45 eps) bounds them."""
    model = models[name]
    f = _grid(name)
    P = _grouped_sets(model, rng)
    _, Cq = _terms(model, P, f)
    A, Dd, G, group, coef = mounts.mount_factors(model, P, Cq, f)
    got = _delta(f, G, group, coef)
    w, names = 2 * np.pi * f, model.parameter_names
    axes = mounts.frequency_dependent_axes(model)
    assert got.shape == (len(P), f.size, len(axes))
    for j, axis in enumerate(axes):
        jk, jc = names.index(f"iso{axis.isolator}_k{axis.axis}"), names.index(f"iso{axis.isolator}_c{axis.axis}")
        ref_k = float(axis.values["k"])
        pattern = FRONT if axis.isolator == 1 else REAR
        if axis.model != "table":          # one G per group of own parameters, shared by the group's sets
            pairs = set(zip(pattern, group[:, j]))
            assert len(pairs) == len(set(pattern)) == len(set(group[:, j])) == G[:, 1:, j].any(axis=1).sum()
        for b in range(len(P)):
            own = axis.at(dict(zip(names, P[b])).__getitem__)
            K = mounts.axis_model(own, P[b, jk]).K(f)
            want = K - P[b, jk] - 1j * w * P[b, jc]
            M = abs(P[b, jk]) + np.abs(K) + np.abs(mounts.axis_model(own, ref_k).K(f)) + ref_k + w * P[b, jc]
            assert np.all(np.abs(got[b, :, j] - want) <= 1e-14 * M), (axis.key, b)
    want_A, want_Dd, _ = mounts.mount_terms(model, P, Cq, f)
    np.testing.assert_array_equal(A, want_A)                 # the same rows and columns as mount_terms'
    np.testing.assert_array_equal(Dd, want_Dd)


@pytest.mark.parametrize("name", list(MOUNTS))
def test_the_factored_route_equals_the_delta_route_and_the_numpy_solve(models, name, rng):
    """On two threads: model.transfer's C route (factored) against transfer_mounts_batch with each
    set's Delta from mount_terms (the route before the factored form) and against route="solve"."""
    model = models[name]
    _c_or_skip(model)
    f = _grid(name)
    P = _grouped_sets(model, rng)
    assert _cond_max(model, P, f) < COND_MAX                   # the premise of TOL
    Hc = model.transfer(f, params=P, route="c", threads=2)
    k, Cq = _terms(model, P, f)
    A, Dd, Delta = mounts.mount_terms(model, P, Cq, f)
    rows, cols = range(len(model.outputs)), range(len(model.inputs))
    Hd = c_transfer_mounts_batch(model.kernel, k, f, point_array(model), cols, rows, A, Dd, Delta, 2)
    Hs = model.transfer(f, params=P, route="solve")
    _close(Hc, Hd)
    _close(Hc, Hs)
    np.testing.assert_array_equal(model.transfer(f, params=P, route="c", threads=1), Hc)   # threads change no digit
    one = model.transfer(f, params=P[3], route="c", threads=2)
    np.testing.assert_array_equal(one, Hc[3])                  # one set is the batch's row
    # the mounts move the response by far more than TOL, so the comparisons above test them
    base = model.transfer(f, params=P, route="c", threads=2, inputs=["engine_fy"], outputs=["frame_fy"])
    H0 = isoride.load("kaul2019").transfer(f, params=k, route="c", inputs=["engine_fy"], outputs=["frame_fy"])
    assert np.abs(base - H0).max() > 1e3 * TOL * np.abs(H0).max()


def test_chunks_split_the_groups_without_changing_a_digit(models, rng, monkeypatch):
    """Sets in chunks of two (each chunk's groups its own) give the batch's numbers exactly."""
    model = models["mixed"]
    _c_or_skip(model)
    P = _grouped_sets(model, rng)
    whole = model.transfer(F, params=P, route="c", threads=2)
    monkeypatch.setattr(transfer, "MOUNT_CHUNK", 2)
    np.testing.assert_array_equal(model.transfer(F, params=P, route="c", threads=2), whole)


def test_the_factored_binding_checks_its_arrays(models, rng):
    model = models["mixed"]
    _c_or_skip(model)
    P = _grouped_sets(model, rng)[:2]
    k, Cq = _terms(model, P, F)
    A, Dd, G, group, coef = mounts.mount_factors(model, P, Cq, F)
    pts, rows, cols = point_array(model), [0, 1], [2]
    args = dict(params=k, f_hz=F, points=pts, in_index=cols, out_index=rows, axes=A, dout=Dd, stiffness=G,
                group=group, coef=coef, threads=1)
    run = lambda **kw: c_transfer_mounts_factored_batch(model.kernel, **{**args, **kw})  # noqa: E731
    want = c_transfer_mounts_batch(model.kernel, k, F, pts, cols, rows, A, Dd, _delta(F, G, group, coef), 1)
    _close(run(), want)
    with pytest.raises(InputError, match="group must be integers 0 to"):
        run(group=group + G.shape[0])
    with pytest.raises(InputError, match="group must be integers"):
        run(group=group.astype(float))
    with pytest.raises(InputError, match=r"coef must have shape \(2, 3, 3\)"):
        run(coef=coef[..., :2])
    with pytest.raises(InputError, match=r"stiffness must have shape"):
        run(stiffness=G[:, :-1])
    bad = np.ascontiguousarray(group, dtype=np.intc)
    bad[1, 0] = G.shape[0]                                     # past the groups: refused by the C kernel itself
    out = np.empty((2, F.size, len(rows), len(cols), 2))
    with pytest.raises(InputError, match="rejected its arguments"):
        call(model.kernel, "transfer_mounts_factored_batch", count=2, params=np.ascontiguousarray(k), nfreq=F.size,
             f_hz=F, npoints=pts.shape[0], points=pts, nin=1, in_index=np.array(cols, np.intc), nout=2,
             out_index=np.array(rows, np.intc), naxis=A.shape[1], axes=A, dout=Dd, ngroup=G.shape[0],
             stiffness=G.view(np.float64).reshape(G.shape + (2,)), group=bad, coef=coef, out=out, nthreads=1)
