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
        nonlocal K, C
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


def assemble_outputs(topology, v):
    """The engine-load matrix B (n x 3) and output rows, written by hand from the geometry.

    Returns ``(B, rows)`` with rows[name] = {"Cq", "Cv", "Ca": (n,), "Du", "Dud": (5,)}, inputs
    (road_front, road_rear, engine_fx, engine_fy, engine_m). Forces follow the documented
    signs: isolator force on the frame, tyre load (ground on tyre) up, swing arm in tension.
    """
    dofs = list(topology.dofs)
    n = len(dofs)
    g = lambda terms: _gradient(dofs, terms)  # noqa: E731
    d = (v["d_x"], v["d_y"]) if topology.has_cg_offset else (0.0, 0.0)
    if topology.isolated:
        xp, yp, ga = g({"x_p": 1.0}), g({"y_p": 1.0}), g({"gamma": 1.0})
    else:
        xp, yp, ga = g({"theta": -d[1]}), g({"y": 1.0, "theta": d[0]}), g({"theta": 1.0})
    B = np.stack([xp, yp, ga], axis=1)

    def row(Cq=None, Cv=None, Ca=None, Du=None, Dud=None):
        z = np.zeros(n)
        return {"Cq": z if Cq is None else Cq, "Cv": z if Cv is None else Cv, "Ca": z if Ca is None else Ca,
                "Du": np.zeros(5) if Du is None else np.asarray(Du, float),
                "Dud": np.zeros(5) if Dud is None else np.asarray(Dud, float)}

    rows = {}
    for i, dof in enumerate(dofs):
        e = np.eye(n)[i]
        rows[dof], rows[f"{dof}_vel"], rows[f"{dof}_acc"] = row(Cq=e), row(Cv=e), row(Ca=e)
    p, b = v["p"], v["b"]
    rows["susp_front"] = row(Cq=g({"y_f": 1, "y": -1, "theta": -(p - b)}))
    rows["susp_rear"] = row(Cq=g({"y_r": 1, "y": -1, "theta": b}))
    rows["tyre_front"] = row(Cq=-v["k_tf"] * g({"y_f": 1}), Cv=-v["c_tf"] * g({"y_f": 1}),
                             Du=[v["k_tf"], 0, 0, 0, 0], Dud=[v["c_tf"], 0, 0, 0, 0])
    rows["tyre_rear"] = row(Cq=-v["k_tr"] * g({"y_r": 1}), Cv=-v["c_tr"] * g({"y_r": 1}),
                            Du=[0, v["k_tr"], 0, 0, 0], Dud=[0, v["c_tr"], 0, 0, 0])
    a, sx, sy = v["alpha_sa"], v["sa_x"], v["sa_y"]
    pivot_x, pivot_y = xp - sy * ga, yp + sx * ga
    g_sa = np.cos(a) * (pivot_x - g({"x_r": 1})) + np.sin(a) * (pivot_y - g({"y_r": 1}))
    rows["swingarm_force"] = row(Cq=v["k_sa"] * g_sa, Cv=v["c_sa"] * g_sa)
    zero = np.zeros(n)
    if topology.isolated:
        fx, fy, fm = row(), row(), row()
        for i in range(1, topology.n_isolators + 1):
            rx, ry, phi = v[f"iso{i}_x"], v[f"iso{i}_y"], v[f"iso{i}_angle"]
            ex, ey = xp - ry * ga, yp + rx * ga
            if topology.kinematics == "paper":
                arm = (0.0, rx)                              # frame end moves (0, y + r_x theta)
                fr_x, fr_y = zero, g({"y": 1.0, "theta": rx})
            else:
                s = (d[0] + rx, d[1] + ry)
                arm = (-s[1], s[0])
                fr_x, fr_y = g({"theta": -s[1]}), g({"y": 1.0, "theta": s[0]})
            dx, dy = ex - fr_x, ey - fr_y
            gx = np.cos(phi) * dx + np.sin(phi) * dy
            gy = -np.sin(phi) * dx + np.cos(phi) * dy
            kx, ky, cx, cy = (v[f"iso{i}_{k}"] for k in ("kx", "ky", "cx", "cy"))
            rows[f"iso{i}_dx"], rows[f"iso{i}_dy"] = row(Cq=gx), row(Cq=gy)
            rows[f"iso{i}_fx"] = row(Cq=np.cos(phi) * kx * gx - np.sin(phi) * ky * gy,
                                     Cv=np.cos(phi) * cx * gx - np.sin(phi) * cy * gy)
            rows[f"iso{i}_fy"] = row(Cq=np.sin(phi) * kx * gx + np.cos(phi) * ky * gy,
                                     Cv=np.sin(phi) * cx * gx + np.cos(phi) * cy * gy)
            for key in ("Cq", "Cv"):
                fx[key] = fx[key] + rows[f"iso{i}_fx"][key]
                fy[key] = fy[key] + rows[f"iso{i}_fy"][key]
                fm[key] = fm[key] + arm[0] * rows[f"iso{i}_fx"][key] + arm[1] * rows[f"iso{i}_fy"][key]
    else:
        # Bolted: reaction = engine load + swing-arm pull on the powertrain - powertrain inertia.
        T = rows["swingarm_force"]
        fsa_x = {k: -np.cos(a) * T[k] for k in ("Cq", "Cv")}
        fsa_y = {k: -np.sin(a) * T[k] for k in ("Cq", "Cv")}
        fx = row(Cq=fsa_x["Cq"], Cv=fsa_x["Cv"], Ca=-v["m_p"] * xp, Du=[0, 0, 1, 0, 0])
        fy = row(Cq=fsa_y["Cq"], Cv=fsa_y["Cv"], Ca=-v["m_p"] * yp, Du=[0, 0, 0, 1, 0])
        fm = {}
        for key in ("Cq", "Cv", "Ca", "Du", "Dud"):
            own = {"Cq": sx * fsa_y["Cq"] - sy * fsa_x["Cq"], "Cv": sx * fsa_y["Cv"] - sy * fsa_x["Cv"],
                   "Ca": -v["I_p"] * ga, "Du": np.array([0, 0, 0, 0, 1.0]), "Dud": np.zeros(5)}[key]
            fm[key] = own + d[0] * fy[key] - d[1] * fx[key]
    rows["frame_fx"], rows["frame_fy"], rows["frame_m"] = fx, fy, fm
    return B, rows


