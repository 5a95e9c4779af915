"""The paper's Eqs. 1-8, transcribed exactly as printed (typos included), and their
coefficient-by-coefficient comparison with the derived equations of motion.

The paper writes magnitudes and puts the signs into its equations; :data:`PAPER_TO_DERIVED`
maps its symbols onto the config's signed positions (front isolator ahead and above, rear
isolator and swing-arm pivot behind and below the powertrain CoM). The swing arm enters the
paper only through the interaction forces F_xr, F_yr (on the rear unsprung mass) and
F_xsa, F_ysa (on the powertrain); :func:`swingarm_checks` shows the derived axial link gives
exactly those, with F_xsa = -F_xr, F_ysa = -F_yr and the torque of Eq. 8.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import sympy as sp

from isoride.core.topology import Topology

from .energies import energies, rate
from .lagrange import matrices

__all__ = ["paper_equations", "compare", "swingarm_checks", "KNOWN_ERRATA", "report_markdown"]

R = dict(real=True)
(m, I, p, b, m_f, m_r, m_p, I_p) = sp.symbols("m I p b m_f m_r m_p I_p", **R)
(k_f, k_r, c_f, c_r, k_pf, k_pr, c_pf, c_pr) = sp.symbols("k_f k_r c_f c_r k_pf k_pr c_pf c_pr", **R)
(k_1fx, k_1fy, k_1rx, k_1ry) = sp.symbols("k_1fx k_1fy k_1rx k_1ry", **R)
(c_1fx, c_1fy, c_1rx, c_1ry) = sp.symbols("c_1fx c_1fy c_1rx c_1ry", **R)
(x_f1, y_f1, x_r1, y_r1, x_sa, y_sa) = sp.symbols("x_f1 y_f1 x_r1 y_r1 x_sa y_sa", **R)
(F_xr, F_yr, F_xsa, F_ysa) = sp.symbols("F_xr F_yr F_xsa F_ysa", **R)

TOPOLOGY = Topology("paper", "isolated", 2)
DOFS = TOPOLOGY.dofs
q = sp.symbols(" ".join(DOFS), **R)
qd = sp.symbols(" ".join(f"{d}_dot" for d in DOFS), **R)
qdd = sp.symbols(" ".join(f"{d}_dotdot" for d in DOFS), **R)
y, th, y_f, x_r, y_r, x_p, y_p, ga = q
yd, thd, y_fd, x_rd, y_rd, x_pd, y_pd, gad = qd
ydd, thdd, y_fdd, x_rdd, y_rdd, x_pdd, y_pdd, gadd = qdd

# Derived parameter name -> the paper's symbol (with the sign of the position).
PAPER_TO_DERIVED = {
    "iso1_x": x_f1, "iso1_y": y_f1, "iso2_x": -x_r1, "iso2_y": -y_r1,
    "sa_x": -x_sa, "sa_y": -y_sa, "iso1_angle": 0, "iso2_angle": 0,
    "iso1_kx": k_1fx, "iso1_ky": k_1fy, "iso2_kx": k_1rx, "iso2_ky": k_1ry,
    "iso1_cx": c_1fx, "iso1_cy": c_1fy, "iso2_cx": c_1rx, "iso2_cy": c_1ry,
    "k_tf": k_pf, "c_tf": c_pf, "k_tr": k_pr, "c_tr": c_pr,
}


def paper_equations() -> list:
    """Eqs. 1-8 as printed, each as (left side) - (right side)."""
    return [
        # (1) sprung mass bounce
        m * ydd + (k_f + k_r + k_1fy + k_1ry) * y - k_f * y_f - k_r * y_r
        + (k_f * (p - b) - k_r * b + k_1fy * x_f1 - k_1ry * x_r1) * th
        + (k_1ry * x_r1 - k_1fy * x_f1) * ga + (-k_1fy - k_1ry) * y_p
        + (c_f + c_r + c_1fy + c_1ry) * yd - c_f * y_fd - c_r * y_rd
        + (c_f * (p - b) - c_r * b + c_1fy * x_f1 - c_1ry * x_r1) * thd
        + (c_1ry * x_r1 - c_1fy * x_f1) * gad + (-c_1fy - c_1ry) * y_pd,
        # (2) sprung mass pitch
        I * thdd + (k_f * (p - b)**2 + k_r * b**2 + k_1fy * x_f1**2 + k_1ry * x_r1**2) * th
        + (k_f * (p - b) - k_r * b + k_1fy * x_f1 - k_1ry * x_r1) * y
        - k_f * (p - b) * y_f + k_r * b * y_r + (k_1ry * x_r1 - k_1fy * x_f1) * y_p
        + (-k_1fy * x_f1**2 - k_1ry * x_r1**2) * ga
        + (c_f * (p - b)**2 + c_r * b**2 + c_1fy * x_f1**2 + c_1ry * x_r1) * thd
        + (c_f * (p - b) - c_r * b + c_1fy * x_f1 - c_1ry * x_r1) * yd
        - c_f * (p - b) * y_fd + c_r * b * y_rd + (c_1ry * x_r1 - c_1fy * x_f1) * y_pd
        + (-c_1fy * x_f1**2 - c_1ry * x_r1**2) * gad,
        # (3) front unsprung hop
        m_f * y_fdd - k_f * y - k_f * (p - b) * th + (k_f + k_pf) * y_f
        - c_f * yd - c_f * (p - b) * thd + (c_f + c_pf) * y_fd,
        # (4) rear unsprung fore-aft
        m_r * x_rdd - F_xr,
        # (5) rear unsprung hop
        m_r * y_rdd + (k_pr + k_r) * y_r - k_r * y + k_r * b * th
        + (c_pr + c_r) * y_rd - c_r * yd + c_r * b * thd - F_yr,
        # (6) powertrain fore-aft
        m_p * x_pdd + (k_1fx + k_1rx) * x_p + (k_1rx * y_r1 - k_1fx * y_f1) * ga
        + (c_1fx + c_1rx) * x_pd + (c_1rx * y_r1 - c_1fx * y_f1) * gad - F_xsa,
        # (7) powertrain bounce
        m_p * y_pdd + (k_1fy + k_1ry) * y_p + (k_1fy * x_f1 - k_1ry * x_r1) * ga
        + (-k_1fy * x_f1 + k_1ry * x_r1) * th + (-k_1fy - k_1ry) * y
        + (c_1fy + c_1ry) * y_pd + (c_1fy * x_f1 - c_1ry * x_r1) * gad
        + (-c_1fy * x_f1 + c_1ry * x_r1) * thd + (-c_1fy - c_1ry) * yd - F_ysa,
        # (8) powertrain pitch
        I_p * gadd + (k_1fx * y_f1**2 + k_1fy * x_f1**2 + k_1rx * y_r1**2 + k_1ry * x_r1**2) * ga
        + (k_1rx * y_r1 - k_1fx * y_f1) * x_p + (k_1fy * x_f1 - k_1ry * x_r1) * y_p
        + (-k_1fy * x_f1 + k_1ry * x_r1) * y + (-k_1fy * x_f1**2 - k_1ry * x_r1**2) * th
        + (c_1fx * y_f1**2 + c_1fy * x_f1**2 + c_1rx * y_r1**2 + c_1ry * x_r1**2) * gad
        + (c_1rx * y_r1 - c_1fx * y_f1) * x_pd + (c_1fy * x_f1 - c_1ry * x_r1) * y_pd
        + (-c_1fy * x_f1 + c_1ry * x_r1) * yd + (-c_1fy * x_f1**2 - c_1ry * x_r1**2) * thd
        - (F_xsa * y_sa - F_ysa * x_sa),
    ]


@dataclass(frozen=True)
class Discrepancy:
    equation: int      # the paper's equation number
    dof: str           # the DOF whose equation it is
    coordinate: str    # the coordinate, rate or acceleration the coefficient multiplies
    kind: str          # "stiffness", "damping" or "mass"
    paper: str
    derived: str


def _to_paper(expr, subs):
    return sp.expand(expr.xreplace(subs))


def _derived():
    e = energies(TOPOLOGY)
    mats = matrices(e)
    syms = {s.name: s for s in e.params}
    subs = {syms[k]: v for k, v in PAPER_TO_DERIVED.items()}
    return e, mats, subs


def _swingarm_forces(e, subs):
    """Generalized forces of the swing arm's spring and damper on each DOF (paper symbols)."""
    (sa,) = [c for c in e.connectors if c.name == "swing arm"]
    tension = sa.k * sa.elongation + sa.c * rate(sa.elongation, e.coords)
    return [_to_paper(-tension * sp.diff(sa.elongation, qi), subs) for qi in e.coords.q]


