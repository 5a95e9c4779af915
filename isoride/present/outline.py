"""A side-view outline of the bike, displaced by a mode shape.

The model fixes the positions along x (wheelbase, rear contact to the sprung CoM, powertrain CoM
offset, isolators and swing-arm pivot relative to the powertrain CoM) and the swing arm's
inclination, which sets the powertrain's height above the rear axle. It fixes no other height:
the wheel radius and, in the paper's kinematics, the powertrain's depth below the sprung CoM are
drawing choices (:data:`WHEEL_RADIUS`, :data:`POWERTRAIN_DROP`).

Each body moves as its DOFs in the model's mechanism say (fore-aft, bounce, pitch about its CoM;
a motion it lacks is zero): the sprung body, the wheels, the powertrain (with a rigid mount, as a
part of the sprung body). An isolator's frame end moves as the model's kinematics say: in the
paper's, by (0, y + x theta) of the sprung body; in rigid-body kinematics as a point of the sprung
body. A body a config adds is drawn as a point mass :data:`ADDED_RISE` above the attachment of its
connector, joined to it by the connector; a connector's node is not drawn. Displacements are
scaled so the largest is :data:`DRAWN_AMPLITUDE`; rotations are drawn as rotations by the same
scale.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.common import length_value
from ..core.mechanism import FRAME, POWERTRAIN, ROADS

__all__ = ["Part", "rest_geometry", "outline", "mode_frames", "mode_scale", "mode_svg", "DRAWN_AMPLITUDE", "WHEEL_RADIUS"]

WHEEL_RADIUS = 0.30       # m, drawing choice
POWERTRAIN_DROP = 0.20    # m, powertrain CoM below the sprung CoM when the model does not say
DRAWN_AMPLITUDE = 0.10    # m: the largest displacement drawn
PT_HALF = (0.19, 0.12)    # m: half length and height of the powertrain's box
ADDED_RISE = 0.12         # m: an added body drawn this far above its connector's attachment
ADDED_RADIUS = 0.035      # m: an added body's drawn radius


@dataclass(frozen=True)
class Part:
    """One drawn element: ``kind`` "polygon", "line" or "circle" (``points`` then holds the
    centre and ``radius`` is set); ``role`` names the body, for colour."""

    kind: str
    role: str
    points: np.ndarray     # (n, 2), m
    radius: float = 0.0
    label: str = ""


def _value(model, name, default=0.0):
    return float(model.config.values.get(name, default))


def rest_geometry(model) -> dict:
    """Where things are at rest, m: ground at y = 0, x from the sprung CoM."""
    v = model.config.values
    p, b = v["p"], v["b"]
    R = WHEEL_RADIUS
    dx = _value(model, "d_x")
    dy = _value(model, "d_y", -POWERTRAIN_DROP) if "d_y" in v else -POWERTRAIN_DROP
    sa = np.array([_value(model, "sa_x"), _value(model, "sa_y")])
    alpha = _value(model, "alpha_sa")
    axle_r = np.array([-b, R])
    run = dx + sa[0] + b                       # axle to pivot, along x
    pt_y = R + run * np.tan(alpha) - sa[1]    # the swing arm at its inclination sets this height
    if not R * 0.4 < pt_y < 3 * R:
        pt_y = R + 0.06
    pt = np.array([dx, pt_y])
    cg = pt - np.array([dx, dy])
    n_iso = model.topology.n_isolators if model.topology.isolated else 0
    isos = [np.array([_value(model, f"iso{i + 1}_x"), _value(model, f"iso{i + 1}_y")]) for i in range(n_iso)]
    return {"cg": cg, "powertrain": pt, "axle_f": np.array([p - b, R]), "axle_r": axle_r,
            "pivot": pt + sa, "isolators": isos, "seat": cg + np.asarray(model.seat, float),
            "d": np.array([dx, dy]), "kinematics": getattr(model.topology, "kinematics", "paper")}


def _sprung_shape(g, p, b):
    """Frame and rider, relative to the sprung CoM."""
    front = p - b
    rel = [(-b - 0.05, 0.10), (-0.35, 0.22), (g["seat"][0] - g["cg"][0], g["seat"][1] - g["cg"][1]),
           (0.25, 0.30), (front - 0.10, 0.42), (front + 0.02, 0.38), (front - 0.02, 0.12),
           (0.30, -0.10), (-0.30, -0.08), (-b + 0.05, 0.00)]
    return np.array(rel)


def _rotate(pts, centre, phi):
    c, s = np.cos(phi), np.sin(phi)
    r = pts - centre
    return centre + np.column_stack([c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1]])


def _moves(model, q):
    """Displacement (u, v, phi) of each body (by name) from the DOF vector q (m, rad); None for a
    body fixed by a joint (it moves with the body it is fixed to)."""
    d = dict(zip(model.dofs, q))
    mech = model.topology.mechanism
    out = {}
    for body in mech.bodies:
        motion = {dof.motion: d[dof.name] for dof in body.dofs} if body.name not in mech.jointed else None
        out[body.name] = None if motion is None else (motion.get("x", 0.0), motion.get("y", 0.0),
                                                      motion.get("rotation", 0.0))
    return out


def _wheels(model) -> dict:
    """{road input: the body on that tyre}, e.g. {"road.front": "front_unsprung", ...}."""
    return {c.end: c.start for c in model.topology.mechanism.connectors if c.end in ROADS}


def _apply(points, centre, move, scale):
    u, v, phi = move
    pts = np.atleast_2d(np.asarray(points, float))
    return _rotate(pts, centre, scale * phi) + scale * np.array([u, v])


def outline(model, q=None, scale=1.0) -> list:
    """The outline's parts with the bodies displaced by ``scale * q`` (q: DOF vector, m and rad;
    None: at rest)."""
    g = rest_geometry(model)
    v = model.config.values
    q = np.zeros(len(model.dofs)) if q is None else np.asarray(q, float)
    mv = _moves(model, q)
    wheels = _wheels(model)
    cg, pt = g["cg"], g["powertrain"]
    sprung = lambda pts: _apply(pts, cg, mv[FRAME], scale)  # noqa: E731
    if mv[POWERTRAIN] is None:
        power = sprung
    else:
        power = lambda pts: _apply(pts, pt, mv[POWERTRAIN], scale)  # noqa: E731
    front = _apply(g["axle_f"], g["axle_f"], mv[wheels["road.front"]], scale)[0]
    rear = _apply(g["axle_r"], g["axle_r"], mv[wheels["road.rear"]], scale)[0]
    body = sprung(cg + _sprung_shape(g, v["p"], v["b"]))
    hx, hy = PT_HALF
    mounts = np.array([g["pivot"] - pt, *g["isolators"]])
    lo = np.minimum(mounts.min(0) - 0.03, (-hx, -hy))
    hi = np.maximum(mounts.max(0) + 0.03, (hx, hy))
    box = power(pt + np.array([lo, (hi[0], lo[1]), hi, (lo[0], hi[1])]))
    front_top = sprung(np.array([[g["axle_f"][0], cg[1] + 0.15]]))[0]
    rear_top = sprung(np.array([[g["axle_r"][0], cg[1] + 0.05]]))[0]
    parts = [Part("line", "ground", np.array([[g["axle_r"][0] - 0.45, 0.0], [g["axle_f"][0] + 0.45, 0.0]])),
             Part("circle", "wheel", front[None], WHEEL_RADIUS, "front wheel"),
             Part("circle", "wheel", rear[None], WHEEL_RADIUS, "rear wheel"),
             Part("line", "suspension", np.array([front, front_top]), label="front suspension"),
             Part("line", "suspension", np.array([rear, rear_top]), label="rear suspension"),
             Part("polygon", "sprung", body, label="sprung body"),
             Part("polygon", "powertrain", box, label="powertrain"),
             Part("line", "swingarm", np.array([rear, power(g["pivot"][None])[0]]), label="swing arm")]
    for i, r in enumerate(g["isolators"]):
        eng = power((pt + r)[None])[0]
        at = pt + r
        if g["kinematics"] == "paper":
            y, th = mv["sprung"][1], mv["sprung"][2]
            frame = at + scale * np.array([0.0, y + (at[0] - cg[0]) * th])
        else:
            frame = sprung(at[None])[0]
        parts.append(Part("line", "isolator", np.array([frame, eng]), label=f"isolator {i + 1}"))
        parts.append(Part("circle", "isolator", eng[None], 0.018, f"isolator {i + 1}"))
    parts.append(Part("circle", "seat", sprung(g["seat"][None]), 0.015, "seat"))
    parts.append(Part("circle", "cg", sprung(cg[None]), 0.012, "sprung CoM"))
    placed = {FRAME: (cg, sprung), POWERTRAIN: (pt, power)}
    for road, axle in (("road.front", g["axle_f"]), ("road.rear", g["axle_r"])):
        placed[wheels[road]] = (axle, lambda pts, a=axle, m=mv[wheels[road]]: _apply(pts, a, m, scale))
    return parts + _added_parts(model, mv, placed, scale)


def _added_parts(model, mv, placed, scale) -> list:
    """The bodies a config adds, each a point mass above the attachment of its first connector
    to a body already drawn (``placed``: {body: (rest position of its CoM, the map of its rest
    points to displaced ones)}), and that connector; a body joined to none drawn is skipped."""
    mech, v = model.topology.mechanism, model.config.values
    added = [b.name for b in mech.bodies if b.name not in placed]
    parts = []

    def rest_of(end):
        """Rest position of a connector end ("body" or "body.point") of a drawn body."""
        body, _, point = end.partition(".")
        origin = placed[body][0]
        if not point:
            return origin
        return origin + np.array([length_value(e, v) for e in mech.body(body).point(point)])

    progress = True
    while added and progress:
        progress = False
        for name in list(added):
            ends = [(c.end if c.start.split(".")[0] == name else c.start) for c in mech.connectors
                    if name in (c.start.split(".")[0], c.end.split(".")[0])]
            anchor = next((e for e in ends if e.split(".")[0] in placed), None)
            if anchor is None:
                continue
            at = rest_of(anchor)
            centre = at + np.array([0.0, ADDED_RISE])
            move = lambda pts, c=centre, m=mv[name]: _apply(pts, c, m, scale)  # noqa: E731
            placed[name] = (centre, move)
            base = placed[anchor.split(".")[0]][1](at[None])[0]
            mass = move(centre[None])[0]
            parts.append(Part("line", "suspension", np.array([base, mass]), label=f"{name}: connector"))
            parts.append(Part("circle", "sprung", mass[None], ADDED_RADIUS, name))
            added.remove(name)
            progress = True
    return parts


def mode_scale(model, shape) -> float:
    """The scale that draws the mode's largest point displacement as :data:`DRAWN_AMPLITUDE`."""
    rest = outline(model)
    moved = outline(model, shape, 1e-6)
    most = max(float(np.abs(m.points - r.points).max()) for r, m in zip(rest, moved)) / 1e-6
    return DRAWN_AMPLITUDE / most if most > 0 else 0.0


