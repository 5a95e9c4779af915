"""Named inputs and outputs: the derived load matrix and output maps against a hand assembly,
Newton's second law on the powertrain, closed forms (free rigid body, one-DOF mount), C = NumPy."""
import ctypes
import dataclasses

import numpy as np
import pytest

import strategies as S
from conftest import random_values
from reference_assembly import assemble, assemble_outputs
from isoride import generated
from isoride.core.config import load_config
from isoride.core.errors import InputError
from isoride.core.topology import Topology
from isoride.kernels.loader import get_kernel
from isoride.model import load

ISOLATED = [n for n in generated.TOPOLOGIES if "_iso" in n]
RIGID = [n for n in generated.TOPOLOGIES if n.endswith("_rigid")]
MODELS = {load_config(cfg).topology.name: cfg
          for cfg in ("kaul2019", "three-isolator", "four-isolator", "kaul2019-rider", "kaul2019-rigid-body")}


def _vector(top, v):
    return np.array([v[n] for n in top.parameter_names])


def _model_for(name):
    """A shipped model of topology ``name`` (or the rigid twin of one)."""
    for topo, cfg in MODELS.items():
        m = load(cfg)
        if topo == name:
            return m
        if m.rigid().topology.name == name:
            return m.rigid()
    pytest.skip(f"no shipped model has topology {name}")


def _ideal_transfer(model, f, inputs, outputs, p):
    """``model.transfer`` for an idealised limit (cut connectors, a 1e12 kg frame) that the
    parameter spec refuses as a design: the same generated matrices, without the checks."""
    from isoride.analysis.transfer import frequency_response, input_signals, output_signals, select
    from isoride.core.points import sprung_points

    mod = model.kernel.module
    M, C, K, Kh, Ch = mod.matrices(p)
    B = mod.loads(p)
    points = np.array(list(sprung_points(model.config).values()), dtype=float).reshape(-1, 2)
    mats = (M, C, K, np.concatenate([Kh, B], -1), np.concatenate([Ch, np.zeros_like(B)], -1),
            *mod.outputs(p, points))
    rows = select(outputs, [s.name for s in output_signals(model)], "output")
    cols = select(inputs, [s.name for s in input_signals(model)], "input")
    return frequency_response(mats, f, rows, cols)


@pytest.mark.parametrize("name", S.STANDARD)
def test_loads_and_outputs_equal_the_hand_assembly(name, rng):
    top = Topology.from_name(name)
    mod = get_kernel(name).module
    for _ in range(3):
        v = random_values(top, rng)
        p = _vector(top, v)
        B_ref, rows = assemble_outputs(top, v)
        np.testing.assert_allclose(mod.loads(p), B_ref, rtol=1e-12, atol=1e-12)
        out = mod.outputs(p)
        assert set(rows) == set(mod.OUTPUT_NAMES)
        for i, o in enumerate(mod.OUTPUT_NAMES):
            for key, mat in zip(("Cq", "Cv", "Ca", "Du", "Dud"), out):
                ref = rows[o][key]
                scale = max(1.0, np.abs(ref).max())
                np.testing.assert_allclose(mat[i], ref, rtol=1e-11, atol=1e-11 * scale, err_msg=f"{o} {key}")


@pytest.mark.parametrize("name", generated.TOPOLOGIES)
def test_batched_outputs_equal_one_at_a_time(name, rng):
    top = S.committed(name)
    mod = get_kernel(name).module
    P = np.array([_vector(top, random_values(top, rng)) for _ in range(3)])
    pts = [(0.1, 0.3), (-0.2, 0.5)]
    batched = mod.outputs(P, pts)
    for b in range(3):
        for A, a in zip(batched, mod.outputs(P[b], pts)):
            np.testing.assert_array_equal(A[b], a)
    assert mod.loads(P).shape == (3, len(top.dofs), 3)