def swingarm_checks() -> list:
    """(statement, holds) pairs: the derived swing-arm forces are the paper's F_xr ... F_ysa."""
    e, _, subs = _derived()
    Q = dict(zip(DOFS, _swingarm_forces(e, subs)))
    fxr, fyr, fxsa, fysa = Q["x_r"], Q["y_r"], Q["x_p"], Q["y_p"]
    zero = lambda v: sp.simplify(v) == 0  # noqa: E731
    return [
        ("F_xsa = -F_xr (force on the powertrain is the reaction of that on the rear unsprung mass)", zero(fxsa + fxr)),
        ("F_ysa = -F_yr", zero(fysa + fyr)),
        ("torque on the powertrain = F_xsa*y_sa - F_ysa*x_sa (Eq. 8)", zero(Q["gamma"] - (fxsa * y_sa - fysa * x_sa))),
        ("the swing arm acts on no other DOF", all(zero(Q[d]) for d in ("y", "theta", "y_f"))),
    ]


def compare() -> list:
    """Every coefficient where the printed Eqs. 1-8 differ from the derived EOM."""
    e, mats, subs = _derived()
    Q = _swingarm_forces(e, subs)
    forces = {F_xr: Q[3], F_yr: Q[4], F_xsa: Q[5], F_ysa: Q[6]}
    out = []
    for i, eq in enumerate(paper_equations()):
        eq = sp.expand(eq.xreplace(forces))
        for kind, mat, syms in (("mass", mats.M, qdd), ("damping", mats.C, qd), ("stiffness", mats.K, q)):
            for j, s in enumerate(syms):
                printed = sp.expand(sp.diff(eq, s))
                derived = _to_paper(mat[i, j], subs)
                if sp.simplify(printed - derived) != 0:
                    out.append(Discrepancy(i + 1, DOFS[i], s.name, kind,
                                           str(sp.factor_terms(printed)), str(sp.factor_terms(derived))))
    return out