def mode_frames(model, shape, n_frames=24) -> list:
    """Outlines over one period of the mode (displacement ``sin(2 pi k / n)`` times the shape)."""
    s = mode_scale(model, shape)
    return [outline(model, np.asarray(shape) * np.sin(2 * np.pi * k / n_frames), s) for k in range(n_frames)]


def _mm(points) -> str:
    return " ".join(f"{1e3 * x:.1f},{1e3 * y:.1f}" for x, y in points)


def _svg_part(part, frames=None) -> dict:
    if part.kind == "circle":
        d = {"kind": "circle", "role": part.role, "cx": f"{1e3 * part.points[0, 0]:.1f}",
             "cy": f"{1e3 * part.points[0, 1]:.1f}", "r": f"{1e3 * part.radius:.1f}"}
        if frames is not None:
            d["cx_frames"] = ";".join(f"{1e3 * f.points[0, 0]:.1f}" for f in frames)
            d["cy_frames"] = ";".join(f"{1e3 * f.points[0, 1]:.1f}" for f in frames)
        return d
    d = {"kind": part.kind, "tag": "polygon" if part.kind == "polygon" else "polyline", "role": part.role,
         "points": _mm(part.points)}
    if frames is not None:
        d["frames"] = ";".join(_mm(f.points) for f in frames)
    return d


