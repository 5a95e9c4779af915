"""The C transfer route with frequency-dependent mounts (csrc/isoride_transfer.h,
``transfer_mounts_batch``) against the NumPy solve route: fractional, Maxwell, hydraulic and table
mounts on kaul2019, one set and a batch, one and two threads; frf and engine orders through it; the
corrections against plain Kelvin-Voigt kernels; the binding's checks; the header on its own."""
from __future__ import annotations

import re

import numpy as np
import pytest

import isoride
from conftest import GENERATED, ROOT, run, slow_beyond
from isoride.analysis import mounts
from isoride.analysis.transfer import frequency_response, point_array, signal_matrices
from isoride.analysis.mounts import read_mount_csv
from isoride.core.errors import InputError
from isoride.kernels.bindings import SOLVER_FUNCTIONS, c_transfer_batch, c_transfer_mounts_batch

KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
MOUNTS = {
    "fractional": 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }',
    "maxwell": 'mount = { model = "maxwell", branches = [["40 N/mm", "640 N*s/m"], ["60 N/mm", "190 N*s/m"], '
               '["80 N/mm", "64 N*s/m"]] }',
    "hydraulic": 'mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "20 cm^2", C1 = "1.6e-11 m^5/N", '
                 'C2 = "1.6e-10 m^5/N", I_i = "4e6 kg/m^4", R_i = "2e8 N*s/m^5" }',
}
F = np.concatenate([[0.0], np.geomspace(0.2, 300.0, 211)])     # static, the modes, the engine orders
# Both routes factor the same Z(w) (LDL^T with multipliers at most 10, or LU with partial pivoting,
# in C; LAPACK's LU in NumPy), each backward stable with small growth on these systems: their
# solutions differ by about n cond(Z) eps |x| <= n cond(Z) eps times the response's peak. On kaul2019
# cond(Z) stays below COND_MAX over F with every mount here (checked below): 8 * 5e5 * 2.2e-16 =
# 8.9e-10 < TOL = 1e-9, the criterion.
TOL = 1e-9
COND_MAX = 5e5


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mounts_c")
    out = {}
    for name, line in MOUNTS.items():
        path = folder / f"{name}.toml"
        path.write_text(KAUL.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{line}\n'))      # both isolators
        out[name] = isoride.load(path)
    return out


def _c_or_skip(model):
    if model.kernel.c_library() is None:
        pytest.skip("the C kernel did not build here")


def _perturbed(model, rng, B, spread=0.2):
    """B parameter sets around the config's: the kernel's positive parameters scaled by up to +-spread
    (the mounts' own, last in the vector, kept)."""
    P = np.tile(model.parameter_vector(), (B, 1))
    kernel = model.kernel_params(P)
    positive = kernel[0] > 0
    kernel[:, positive] *= 1 + spread * rng.uniform(-1, 1, (B, int(positive.sum())))
    return P


def _close(a, b, tol=TOL):
    """|a - b| within tol of each response's peak |b| over frequency (axis -3)."""
    scale = np.abs(b).max(axis=-3, keepdims=True)
    err = (np.abs(a - b) / np.where(scale > 0, scale, 1.0)).max()
    assert err <= tol, f"largest difference {err:.3g} of the peak"


def _cond_max(model, P, f):
    mats = signal_matrices(model, P)
    M, C, K = mats[:3]
    A, Dd, Delta = mounts.mount_terms(model, P, mats[5], f)
    w = 2 * np.pi * f[:, None, None]
    Z = K[:, None] - w**2 * M[:, None] + 1j * w * C[:, None]
    Z = Z + (np.swapaxes(A[:, None], -1, -2) * Delta[..., None, :]) @ A[:, None]
    return np.linalg.cond(Z).max()


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("name", list(MOUNTS))
def test_c_route_equals_the_numpy_solve(models, name, threads, rng):
    model = models[name]
    _c_or_skip(model)
    P = _perturbed(model, rng, 5)
    assert _cond_max(model, P, F) < COND_MAX                  # the premise of TOL
    Hc = model.transfer(F, params=P, route="c", threads=threads)
    Hs = model.transfer(F, params=P, route="solve")
    assert Hc.shape == Hs.shape == (5, F.size, len(model.outputs), len(model.inputs))
    _close(Hc, Hs)
    one = model.transfer(F, params=P[3], route="c", threads=threads)
    np.testing.assert_array_equal(one, Hc[3])                  # one set is the batch's row
    _close(one, model.transfer(F, params=P[3], route="solve"))
    other = model.transfer(F, params=P, route="c", threads=3 - threads)
    np.testing.assert_array_equal(other, Hc)                   # threads do not change a digit


def test_mounts_move_the_response(models):
    """The corrections are not small on this grid: each mount changes the frame force by far more
    than TOL, so the comparisons above test them."""
    base = isoride.load("kaul2019")
    _c_or_skip(base)
    H0 = base.transfer(F, inputs=["engine_fy"], outputs=["frame_fy"], route="c")
    for model in models.values():
        H = model.transfer(F, inputs=["engine_fy"], outputs=["frame_fy"], route="c")
        assert np.abs(H - H0).max() > 1e3 * TOL * np.abs(H0).max()


def test_auto_frf_and_engine_orders_take_the_c_route(models, rng):
    model = models["fractional"]
    _c_or_skip(model)
    P = _perturbed(model, rng, 3)
    np.testing.assert_array_equal(model.transfer(F, params=P), model.transfer(F, params=P, route="c"))
    f = F[1:]
    for kind in ("displacement", "acceleration"):
        T = np.asarray(model.frf(f, kind=kind, params=P))                         # "auto": C
        np.testing.assert_array_equal(T, np.asarray(model.frf(f, kind=kind, params=P, route="c")))
        _close(T, np.asarray(model.frf(f, kind=kind, params=P, route="solve")))
    T = np.asarray(model.frf(f, speed=17.0, params=P[0]))
    _close(T[:, None], np.asarray(model.frf(f, speed=17.0, params=P[0], route="solve"))[:, None])
    rpm = np.linspace(1300, 10500, 47)
    c, s = model.engine_response(rpm), model.engine_response(rpm, route="solve")
    np.testing.assert_array_equal(c.values, model.engine_response(rpm, route="c").values)
    scale = np.abs(s.values).max(axis=0, keepdims=True)
    assert (np.abs(c.values - s.values) / np.where(scale > 0, scale, 1)).max() <= TOL


# --- the kernel through its binding ---------------------------------------------------------------

def _terms(model, P, f):
    k = model.kernel_params(P)
    return k, mounts.mount_terms(model, P, model.kernel.module.outputs(k, point_array(model))[0], f)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_table_mount_in_the_c_kernel(models, threads, rng):
    """Every axis with the shipped table's K* (5-300 Hz): its Delta = K*_table - k - i w c through
    the C kernel against the NumPy solve of the same corrections."""
    model = models["fractional"]
    _c_or_skip(model)
    table = mounts.table(*read_mount_csv(ROOT / "models" / "mounts" / "rubber-mount.csv"))
    f = np.geomspace(5.0, 300.0, 157)
    P = _perturbed(model, rng, 4)
    k, (A, Dd, _) = _terms(model, P, f)
    names, w = model.parameter_names, 2 * np.pi * f
    Delta = np.stack([table.K(f)[None] - P[:, [names.index(f"iso{a.isolator}_k{a.axis}")]]
                      - 1j * w * P[:, [names.index(f"iso{a.isolator}_c{a.axis}")]]
                      for a in mounts.frequency_dependent_axes(model)], axis=-1)
    rows, cols = range(len(model.outputs)), range(len(model.inputs))
    got = c_transfer_mounts_batch(model.kernel, k, f, point_array(model), cols, rows, A, Dd, Delta, threads)
    want = frequency_response(signal_matrices(model, P), f, mounts=(A, Dd, Delta))
    _close(got, want)
    one = c_transfer_mounts_batch(model.kernel, k[1:2], f, point_array(model), cols, rows, A[1:2], Dd[1:2],
                                  Delta[1:2], threads)
    np.testing.assert_array_equal(one[0], got[1])


def test_a_correction_outside_the_structure_takes_the_dense_path(models, rng):
    """An axis coupling y_f and x_r, which no matrix couples (outside the structure the symmetric
    path's factor pattern comes from): factored by LU instead, against the NumPy solve."""
    model = models["fractional"]
    _c_or_skip(model)
    P = _perturbed(model, rng, 2)
    k, (A, Dd, Delta) = _terms(model, P, F)
    dofs = list(model.dofs)
    extra = np.zeros((2, 1, len(dofs)))
    extra[:, 0, dofs.index("y_f")], extra[:, 0, dofs.index("x_r")] = 1.0, -0.7
    A = np.concatenate([A, extra], axis=1)
    Dd = np.concatenate([Dd, rng.normal(size=Dd.shape[:-1] + (1,))], axis=-1)
    Delta = np.concatenate([Delta, np.broadcast_to(4e4 * (1 + 0.3j) * (1 + F / 50)[:, None], (2, F.size, 1))], axis=-1)
    mats = signal_matrices(model, P)
    w = 2 * np.pi * F[:, None, None]
    Z = mats[2][:, None] - w**2 * mats[0][:, None] + 1j * w * mats[1][:, None]
    Z = Z + (np.swapaxes(A[:, None], -1, -2) * Delta[..., None, :]) @ A[:, None]
    assert np.linalg.cond(Z).max() < COND_MAX                 # the premise of TOL
    rows, cols = range(len(model.outputs)), range(len(model.inputs))
    got = c_transfer_mounts_batch(model.kernel, k, F, point_array(model), cols, rows, A, Dd, Delta, 2)
    _close(got, frequency_response(mats, F, mounts=(A, Dd, Delta)))


def test_a_constant_correction_is_a_kelvin_voigt_axis_changed(models):
    """Delta = dk + i w dc on one axis is that axis with k + dk and c + dc: the corrections against
    the plain kernel (transfer_batch) at the changed parameters, an independent route. Both solve
    systems within rounding of each other (cond(Z) < COND_MAX): TOL."""
    model = models["fractional"]
    _c_or_skip(model)
    P = model.parameter_vector()[None]
    k, (A, Dd, _) = _terms(model, P, F)
    axes = mounts.frequency_dependent_axes(model)
    names, w = model.parameter_names, 2 * np.pi * F
    rows, cols = range(len(model.outputs)), range(len(model.inputs))
    for j, axis in enumerate(axes):
        jk, jc = names.index(f"iso{axis.isolator}_k{axis.axis}"), names.index(f"iso{axis.isolator}_c{axis.axis}")
        dk, dc = 0.3 * P[0, jk], 0.5 * P[0, jc]
        Delta = np.zeros((1, F.size, len(axes)), complex)
        Delta[0, :, j] = dk + 1j * w * dc
        got = c_transfer_mounts_batch(model.kernel, k, F, point_array(model), cols, rows, A, Dd, Delta, 1)
        changed = k.copy()
        changed[0, jk] += dk
        changed[0, jc] += dc
        _close(got, c_transfer_batch(model.kernel, changed, F, point_array(model), cols, rows, 1))


def test_no_axes_are_transfer_batch_and_zero_corrections_within_rounding(models):
    """r = 0 is transfer_batch's own code, digit for digit; axes with Delta = 0 only round
    differently (the compiler fuses other multiply-adds in that copy of the solver): within TOL."""
    model = models["hydraulic"]
    _c_or_skip(model)
    P = np.tile(model.parameter_vector(), (3, 1))
    k, (A, Dd, Delta) = _terms(model, P, F)
    pts, rows, cols = point_array(model), [3, 17, 30], [0, 3]
    plain = c_transfer_batch(model.kernel, k, F, pts, cols, rows, 2)
    none = c_transfer_mounts_batch(model.kernel, k, F, pts, cols, rows, A[:, :0], Dd[..., :0], Delta[..., :0], 2)
    np.testing.assert_array_equal(none, plain)
    _close(c_transfer_mounts_batch(model.kernel, k, F, pts, cols, rows, A, Dd, 0 * Delta, 2), plain)


def test_the_binding_checks_every_array(models):
    model = models["fractional"]
    _c_or_skip(model)
    P = model.parameter_vector()[None]
    k, (A, Dd, Delta) = _terms(model, P, F)
    pts, rows, cols = point_array(model), [0, 1], [2]
    call = lambda **kw: c_transfer_mounts_batch(model.kernel, *[kw.get(n, v) for n, v in (  # noqa: E731
        ("params", k), ("f_hz", F), ("points", pts), ("in_index", cols), ("out_index", rows), ("axes", A),
        ("dout", Dd), ("delta", Delta), ("threads", 1))])
    with pytest.raises(InputError, match=r"delta must have shape \(1, 212, 4, 2\)"):
        call(delta=Delta[:, :-1])
    with pytest.raises(InputError, match=r"axes must have shape \(1, 4, 8\)"):
        call(axes=A[..., :-1])
    with pytest.raises(InputError, match=r"dout must have shape"):
        call(dout=Dd[:, :-1])
    with pytest.raises(InputError, match="rejected its arguments"):         # more axes than the kernel takes
        r = 65
        call(axes=np.zeros((1, r, 8)), dout=np.zeros((1, Dd.shape[1], r)), delta=np.zeros((1, F.size, r), complex))


# --- the header ------------------------------------------------------------------------------------

def test_every_header_declares_the_binding_signature():
    from isoride.derive.codegen import c_prototype

    for header in sorted(GENERATED.glob("*.h")):
        name = header.stem
        for fname, (result, args) in SOLVER_FUNCTIONS.items():
            assert c_prototype(f"{name}_", (fname, result, args, "")) + ";" in header.read_text(), (header, fname)


PROGRAM = r"""
#include <math.h>
#include <stdio.h>
#include "paper_iso2.h"
#include "params.h"

enum { NF = 37, NOUT = 3, NIN = 2, NAX = 1, NZ = NF * NOUT * NIN * 2 };

int main(void)
{
    const int in[NIN] = {0, 3}, outs[NOUT] = {5, 17, 31};
    double f[NF], a[NAX * PAPER_ISO2_NDOF] = {0}, d[PAPER_ISO2_NOUTPUT * NAX] = {0}, delta[NF * NAX * 2] = {0};
    static double plain[NZ], none[NZ], zero[NZ];
    double diff = 0.0, peak = 0.0;
    int k, bad = 0;
    for (k = 0; k < NF; ++k)
        f[k] = 0.5 * k;
    a[6] = 1.0;                                      /* y_p, with Delta = 0 */
    d[17] = 1.0;
    if (paper_iso2_transfer_batch(1, PARAMS, NF, f, 0, NULL, NIN, in, NOUT, outs, plain, 1) != 0 ||
        paper_iso2_transfer_mounts_batch(1, PARAMS, NF, f, 0, NULL, NIN, in, NOUT, outs, 0, NULL, NULL, NULL,
            none, 1) != 0 ||
        paper_iso2_transfer_mounts_batch(1, PARAMS, NF, f, 0, NULL, NIN, in, NOUT, outs, NAX, a, d, delta,
            zero, 1) != 0)
        return 3;
    for (k = 0; k < NZ; ++k) {
        bad += plain[k] != none[k];
        diff = fmax(diff, fabs(zero[k] - plain[k]));
        peak = fmax(peak, fabs(plain[k]));
    }
    printf("naxis 0 differs %d; Delta 0 by %.3g of the largest; naxis 65: %d\n", bad, diff / peak,
        paper_iso2_transfer_mounts_batch(1, PARAMS, NF, f, 0, NULL, NIN, in, NOUT, outs, 65, a, d, delta, zero, 1));
    return 0;
}
"""


BUILDS = {"strict": ["-O2"], "sanitizers": ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]}