def _solve(model, p, f, U):
    """States by an own solve: (K - w^2 M + i w C) X = (Khat + i w Chat) U_road + B U_engine."""
    M, C, K, Kh, Ch = model.kernel.module.matrices(p)
    B = model.kernel.module.loads(p)
    w = 2 * np.pi * f
    X = np.linalg.solve(K - w**2 * M + 1j * w * C, (Kh + 1j * w * Ch) @ U[:2] + B @ U[2:])
    return X, 1j * w * X, -w**2 * X


@pytest.mark.parametrize("name", ISOLATED)
def test_newton_on_the_powertrain_at_every_frequency(name, rng):
    """Engine load - powertrain inertia + isolator and swing-arm forces on it = 0 (force and moment)."""
    model = _model_for(name)
    top = model.topology
    names = [s.name for s in model.outputs]
    f = np.concatenate([[0.0], np.geomspace(0.3, 300, 40)])
    for _ in range(3):
        v = random_values(top, rng)
        p = _vector(top, v)
        U = rng.normal(size=5) + 1j * rng.normal(size=5)
        U[:2] *= 0.01                       # road in m, engine in N and N*m
        H = model.transfer(f, params=p)     # (N, n_out, 5)
        Y = H @ U
        get = lambda o: Y[:, names.index(o)]  # noqa: E731
        a = [get(f"{d}_acc") for d in ("x_p", "y_p", "gamma")]
        T = get("swingarm_force")
        fsa = (-T * np.cos(v["alpha_sa"]), -T * np.sin(v["alpha_sa"]))
        Fx = U[2] - v["m_p"] * a[0] + fsa[0]
        Fy = U[3] - v["m_p"] * a[1] + fsa[1]
        Mz = U[4] - v["I_p"] * a[2] + v["sa_x"] * fsa[1] - v["sa_y"] * fsa[0]
        scale = np.abs(U[2:]).max() + np.abs(T) + v["m_p"] * np.abs(a[1])
        for i in range(1, top.n_isolators + 1):
            fx, fy = -get(f"iso{i}_fx"), -get(f"iso{i}_fy")     # on the powertrain
            Fx, Fy = Fx + fx, Fy + fy
            Mz = Mz + v[f"iso{i}_x"] * fy - v[f"iso{i}_y"] * fx
            scale = scale + np.abs(fx) + np.abs(fy)
        for r in (Fx, Fy, Mz):
            assert np.all(np.abs(r) <= 1e-9 * scale), np.max(np.abs(r) / scale)
        # and the outputs agree with states from an independent solve
        for k in (0, 7, 30):
            X, V, A = _solve(model, p, f[k], U)
            n = len(top.dofs)
            np.testing.assert_allclose(Y[k, :n], X, rtol=1e-9, atol=1e-12 * np.abs(X).max())
            np.testing.assert_allclose(Y[k, 2 * n:3 * n], A, rtol=1e-9, atol=1e-12 * np.abs(A).max())


@pytest.mark.parametrize("name", RIGID)
def test_rigid_mount_frame_gets_the_shaking_force_less_the_powertrain_inertia(name, rng):
    """A free rigid body (suspensions and swing arm cut): closed-form accelerations, then
    frame force = F - m_p a_P and moment = M - I_p theta'' + d x (F - m_p a_P)."""
    model = _model_for(name)
    top = model.topology
    v = random_values(top, rng)
    for k in ("k_f", "c_f", "k_r", "c_r", "k_sa", "c_sa"):
        v[k] = 0.0
    d = (v["d_x"], v["d_y"]) if top.has_cg_offset else (0.0, 0.0)
    m, mp, Ip = v["m"], v["m_p"], v["I_p"]
    Mrb = np.array([[m + mp, mp * d[0]], [mp * d[0], v["I"] + Ip + mp * (d[0] ** 2 + d[1] ** 2)]])
    f = np.array([0.7, 5.0, 40.0, 400.0])
    H = _ideal_transfer(model, f, ["engine_fx", "engine_fy", "engine_m"],
                        ["frame_fx", "frame_fy", "frame_m", "y_acc", "theta_acc"], _vector(top, v))
    for j, F in enumerate(np.eye(3)):
        Q = np.array([F[1], -d[1] * F[0] + d[0] * F[1] + F[2]])
        yacc, thacc = np.linalg.solve(Mrb, Q)
        a = (-d[1] * thacc, yacc + d[0] * thacc)
        Rx, Ry = F[0] - mp * a[0], F[1] - mp * a[1]
        Rm = F[2] - Ip * thacc + d[0] * Ry - d[1] * Rx
        expect = np.array([Rx, Ry, Rm, yacc, thacc])
        np.testing.assert_allclose(H[:, :, j], np.broadcast_to(expect, (f.size, 5)), rtol=1e-9, atol=1e-9)
    # the share that reaches the frame: m / (m + m_p) of a vertical force when d = 0
    if not top.has_cg_offset:
        np.testing.assert_allclose(H[:, 1, 1].real, m / (m + mp), rtol=1e-9)


