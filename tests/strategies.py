"""Random layouts for the property tests: Hypothesis strategies over topologies and parameter
sets, the matrices of any topology, and the motions the kinematics leaves free.

Parameter values come from ``conftest.random_values`` (a seed drawn by Hypothesis feeds its
generator), so they follow the same ranges as the rest of the suite. Topologies with a
committed kernel are assembled by it; the others (1 and 5-8 isolators) from the SymPy
energies of ``derive/energies.py``, once per topology per session.
"""
from functools import lru_cache

import importlib

import numpy as np
from hypothesis import assume
from hypothesis import strategies as st

from conftest import random_values
from isoride import generated
from isoride.core.config import ModelConfig
from isoride.core.topology import KINEMATICS, Topology
from isoride.model import Model

def committed(name: str) -> Topology:
    """The topology of a committed kernel (with the bodies a config added, if any)."""
    return Topology.of_kernel(importlib.import_module(f"isoride.generated.{name}"))


# The paper's motorcycle only: models with added bodies have their own tests (test_rider.py,
# test_model_as_data.py), whose references know their bodies.
STANDARD = tuple(n for n in generated.TOPOLOGIES if not committed(n).extras)
COMMITTED_ISOLATED = tuple(committed(n) for n in STANDARD if committed(n).isolated)
RIGID_TWINS = tuple(Topology(k, "rigid", 0) for k in KINEMATICS)
UNCOMMITTED = tuple(Topology(k, "isolated", n) for k in KINEMATICS for n in (1, 5, 6, 7, 8)
                    if Topology(k, "isolated", n).name not in generated.TOPOLOGIES)
TYRES = ("k_tf", "k_tr", "c_tf", "c_tr")
MIN_SPREAD = 0.02  # m: rms spread of the isolator coordinates a "generic" layout must have


def vector(top, values):
    return np.array([values[n] for n in top.parameter_names], dtype=float)


def spread(top, values, axis):
    """rms deviation of the isolators' x (axis 0) or y (axis 1) positions from their mean, m."""
    c = np.array([values[f"iso{i}_{'xy'[axis]}"] for i in range(1, top.n_isolators + 1)])
    return float(np.sqrt(np.mean((c - c.mean()) ** 2))) if c.size else 0.0


def layouts(topologies, generic=True):
    """(topology, values): a topology from ``topologies`` and a random parameter set for it.

    With ``generic``, layouts of two or more isolators have their positions spread by at
    least ``MIN_SPREAD`` in x and in y: isolators that (nearly) share a height or a station
    restrain less in paper kinematics (a separate property covers that case).
    """
    return _layouts(tuple(topologies), generic)


@st.composite
def _layouts(draw, names, generic):
    top = draw(st.sampled_from(names))
    values = random_values(top, np.random.default_rng(draw(st.integers(0, 2**32 - 1))))
    if generic and top.n_isolators >= 2:
        assume(min(spread(top, values, 0), spread(top, values, 1)) >= MIN_SPREAD)
    return top, values


def model_of(top, values) -> Model:
    """A Model of a committed topology with these values (no config file)."""
    names = tuple(f"iso{i}" for i in range(1, top.n_isolators + 1))
    return Model(ModelConfig("random layout", top, dict(values), isolator_names=names))


@lru_cache(maxsize=None)
def _from_energies(top):
    """M, C, K, Khat, Chat as functions of the parameter vector, from the SymPy energies.

    Every energy of ``energies(top)`` is a sum over connectors of k e^2/2 (and c edot^2/2),
    e = g.q + g_u.u linear, and T is quadratic in the rates: M is the Hessian of T, and
    K = sum k g g^T, Khat = -sum k g g_u^T (C, Chat alike with c). The Lagrange step reads
    the same matrices off the expanded equations of motion, but takes 10-60 s per topology
    here (its agreement with a hand assembly is tested in test_derivation and test_runtime).
    """
    import sympy as sp

    from isoride.derive.energies import energies

    e = energies(top)
    q, qd, u = e.coords.q, e.coords.qd, e.coords.u
    G = sp.Matrix([[sp.diff(c.elongation, x) for x in q] for c in e.connectors])
    Gu = sp.Matrix([[sp.diff(c.elongation, x) for x in u] for c in e.connectors])
    k = sp.Matrix([c.k for c in e.connectors])
    cc = sp.Matrix([c.c for c in e.connectors])
    M = sp.hessian(e.T, qd)
    fn = sp.lambdify([e.params], [M, G, Gu, k, cc], "numpy", cse=True)

    def matrices(p):
        M, G, Gu, k, c = (np.array(a, dtype=float) for a in fn(list(p)))
        k, c = k.ravel(), c.ravel()
        return (M, G.T @ (c[:, None] * G), G.T @ (k[:, None] * G),
                -G.T @ (k[:, None] * Gu), -G.T @ (c[:, None] * Gu))

    return matrices


