"""Optimisers: exact gradients of every smooth quantity against central differences of the
batched evaluation; the Pareto filter against brute force; NSGA-II and differential evolution
seeded and deterministic; the polish against SciPy's finite differences; the CLI's outputs."""
import json
import subprocess
import sys

import numpy as np
import pytest

import isoride
from isoride.studies.distributed import Pool
from isoride.studies.optimize import optimize, pareto_mask, polish
from isoride.studies.study import parse_study

SRC = "s.toml"
VARS = {"iso1_ky": ["0.5x", "2x"], "iso2_x": ["-400 mm", "-250 mm"], "iso1_angle": ["-10 deg", "10 deg"],
        "iso1_cx = iso2_cx": {}, "p": ["1.3 m", "1.5 m"]}
QUANTITIES = [
    {"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 200},
    {"quantity": "rms_acc", "dof": "gamma", "speed": "15 m/s", "road": "C", "points": 200},
    {"quantity": "rms_acc", "dof": "y", "speed": "25 m/s", "road": "A", "points": 200},
    {"quantity": "handling", "direction": "fore-aft"},
    {"quantity": "handling", "direction": "vertical"},
    {"quantity": "mode_hz", "mode": 2, "max": 100},
    {"quantity": "powertrain_hz", "which": "max", "max": 100},
    {"quantity": "band_clearance", "band": ["5 Hz", "9 Hz"], "min": 0},
    {"quantity": "ratio", "of": ["iso1_ky", "iso1_kx"], "max": 100},
]


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


@pytest.mark.parametrize("q", QUANTITIES, ids=lambda q: q["quantity"] + "-" + str(q.get("dof", q.get("direction", ""))))
def test_exact_gradient_against_central_differences(kaul, q):
    as_constraint = "min" in q or "max" in q
    table = {"variables": VARS, "objectives": [{"quantity": "handling"}] if as_constraint else [q],
             "constraints": [q] if as_constraint else []}
    s = parse_study(table, kaul, SRC)
    x0 = s.start() + np.array([0.05, -0.01, 0.02, 0.1, 0.02])       # off the config's values
    f, df, g, dg = s.gradients(x0)
    value, grad = (g[0], dg[0]) if as_constraint else (f[0], df[0])
    e0 = s.evaluate(x0[None])
    assert value == pytest.approx((e0.margins if as_constraint else e0.objectives)[0, 0], rel=1e-9)
    h = 1e-4        # search units (log10 for positive kinds); small modes carry rounding of the large ones
    X = np.concatenate([x0 + d * np.eye(5) for d in (h, -h, h / 2, -h / 2)])
    e = s.evaluate(X)
    col = (e.margins if as_constraint else e.objectives)[:, 0].reshape(4, 5)
    # central differences at h and h/2, Richardson-extrapolated: truncation O(h^4) (at O(h^2)
    # it reached 16 % of the tolerance for seat_av and the powertrain modes), rounding 3x one's
    fd = (4 * (col[2] - col[3]) / h - (col[0] - col[1]) / (2 * h)) / 3
    np.testing.assert_allclose(grad, fd, rtol=2e-5, atol=2e-6 * np.abs(fd).max())
    assert np.abs(grad).max() > 0


def test_pareto_mask_against_brute_force():
    rng = np.random.default_rng(0)
    F = np.round(rng.random((60, 3)), 1)                  # ties and duplicates on purpose
    keep = pareto_mask(F)
    for i in range(len(F)):
        dominated = any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in range(len(F)))
        duplicate = any(np.all(F[j] == F[i]) for j in range(i))
        assert keep[i] == (not dominated and not duplicate)


STUDY2 = {"variables": {"iso1_ky": ["0.5x", "2x"], "iso2_ky": ["0.5x", "2x"], "iso1_x": ["250 mm", "400 mm"]},
          "objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 120},
                         {"quantity": "handling"}],
          "constraints": [{"quantity": "powertrain_hz", "which": "max", "max": "30 Hz"}],
          "optimizer": {"population": 12, "generations": 4, "seed": 5, "chunk": 5}}


@pytest.mark.slow
def test_nsga2_seeded_deterministic_and_non_dominated(kaul):
    s = parse_study(STUDY2, kaul, SRC)
    with Pool(local="process", chunk=5) as pool:
        a = optimize(s, pool, quiet=True)
        b = optimize(s, pool, quiet=True)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.objectives, b.objectives)
    assert len(a.history) == 4 and a.history[-1]["evaluations"] == a.evaluations
    assert 12 * 3 < a.evaluations <= 12 * 4                # one population per generation
    # every reported design is feasible, non-dominated, and its values are what evaluate says
    assert np.all(a.margins >= 0) and a.feasible.all()
    assert pareto_mask(a.objectives).all()
    np.testing.assert_allclose(s.evaluate(a.X).objectives, a.objectives, rtol=1e-12)
    # a different seed explores differently
    s2 = parse_study({**STUDY2, "optimizer": {**STUDY2["optimizer"], "seed": 6}}, kaul, SRC)
    with Pool(local="process", chunk=5) as pool:
        c = optimize(s2, pool, quiet=True)
    assert not (c.X.shape == a.X.shape and np.array_equal(c.X, a.X))


STUDY1 = {"variables": {"iso1_ky": ["0.5x", "2x"], "iso2_ky": ["0.5x", "2x"]},
          "objectives": [{"quantity": "rms_acc", "dof": "gamma", "speed": "20 m/s", "road": "B", "points": 150}],
          "constraints": [{"quantity": "powertrain_hz", "which": "min", "min": "1.2 Hz"}],
          "optimizer": {"population": 10, "generations": 4, "seed": 3}}