@pytest.mark.parametrize("name", ["paper_iso2", "rigidbody_iso2"])
def test_one_dof_mount_on_a_fixed_base_matches_the_textbook_transmissibility(name, rng):
    """Frame ~ fixed (1e12 kg), one isolator at the powertrain CoM, the other and the swing
    arm cut: F_frame / F = (k + i w c) / (k - m w^2 + i w c)."""
    model = _model_for(name)
    top = model.topology
    v = random_values(top, rng)
    v.update(m=1e12, I=1e12, k_sa=0.0, c_sa=0.0, iso1_x=0.0, iso1_y=0.0, iso1_angle=0.0,
             iso2_kx=0.0, iso2_ky=0.0, iso2_cx=0.0, iso2_cy=0.0)
    if top.has_cg_offset:
        v.update(d_x=0.0, d_y=0.0)
    k, c, mp = v["iso1_ky"], v["iso1_cy"], v["m_p"]
    fn = np.sqrt(k / mp) / (2 * np.pi)
    f = fn * np.array([0.1, 0.5, 0.9, 1.0, 1.1, np.sqrt(2), 2.0, 10.0])
    H = _ideal_transfer(model, f, ["engine_fy"], ["iso1_fy", "frame_fy"], _vector(top, v))
    w = 2 * np.pi * f
    T = (k + 1j * w * c) / (k - mp * w**2 + 1j * w * c)
    np.testing.assert_allclose(H[:, 0, 0], T, rtol=1e-7)
    np.testing.assert_allclose(H[:, 1, 0], T, rtol=1e-7)
    # the textbook's crossover: |T| = 1 at f = sqrt(2) f_n whatever the damping
    np.testing.assert_allclose(np.abs(H[5, 0, 0]), 1.0, rtol=1e-7)


def test_road_outputs_agree_with_the_hand_assembly_system(rng):
    """Tyre load, suspension travel and seat acceleration to the front road, by an own solve
    on the independent assembly of M, C, K, Khat, Chat."""
    model = load("kaul2019")
    top = model.topology
    v = random_values(top, rng)
    M, C, K, Kh, Ch = assemble(top, v)
    _, rows = assemble_outputs(top, v)
    f = np.array([1.0, 12.0, 90.0])
    H = model.transfer(f, inputs=["road_front"], outputs=["tyre_front", "susp_front", "seat_ay"],
                       params=_vector(top, v))
    sx, _ = model.config.seat
    for k, fk in enumerate(f):
        w = 2 * np.pi * fk
        X = np.linalg.solve(K - w**2 * M + 1j * w * C, Kh[:, 0] + 1j * w * Ch[:, 0])
        tyre = (rows["tyre_front"]["Cq"] + 1j * w * rows["tyre_front"]["Cv"]) @ X + v["k_tf"] + 1j * w * v["c_tf"]
        susp = rows["susp_front"]["Cq"] @ X
        seat = -w**2 * (X[0] + sx * X[1])
        np.testing.assert_allclose(H[k, :, 0], [tyre, susp, seat], rtol=1e-9)