def body_motion(topology, v, body):
    """(x, y, rotation) of a body's CoM as gradients over the DOF names (dicts), from the
    model's description: the paper's bodies as in :func:`assemble`, a config's body by its own DOFs."""
    d = (v["d_x"], v["d_y"]) if topology.has_cg_offset else (0.0, 0.0)
    standard = {"sprung": ({}, {"y": 1.0}, {"theta": 1.0}),
                "front_unsprung": ({}, {"y_f": 1.0}, {}),
                "rear_unsprung": ({"x_r": 1.0}, {"y_r": 1.0}, {}),
                "powertrain": (({"x_p": 1.0}, {"y_p": 1.0}, {"gamma": 1.0}) if topology.isolated else
                               ({"theta": -d[1]}, {"y": 1.0, "theta": d[0]}, {"theta": 1.0}))}
    if body in standard:
        return standard[body]
    (extra,) = [b for b in topology.extras.bodies if b.name == body]
    own = {motion: {dof: 1.0} for motion, dof in extra.dofs}
    return own.get("x", {}), own.get("y", {}), own.get("rotation", {})


def assemble_extras(topology, v):
    """M, C, K (n x n, n = every DOF of the topology) of a config's ``[[bodies]]`` and
    ``[[connectors]]`` alone: m on each added body's translations and I on its rotation; a
    connector from the CoM of ``start`` to the point (<name>_x, <name>_y) of ``end`` along n
    (forward for "x", up for "y") is k g g^T with g the gradient of n . (u_start - u_end), and
    with a node w, k g1 g1^T + k_node g2 g2^T, g1 of n . u_start - w and g2 of w - n . u_end,
    plus m_node on w (DOF ``<name>_node``). No added connector touches the road: Khat and Chat
    are the paper's."""
    dofs = list(topology.dofs)
    n = len(dofs)
    M, C, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for b in topology.extras.bodies:
        for motion, dof in b.dofs:
            g = _gradient(dofs, {dof: 1.0})
            M += (v[f"I_{b.name}"] if motion == "rotation" else v[f"m_{b.name}"]) * np.outer(g, g)
    for c in topology.extras.connectors:
        axis = 0 if c.direction == "x" else 1
        start = _gradient(dofs, body_motion(topology, v, c.start)[axis])
        x, y, rot = (_gradient(dofs, t) for t in body_motion(topology, v, c.end))
        rx, ry = v[f"{c.name}_x"], v[f"{c.name}_y"]
        end = x - ry * rot if axis == 0 else y + rx * rot
        stages = [(v[f"k_{c.name}"], v[f"c_{c.name}"], start - end)]
        if c.node:
            w = _gradient(dofs, {f"{c.name}_node": 1.0})
            M += v[f"m_{c.name}_node"] * np.outer(w, w)
            stages = [(v[f"k_{c.name}"], v[f"c_{c.name}"], start - w),
                      (v[f"k_{c.name}_node"], v[f"c_{c.name}_node"], w - end)]
        for k, c_, g in stages:
            K += k * np.outer(g, g)
            C += c_ * np.outer(g, g)
    return M, C, K


def assemble_with_extras(topology, v):
    """M, C, K, Khat, Chat of a topology with a config's bodies and connectors:
    :func:`assemble` (which leaves the added DOFs' rows and columns zero) plus :func:`assemble_extras`."""
    M, C, K, Kh, Ch = assemble(topology, v)
    dM, dC, dK = assemble_extras(topology, v)
    return M + dM, C + dC, K + dK, Kh, Ch