def matrices_of(top, values):
    """(M, C, K, Khat, Chat) of any topology at ``values`` (a dict of SI values)."""
    p = vector(top, values)
    if top.name in generated.TOPOLOGIES:
        from isoride.kernels.loader import get_kernel

        return tuple(get_kernel(top.name).matrices_numpy(p))
    return _from_energies(top)(p)


def _dof_vector(top, **entries):
    v = np.zeros(len(top.dofs))
    for name, value in entries.items():
        v[top.dofs.index(name)] = value
    return v


def free_motions(top, values):
    """Columns: the motions that strain no connector but the tyres (K's null space once the
    tyres are removed), worked out from the kinematics of derive/energies.py.

    - Bounce of the whole bike: every vertical DOF (y, y_f, y_r, y_p) by the same amount.
    - Rigid pitch of the whole bike about the sprung CoM: theta = gamma = 1, the axles by
      (p - b) and -b, the powertrain CoM by (-d_y, d_x), and the rear axle fore-aft so that the
      swing arm keeps its length: x_r = X + tan(alpha) (Y - y_r), (X, Y) the pivot's motion.
      Free in rigid-body kinematics and in the rigid twins. Not in paper kinematics: there the
      frame end of an isolator moves only vertically, so a rigid pitch stretches isolator i
      fore-aft by its height iso_i_y; two isolators at different heights forbid it, and when
      all share one height h (the special case) the pitch with x_p = h, y_p = 0 is free.
    - One isolator is a pin: the powertrain also turns about it (gamma = 1, (x_p, y_p) =
      (iso1_y, -iso1_x), x_r following the pivot); and in paper kinematics the sprung body
      pitches without the powertrain turning (theta = 1, y_p = iso1_x).

    So, with two or more isolators at distinct heights and stations: one free motion (bounce)
    in paper kinematics, two (bounce, rigid pitch) in rigid-body kinematics.
    """
    v = values
    p, b, a = v["p"], v["b"], v["alpha_sa"]
    d = (v["d_x"], v["d_y"]) if top.has_cg_offset else (0.0, 0.0)

    def motion(y=0.0, theta=0.0, x_p=0.0, y_p=0.0, gamma=0.0):
        y_f, y_r = y + (p - b) * theta, y - b * theta
        X, Y = x_p - v["sa_y"] * gamma, y_p + v["sa_x"] * gamma
        x_r = X + np.tan(a) * (Y - y_r)
        if not top.isolated:   # the powertrain follows the sprung body
            return _dof_vector(top, y=y, theta=theta, y_f=y_f, x_r=x_r, y_r=y_r)
        return _dof_vector(top, y=y, theta=theta, y_f=y_f, x_r=x_r, y_r=y_r, x_p=x_p, y_p=y_p,
                           gamma=gamma)

    out = [motion(y=1.0, y_p=1.0)]
    ys = [v[f"iso{i}_y"] for i in range(1, top.n_isolators + 1)]
    if not top.isolated or top.kinematics == "rigid-body":
        out.append(motion(theta=1.0, x_p=-d[1], y_p=d[0], gamma=1.0))
    elif top.n_isolators >= 2 and np.ptp(ys) == 0.0:   # paper kinematics, all at one height
        out.append(motion(theta=1.0, x_p=ys[0], gamma=1.0))
    if top.n_isolators == 1:
        out.append(motion(gamma=1.0, x_p=v["iso1_y"], y_p=-v["iso1_x"]))
        if top.kinematics == "paper":
            out.append(motion(theta=1.0, y_p=v["iso1_x"]))
    return np.array(out).T


def stiff_limit(top, values):
    """Columns spanning the motions infinitely stiff isolators allow (their gradients' null
    space, from the same kinematics): for rigid-body kinematics the powertrain bolted to the
    sprung body, (x_p, y_p, gamma) = (-d_y theta, y + d_x theta, theta), the rigid twin's
    constraint. In paper kinematics isolator i sees (x_p - y_i gamma, y_p + x_i (gamma - theta)
    - y), so two isolators at different heights force gamma = 0, hence theta = 0: the stiff
    limit locks the sprung pitch as well, and only y, y_f, x_r, y_r remain (x_p = 0, y_p = y).
    """
    d = (values["d_x"], values["d_y"]) if top.has_cg_offset else (0.0, 0.0)
    cols = []
    for dof in ("y", "theta", "y_f", "x_r", "y_r"):
        if dof == "theta" and top.kinematics == "paper":
            continue
        e = _dof_vector(top, **{dof: 1.0})
        if dof == "y":
            e += _dof_vector(top, y_p=1.0)
        if dof == "theta":
            e += _dof_vector(top, x_p=-d[1], y_p=d[0], gamma=1.0)
        cols.append(e)
    return np.array(cols).T