def mode_svg(model, result, k, n_frames=24, period_s=1.6) -> str:
    """An animated SVG of mode ``k`` (from 0) of ``result`` (a ModalResult of ``model``): one
    period in ``period_s`` seconds whatever the mode's frequency; the still frame is the largest
    displacement."""
    from .templating import render

    shape = result.mode_shapes[k]
    frames = mode_frames(model, shape, n_frames)
    still = frames[n_frames // 4]
    rest = outline(model)
    pts = np.concatenate([p.points for f in frames for p in f])
    lo, hi = pts.min(0) - 0.06, pts.max(0) + 0.06
    hi[1] += 0.10                                   # room for the caption
    w, h = 1e3 * (hi - lo)
    view_box = f"{1e3 * lo[0]:.0f} {-1e3 * hi[1]:.0f} {w:.0f} {h:.0f}"
    parts = [_svg_part(p, [f[i] for f in frames]) for i, p in enumerate(still)]
    for d in parts:      # the still image is the largest displacement
        d.update({key: val for key, val in _svg_part(still[parts.index(d)]).items() if key in ("points", "cx", "cy")})
    caption = (f"mode {k + 1}: {result.undamped_hz[k]:.2f} Hz, damping ratio {result.damping_ratio[k]:.3f}"
               f" (one period drawn in {period_s:g} s)")
    return render("mode_shape.svg.jinja", title=f"{model.name}, {caption}: {result.description[k]}",
                  caption=caption, view_box=view_box, width=f"{w / 4:.0f}", height=f"{h / 4:.0f}",
                  duration=f"{period_s:g}s", ghost=[_svg_part(p) for p in rest], parts=parts,
                  text_x=f"{1e3 * lo[0] + 20:.0f}", text_y=f"{-1e3 * hi[1] + 60:.0f}")
