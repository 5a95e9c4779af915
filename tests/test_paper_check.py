"""The derived EOM against the paper's Eqs. 1-8 as printed: the errata list is pinned."""
import json

from conftest import ISORIDE, ROOT, run
from isoride.derive import paper


def test_errata_are_exactly_the_known_ones():
    found = {(d.equation, d.coordinate) for d in paper.compare()}
    assert found == set(paper.KNOWN_ERRATA)


def test_the_one_erratum_is_the_dropped_square_in_eq2():
    (d,) = paper.compare()
    assert (d.equation, d.dof, d.kind) == (2, "theta", "damping")
    assert "c_1ry*x_r1**2" in d.derived and "c_1ry*x_r1 " in d.paper + " "


def test_transcription_would_expose_a_changed_term():
    """The comparison can fail: a sign flipped in the transcription shows up as a discrepancy."""
    eqs = paper.paper_equations()
    flipped = eqs[0].subs(paper.k_f * paper.y_f, -paper.k_f * paper.y_f)
    assert flipped != eqs[0]
    original = paper.paper_equations
    try:
        paper.paper_equations = lambda: [flipped, *eqs[1:]]
        found = {(d.equation, d.coordinate) for d in paper.compare()}
    finally:
        paper.paper_equations = original
    assert (1, "y_f") in found


def test_swingarm_forces_are_action_and_reaction_with_eq8_torque():
    checks = paper.swingarm_checks()
    assert len(checks) == 4 and all(ok for _, ok in checks)


def test_cli_json_lists_each_discrepancy():
    r = run([*ISORIDE, "check-paper", "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    (d,) = out["discrepancies"]
    assert d["equation"] == 2 and d["coordinate"] == "theta_dot" and "x_r1**2" in d["derived"]
    assert d["erratum"]


def test_docs_page_is_current():
    assert (ROOT / "docs" / "paper-check.md").read_text() == paper.report_markdown()