def test_named_points_from_a_points_table_and_the_seat():
    model = load("kaul2019")
    raw = {**model.config.raw, "points": {"handlebar": ["550 mm", "450 mm"], "footpegs": [-0.15, -0.2]}}
    m2 = type(model)(dataclasses.replace(model.config, raw=raw))
    names = [s.name for s in m2.outputs]
    assert names[-6:] == ["seat_ax", "seat_ay", "handlebar_ax", "handlebar_ay", "footpegs_ax", "footpegs_ay"]
    f = np.array([3.0, 30.0])
    H = m2.transfer(f, inputs=["engine_fy", "road_rear"],
                    outputs=["handlebar_ax", "handlebar_ay", "y_acc", "theta_acc"])
    np.testing.assert_allclose(H[:, 0], -0.45 * H[:, 3], rtol=1e-12)
    np.testing.assert_allclose(H[:, 1], H[:, 2] + 0.55 * H[:, 3], rtol=1e-12)


def test_batch_axis_comes_first_and_matches_single_sets(rng):
    model = load("three-isolator")
    P = np.array([_vector(model.topology, random_values(model.topology, rng)) for _ in range(20)])
    f = np.geomspace(1, 100, 7)
    H = model.transfer(f, inputs=["engine_m"], outputs=["frame_m", "iso3_dy"], params=P)
    assert H.shape == (20, 7, 2, 1)
    np.testing.assert_allclose(H[17], model.transfer(f, inputs=["engine_m"], outputs=["frame_m", "iso3_dy"],
                                                     params=P[17]), rtol=1e-12)


def test_unknown_names_get_one_clear_error():
    model = load("kaul2019")
    with pytest.raises(InputError, match="unknown output 'iso3_fx'.*iso1_fx"):
        model.transfer([1.0], outputs=["iso1_fx", "iso3_fx"])
    with pytest.raises(InputError, match="unknown input 'engine_torque'"):
        model.transfer([1.0], inputs=["engine_torque"])
    with pytest.raises(InputError, match="unknown outputs"):
        model.rigid().transfer([1.0], outputs=["iso1_fx", "iso2_fy"])


def test_inputs_and_outputs_have_units():
    model = load("kaul2019")
    assert [s.name for s in model.inputs] == ["road_front", "road_rear", "engine_fx", "engine_fy", "engine_m"]
    units = {s.name: s.unit for s in model.outputs}
    assert units["iso2_fy"] == "N" and units["frame_m"] == "N*m" and units["theta_acc"] == "rad/s²"
    assert units["seat_ay"] == "m/s²" and units["iso1_dx"] == "m"


@pytest.mark.parametrize("name", generated.TOPOLOGIES)
def test_c_outputs_equal_numpy(name, rng, cc):
    kernel = get_kernel(name)
    lib = kernel.c_library()
    if lib is None:
        pytest.skip("the C kernel did not build here")
    mod, top = kernel.module, S.committed(name)
    dp = ctypes.POINTER(ctypes.c_double)
    lib[f"{name}_loads"].argtypes = [dp, dp]
    lib[f"{name}_outputs"].argtypes = [dp, ctypes.c_size_t, dp] + [dp] * 5
    pts = np.ascontiguousarray([[0.1, 0.2], [-0.3, 0.4]])
    n, n_out = len(top.dofs), len(mod.OUTPUT_NAMES) + 4
    for _ in range(3):
        p = np.ascontiguousarray(_vector(top, random_values(top, rng)))
        B = np.full((n, 3), np.nan)
        lib[f"{name}_loads"](p.ctypes.data_as(dp), B.ctypes.data_as(dp))
        np.testing.assert_allclose(B, mod.loads(p), rtol=1e-13, atol=0)
        outs = [np.full((n_out, n), np.nan) for _ in range(3)] + [np.full((n_out, 5), np.nan) for _ in range(2)]
        lib[f"{name}_outputs"](p.ctypes.data_as(dp), 2, pts.ctypes.data_as(dp), *(o.ctypes.data_as(dp) for o in outs))
        for c_mat, np_mat in zip(outs, mod.outputs(p, pts)):
            np.testing.assert_allclose(c_mat, np_mat, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(np_mat).max()))