# Each erratum the comparison finds, with its reasoning. A test pins this list: a new
# discrepancy (in the transcription or the derivation) fails the suite.
KNOWN_ERRATA = {
    (2, "theta_dot"): (
        "Eq. 2, coefficient of the sprung pitch rate: printed c_1ry*x_r1, derived c_1ry*x_r1**2. "
        "The rear isolator's vertical damper at lever arm x_r1 resists pitch with c_1ry*x_r1**2, "
        "as its spring does with k_1ry*x_r1**2 in the same equation and as the front isolator's "
        "damper does with c_1fy*x_f1**2; the printed term is not even dimensionally consistent "
        "with its neighbours (N*s, not N*m*s). A typo: the exponent was dropped."),
}

OTHER_NOTES = (
    "Eq. 9 calls its input matrices (K and C with an accent) 8×1, while Eq. 11 calls the same "
    "K-hat and C-hat 8×2: with the front and the rear tyre as inputs they are 8×2 (isoride's "
    "Khat, Chat), or 8×1 only after the wheelbase filter of Eq. 12 folds the two columns.",
)

INPUT_NOTE = ("Eqs. 1-8 are printed homogeneous (= 0): the road input through the tyres, "
              "k_pf*u_f + c_pf*du_f/dt and k_pr*u_r + c_pr*du_r/dt, enters through K-hat and "
              "C-hat of Eqs. 9 and 11 instead, and is not compared here.")


def report_markdown() -> str:
    found = compare()
    lines = ["# The paper's Eqs. 1–8 against the derived equations of motion", "",
             "Made by `isoride check-paper`. The derivation (Lagrange's equations from",
             "T, V, D; see `generated/paper_iso2.md`) is compared with Eqs. 1–8 transcribed as printed",
             "(`derive/paper.py`), coefficient by coefficient for mass, damping and stiffness, with",
             "the paper's magnitudes mapped onto signed positions: front isolator at (x_f1, y_f1),",
             "rear isolator at (−x_r1, −y_r1), swing-arm pivot at (−x_sa, −y_sa) from the powertrain CoM.",
             "", "## Swing-arm forces", ""]
    for text, ok in swingarm_checks():
        lines.append(f"- {'holds' if ok else 'FAILS'}: {text}")
    lines += ["", "## Errata", ""]
    if not found:
        lines.append("None: every coefficient agrees.")
    for d in found:
        lines += [f"### Eq. {d.equation}, {d.kind} coefficient of `{d.coordinate}`", "",
                  f"- printed: `{d.paper}`", f"- derived: `{d.derived}`", ""]
        reason = KNOWN_ERRATA.get((d.equation, d.coordinate))
        lines.append(reason if reason else "Not yet explained.")
        lines.append("")
    lines += ["## Other printed inconsistencies (outside the coefficients)", ""]
    lines += [f"- {note}" for note in OTHER_NOTES]
    lines += ["", "## Not compared", "", INPUT_NOTE, ""]
    return "\n".join(lines)


def as_json() -> dict:
    return {"topology": TOPOLOGY.name,
            "swingarm": [{"statement": t, "holds": bool(ok)} for t, ok in swingarm_checks()],
            "discrepancies": [asdict(d) | {"erratum": KNOWN_ERRATA.get((d.equation, d.coordinate), "")}
                              for d in compare()],
            "note": INPUT_NOTE}
