"""An independent numeric assembly of M, C, K, Khat, Chat, written by hand from the model's
geometry (no SymPy, no generated code): each connector contributes k g g^T, where g is the
gradient of its elongation, and each body m J^T J. Tests hold the derived kernels to it."""
import numpy as np


def _gradient(dofs, terms):
    g = np.zeros(len(dofs))
    for name, coef in terms.items():
        if name in dofs:
            g[dofs.index(name)] += coef
    return g


def assemble(topology, v):
    dofs = list(topology.dofs)
    n = len(dofs)
    iso = topology.isolated
    d = (v["d_x"], v["d_y"]) if topology.has_cg_offset else (0.0, 0.0)

    # Powertrain translation and rotation as gradients over the DOFs.
    if iso:
        xp, yp, ga = {"x_p": 1.0}, {"y_p": 1.0}, {"gamma": 1.0}
    else:
        xp, yp, ga = {"theta": -d[1]}, {"y": 1.0, "theta": d[0]}, {"theta": 1.0}

    def combine(*pairs):
        out = {}
        for coef, terms in pairs:
            for k, c in terms.items():
                out[k] = out.get(k, 0.0) + coef * c
        return out

    def engine_point(rx, ry):  # displacement of a powertrain point (x, y)
        return combine((1, xp), (-ry, ga)), combine((1, yp), (rx, ga))

    M = np.zeros((n, n))
    for terms, mass in ((({"y": 1.0},), v["m"]), (({"theta": 1.0},), v["I"]),
                        (({"y_f": 1.0},), v["m_f"]), (({"x_r": 1.0}, {"y_r": 1.0}), v["m_r"]),
                        ((xp, yp), v["m_p"]), ((ga,), v["I_p"])):
        for t in terms:
            g = _gradient(dofs, t)
            M += mass * np.outer(g, g)

    K, C = np.zeros((n, n)), np.zeros((n, n))
    Kh, Ch = np.zeros((n, 2)), np.zeros((n, 2))

    def connector(k, c, terms, road=None):
        nonlocal K, C, Kh, Ch
        g = _gradient(dofs, terms)
        K += k * np.outer(g, g)
        C += c * np.outer(g, g)
        if road is not None:  # elongation = g.q - u_road
            Kh[:, road] += k * g
            Ch[:, road] += c * g

    p, b = v["p"], v["b"]
    connector(v["k_f"], v["c_f"], {"y_f": 1, "y": -1, "theta": -(p - b)})
    connector(v["k_r"], v["c_r"], {"y_r": 1, "y": -1, "theta": b})
    connector(v["k_tf"], v["c_tf"], {"y_f": 1}, road=0)
    connector(v["k_tr"], v["c_tr"], {"y_r": 1}, road=1)
    a = v["alpha_sa"]
    px, py = engine_point(v["sa_x"], v["sa_y"])
    connector(v["k_sa"], v["c_sa"], combine((np.cos(a), px), (-np.cos(a), {"x_r": 1}),
                                            (np.sin(a), py), (-np.sin(a), {"y_r": 1})))
    for i in range(1, topology.n_isolators + 1):
        rx, ry = v[f"iso{i}_x"], v[f"iso{i}_y"]
        ex, ey = engine_point(rx, ry)
        if topology.kinematics == "paper":
            fx, fy = {}, {"y": 1.0, "theta": rx}
        else:
            sx, sy = d[0] + rx, d[1] + ry
            fx, fy = {"theta": -sy}, {"y": 1.0, "theta": sx}
        dx, dy = combine((1, ex), (-1, fx)), combine((1, ey), (-1, fy))
        phi = v[f"iso{i}_angle"]
        connector(v[f"iso{i}_kx"], v[f"iso{i}_cx"], combine((np.cos(phi), dx), (np.sin(phi), dy)))
        connector(v[f"iso{i}_ky"], v[f"iso{i}_cy"], combine((-np.sin(phi), dx), (np.cos(phi), dy)))
    return M, C, K, Kh, Ch