@pytest.mark.slow
def test_differential_evolution_then_polish(kaul):
    s = parse_study(STUDY1, kaul, SRC)
    with Pool(local="process") as pool:
        a = optimize(s, pool, quiet=True)
        b = optimize(s, pool, quiet=True)
    np.testing.assert_array_equal(a.X, b.X)
    assert a.method == "de" and a.X.shape == (1, 2) and a.feasible.all()
    p = a.polish
    assert p["exact_gradients"] and p["end"] <= p["start"] + 1e-15
    assert a.objectives[0, 0] <= s.evaluate(s.start()[None]).objectives[0, 0]


def test_a_polish_ending_on_a_constraint_keeps_the_design_feasible(kaul):
    """The shipped study with its frame-force objective alone: SLSQP ends on the handling
    constraint, which it meets only to its tolerance (the compliance 1.2e-16 m/N over the limit).
    The polished design is drawn back inside along its way from the start: it meets every
    constraint, better than the start (it was refused: "none of the 112 designs meets every
    constraint at once", nothing written)."""
    from isoride.core.config import read_toml, resolve_path

    raw = read_toml(resolve_path("kaul2019-isolators", "study"))
    raw = {**raw, "objectives": [o for o in raw["objectives"] if o["quantity"] == "frame_force"],
           "optimizer": {"population": 16, "generations": 6, "seed": 1}}
    s = parse_study(raw, kaul, "one.toml")
    r = optimize(s, None, quiet=True)
    assert r.method == "de" and r.feasible.all() and np.all(r.margins >= 0)
    assert r.polish["accepted"] and r.polish["end"] < r.polish["start"]
    np.testing.assert_allclose(r.objectives[0, 0], r.polish["end"], rtol=1e-12)


@pytest.mark.slow
def test_polish_exact_against_finite_differences(kaul):
    """SLSQP with exact gradients reaches the finite-difference run's optimum (or better)."""
    table = {**STUDY1, "constraints": []}
    s = parse_study(table, kaul, SRC)
    x0 = s.start()
    xe, re_ = polish(s, x0, exact=True)
    xf, rf = polish(s, x0, exact=False)
    assert re_["end"] <= rf["end"] * (1 + 1e-6)
    assert re_["end"] < re_["start"]
    lo, hi = s.bounds()
    # at the optimum the gradient vanishes in every direction that is not held by a bound
    _, df, _, _ = s.gradients(xe)
    free = (xe > lo + 1e-6) & (xe < hi - 1e-6)
    assert np.all(np.abs(df[0][free]) * (hi - lo)[free] < 1e-4 * re_["end"])


@pytest.mark.slow
def test_cli_writes_the_pareto_set_and_configs(tmp_path):
    study = tmp_path / "study.toml"
    study.write_text("""
[variables]
iso1_ky = ["0.5x", "2x"]
iso1_x = ["250 mm", "400 mm"]
[[objectives]]
quantity = "seat_av"
speed = "20 m/s"
road = "B"
points = 100
[[objectives]]
quantity = "handling"
[optimizer]
population = 8
generations = 2
seed = 2
""")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "isoride", "optimize", "kaul2019", "--study", str(study),
                        "--out", str(out), "--json", "--no-html"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert r.stderr.count("\r") == 0                       # no progress bar under --json
    assert {"pareto.csv", "pareto.json"} <= {p.name for p in out.iterdir()}
    for name, k in doc["chosen"].items():
        model = isoride.load(out / name)                     # a config as it is
        d = doc["designs"][k - 1]
        # the config keeps 6 digits of 250-400 mm (5e-4 mm), the JSON no fewer: abs is 10x both
        assert model.config.values["iso1_x"] == pytest.approx(d["variables"]["iso1_x"] * 1e-3, rel=0, abs=1e-5)
        assert "[optimized]" in (out / name).read_text()
        assert "[paper]" in (out / name).read_text()        # the baseline's comments kept
    bad = tmp_path / "bad.toml"
    bad.write_text('[variables]\niso9_x = ["1 mm", "2 mm"]\n[[objectives]]\nquantity = "handling"\n')
    r = subprocess.run([sys.executable, "-m", "isoride", "optimize", "kaul2019", "--study", str(bad),
                        "--out", str(tmp_path / "o2")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "variables.iso9_x" in r.stderr


def test_a_design_that_leaves_a_motion_free_is_a_design_not_an_error(tmp_path):
    """A study may reach a design nothing restrains in some motion (a swing arm at 90 degrees):
    the optimiser gets its numbers (a 0 Hz mode) and the page draws it; refusing it as a caller's
    params= is would stop the run (it did, after the run, when the page was drawn)."""
    study = tmp_path / "free.toml"
    study.write_text('[variables]\nalpha_sa = ["3.8 deg", "90 deg"]\n[[objectives]]\nquantity = "mode_hz"\n'
                     'mode = 1\n[optimizer]\npopulation = 12\ngenerations = 4\nseed = 1\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "isoride", "optimize", "kaul2019", "--study", str(study),
                        "--out", str(out), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert (out / "index.html").is_file()
    assert min(d["objectives"]["mode 1 frequency"] for d in doc["designs"]) < 0.01    # the free design, kept


def test_the_progress_bar_draws_only_on_a_terminal(monkeypatch):
    """The optimiser's bar (generations, designs/s, best so far) on a terminal; nothing into a
    pipe or when quiet."""
    pytest.importorskip("tqdm")
    import io

    from isoride.studies.optimize import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for stream, quiet, drawn in ((Terminal(), False, True), (Terminal(), True, False), (io.StringIO(), False, False)):
        monkeypatch.setattr("sys.stderr", stream)
        bar = Progress(5, "nsga2 demo", quiet)
        bar.update(40, 1.25)
        bar.close()
        assert ("nsga2 demo" in stream.getvalue()) == drawn, stream.getvalue()