@pytest.mark.parametrize("build", slow_beyond(list(BUILDS), {"strict"}))
def test_the_generated_c_takes_mounts_on_its_own(cc, tmp_path, build):
    """The kernel source and header alone, strict C99 (and under AddressSanitizer and
    UndefinedBehaviorSanitizer): transfer_mounts_batch without axes is transfer_batch, with a zero
    Delta within rounding (TOL of the largest value: as above), and more than 64 axes are refused."""
    model = isoride.load("kaul2019")
    p = model.kernel_params(model.parameter_vector())
    values = ", ".join(repr(float(x)) for x in p)
    (tmp_path / "params.h").write_text(f"static const double PARAMS[] = {{{values}}};\n")
    (tmp_path / "main.c").write_text(PROGRAM)
    exe = tmp_path / "main"
    r = run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", *BUILDS[build], "-I", str(ROOT / "csrc"),
             "-I", str(GENERATED), "-I", str(tmp_path), "-o", str(exe), str(tmp_path / "main.c"),
             str(GENERATED / "paper_iso2.c"), "-lm"])
    assert r.returncode == 0, r.stderr
    r = run([str(exe)])
    assert r.returncode == 0, r.stderr
    m = re.fullmatch(r"naxis 0 differs 0; Delta 0 by (\S+) of the largest; naxis 65: -1\s*", r.stdout)
    assert m and float(m.group(1)) <= TOL, r.stdout
