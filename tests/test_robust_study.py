"""Robust layout studies: mean + k sigma and the constraints' worst margins and probabilities
against direct computations on the same scattered sets, common random numbers across batches,
the pooled batch against one in-process batch, the exact gradients of the statistics; the
hypervolume record against hand computations, the stall stop, and the config errors."""
import json
import textwrap
import tomllib

import numpy as np
import pytest

import isoride
from isoride.core.errors import ConfigError, InputError
from isoride.studies.distributed import Pool
from isoride.studies.optimize import (REFERENCE_MARGIN, HypervolumeRecord, evaluate_designs, hypervolume,
                                      optimize)
from isoride.studies.pareto import pareto_files
from isoride.studies.robust import robust, scattered_parameters
from isoride.studies.study import load_study, parse_study

# The statistics are sums of at most 64 terms taken in another order than the direct ones: they
# agree to within 64 roundings of the largest term, far inside this.
RTOL = 1e-12

STUDY = """
[variables]
iso1_ky = ["0.5x", "2x"]
iso2_x = ["-400 mm", "-250 mm"]
[[objectives]]
quantity = "powertrain_hz"
[[objectives]]
quantity = "mode_hz"
mode = 3
sense = "max"
[[constraints]]
quantity = "handling"
max = "1.6e-6 m/N"
[[constraints]]
quantity = "powertrain_hz"
which = "min"
min = "{min_hz}"
probability = 0.75
[scatter]
iso1_ky = "30 %"
iso2_x = "4 mm"
m = "0"
[robust]
samples = 16
k = 2.5
seed = 3
[optimizer]
population = 8
generations = 2
"""


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def study_of(model, text=STUDY, source="s.toml", **fmt):
    return parse_study(tomllib.loads(textwrap.dedent(text).format(**{"min_hz": "5 Hz", **fmt})), model, source)


def designs(study, n, seed=0):
    lo, hi = study.bounds()
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, study.n_var))


def direct_sets(study, x):
    """(samples, P) scattered sets of design ``x``, built from the spec's tolerances one by one."""
    model = study.model
    p = study.params(x[None])[0]
    chosen = scattered_parameters(model, study.scatter)
    Z = study.robust.draws
    P = np.tile(p, (Z.shape[0], 1))
    for s, (j, par, how, three_sigma, _) in enumerate(chosen):
        sigma = three_sigma / 3 * (abs(p[j]) if how == "relative" else 1.0)
        P[:, j] = p[j] + Z[:, s] * sigma
    return P


# --------------------------------------------------------------------------- the statistics

def test_mean_plus_k_sigma_worst_margin_and_probability_against_direct_sums(kaul):
    study = study_of(kaul)
    r = study.robust
    assert (r.samples, r.k, r.method, r.seed) == (16, 2.5, "sobol", 3) and "m" not in r.parameters
    X = designs(study, 3)
    e = study.evaluate(X)
    assert e.objectives.shape == (3, 2) and e.margins.shape == (3, 2)
    hz, mode3, handling, low_hz = study.quantities
    for b, x in enumerate(X):
        P = direct_sets(study, x)
        f1, f2 = hz.values(kaul, P), mode3.values(kaul, P)
        np.testing.assert_allclose(e.objectives[b], [np.mean(f1) + 2.5 * np.std(f1, ddof=1),
                                                     np.mean(f2) - 2.5 * np.std(f2, ddof=1)], rtol=RTOL)
        worst = np.min(1.6e-6 - handling.values(kaul, P))
        np.testing.assert_allclose(e.margins[b, 0], worst, rtol=RTOL)
        met = np.count_nonzero(low_hz.values(kaul, P) >= 5.0)
        assert e.margins[b, 1] == met / 16 - 0.75                       # a count: exact


def test_at_the_baseline_the_statistics_are_isoride_robusts(kaul):
    """isoride robust draws the same sets for the same scatter, seed, method and count."""
    study = study_of(kaul)
    with Pool(local="process") as pool, pytest.warns(UserWarning, match="cannot fit the sensitivities"):
        mc = robust(kaul, 16, study=study, seed=3, method="sobol", pool=pool)
    e = study.evaluate(study.start()[None])
    np.testing.assert_allclose(e.objectives[0], mc.mean[:2] + np.array([2.5, -2.5]) * mc.std[:2], rtol=RTOL)
    np.testing.assert_allclose(e.margins[0, 1], mc.p_met[3] - 0.75, rtol=0, atol=1e-15)


def test_a_probability_splits_the_sets_by_count(kaul):
    """A bound at a design's median set: the share met is the count met, half of the sets."""
    study = study_of(kaul)
    x = study.start()
    values = study.quantities[3].values(kaul, direct_sets(study, x))
    median = float(np.sort(values)[7:9].mean())
    split = study_of(kaul, min_hz=f"{median!r} Hz")
    assert split.evaluate(x[None]).margins[0, 1] == np.count_nonzero(values >= median) / 16 - 0.75 == -0.25


# --------------------------------------------------------------------------- common random numbers

def test_common_random_numbers_across_designs_batches_and_rebuilds(kaul):
    study = study_of(kaul)
    x, y, z = designs(study, 3, seed=1)
    one = study.evaluate(np.array([x, x, y]))
    np.testing.assert_array_equal(one.objectives[0], one.objectives[1])
    np.testing.assert_array_equal(one.margins[0], one.margins[1])
    later = study.evaluate(np.array([z, y, x, z]))              # another generation: x elsewhere in it
    np.testing.assert_array_equal(later.objectives[2], one.objectives[0])
    np.testing.assert_array_equal(later.margins[1], one.margins[2])
    # a worker rebuilds the study from its document: the same draws
    np.testing.assert_array_equal(study_of(kaul).robust.draws, study.robust.draws)
    assert not np.array_equal(study_of(kaul, STUDY.replace("seed = 3", "seed = 4")).robust.draws,
                              study.robust.draws)


def test_pooled_sets_equal_one_in_process_batch(kaul):
    pytest.importorskip("dask.distributed", reason="the distributed extra is not installed")
    study = study_of(kaul)
    X = designs(study, 5, seed=2)
    whole = study.evaluate(X)
    assert study.evaluation_sets(X).shape == (5 * 16, len(kaul.parameter_names))
    # chunks of 7 sets cut across designs: the statistics are taken after the sets come back
    with Pool(local="dask", workers=2, chunk=7) as pool:
        F, G = evaluate_designs(study, pool, X)
        assert pool.where.startswith("a local Dask cluster")
    np.testing.assert_allclose(F, whole.objectives, rtol=RTOL, atol=0)
    np.testing.assert_allclose(G, whole.margins, rtol=RTOL, atol=1e-12 * 1.6e-6)


# --------------------------------------------------------------------------- gradients

GRADIENT_STUDY = """
[variables]
iso1_ky = ["0.5x", "2x"]
iso2_x = ["-400 mm", "-250 mm"]
[[objectives]]
quantity = "powertrain_hz"
[[constraints]]
quantity = "handling"
max = "1.6e-6 m/N"
[scatter]
iso1_ky = "30 %"
[robust]
samples = 8
"""


def test_the_statistics_exact_gradients_against_central_differences(kaul):
    study = study_of(kaul, GRADIENT_STUDY)
    assert study.smooth
    x0 = study.start() + np.array([0.05, 0.01])
    f, df, g, dg = study.gradients(x0)
    e0 = study.evaluate(x0[None])
    np.testing.assert_allclose(f, e0.objectives[0], rtol=1e-9)
    np.testing.assert_allclose(g, e0.margins[0], rtol=1e-9)
    h = 1e-4
    X = np.concatenate([x0 + d * np.eye(2) for d in (h, -h, h / 2, -h / 2)])
    e = study.evaluate(X)
    for value, grad in ((e.objectives[:, 0], df[0]), (e.margins[:, 0], dg[0])):
        col = value.reshape(4, 2)
        # central differences at h and h/2, Richardson-extrapolated (truncation O(h^4)), as
        # tests/test_optimize.py holds each quantity's own gradient
        fd = (4 * (col[2] - col[3]) / h - (col[0] - col[1]) / (2 * h)) / 3
        np.testing.assert_allclose(grad, fd, rtol=2e-5, atol=2e-6 * np.abs(fd).max())
    # a probability has no gradient: no polish
    with_p = study_of(kaul, GRADIENT_STUDY.replace('max = "1.6e-6 m/N"', 'max = "1.6e-6 m/N"\nprobability = 0.9'))
    assert not with_p.smooth
    with pytest.raises(InputError, match="a probability constraint has no gradient"):
        with_p.gradients(x0)


# --------------------------------------------------------------------------- hypervolume

def test_hypervolume_against_hand_computations():
    # three steps under (4, 4): 3 x 1 + 2 x 1 + 1 x 1
    assert hypervolume([[1, 3], [2, 2], [3, 1]], [4, 4]) == pytest.approx(6.0, rel=1e-15)
    # a dominated point, a point beyond the reference and one on its edge add nothing
    assert hypervolume([[1, 3], [2, 2], [3, 1], [3, 3], [5, 0], [0, 4]], [4, 4]) == pytest.approx(6.0, rel=1e-15)
    # two boxes of 4 and 2 overlapping in a unit cube
    assert hypervolume([[0, 0, 1], [1, 1, 0]], [2, 2, 2]) == pytest.approx(5.0, rel=1e-15)
    assert hypervolume([[0.5], [0.25]], [1.0]) == 0.75 and hypervolume(np.zeros((0, 2)), [1, 1]) == 0.0


def test_the_record_fixes_its_frame_at_the_first_feasible_front():
    rec = HypervolumeRecord(2)
    assert rec.add(np.zeros((0, 2))) is None                    # nothing feasible yet
    # the first feasible front, (10, 3) and (20, 1), spans 0 to 1: (0, 1) and (1, 0) under (1.1, 1.1)
    first = rec.add([[10.0, 3.0], [20.0, 1.0]])
    assert first == pytest.approx(1.0 * 0.1 + 0.1 * 1.1, rel=1e-14)
    # a later front adds (15, 2) -> (0.5, 0.5): the box 0.5 x 0.5 more
    assert rec.add([[10.0, 3.0], [15.0, 2.0], [20.0, 1.0]]) == pytest.approx(first + 0.25, rel=1e-14)
    ref = rec.reference(["N", "m/s^2"])
    assert ref["generation"] == 2 and list(ref["offset"]) == [10.0, 1.0] and list(ref["span"]) == [10.0, 2.0]
    assert list(ref["point"]) == [1 + REFERENCE_MARGIN] * 2
    # a single design (or a tie) is scaled by its magnitude
    tied = HypervolumeRecord(2)
    assert tied.add([[4.0, -2.0]]) == pytest.approx(1.1**2, rel=1e-14)
    assert list(tied.span) == [4.0, 2.0]


def test_stalled_means_no_relative_growth_beyond_a_millionth():
    rec = HypervolumeRecord(1)
    rec.values = [None, 0.2, 0.3, 0.3 * (1 + 0.9e-6), 0.3 * (1 + 0.99e-6)]
    assert rec.stalled(2) and not rec.stalled(3)                 # 0.3 -> 0.3 (1 + 0.99e-6); 0.2 -> ...
    assert not rec.stalled(4) and not rec.stalled(5)             # from None; not that many generations
    rec.values.append(0.3 * (1 + 2.1e-6))                       # 1.1e-6 more than the last
    assert not rec.stalled(1) and not rec.stalled(2)
    rec.values.append(rec.values[-1])
    assert rec.stalled(1) and not rec.stalled(3)


FLAT = """
[variables]
iso1_x = ["250 mm", "400 mm"]
[[objectives]]
quantity = "ratio"
of = ["iso1_ky", "iso1_kx"]
[[objectives]]
quantity = "ratio"
of = ["iso2_ky", "iso2_kx"]
sense = "max"
[optimizer]
population = 4
generations = 20
stall_generations = 3
seed = 2
"""
ONE = """
[variables]
iso1_x = ["250 mm", "400 mm"]
iso1_kx = ["0.5x", "2x"]
[[objectives]]
quantity = "handling"
[optimizer]
population = 6
generations = 4
seed = 2
"""


def config_text():
    from isoride.core.config import resolve_model_path

    return resolve_model_path("kaul2019").read_text(encoding="utf-8")


def test_a_flat_front_stops_after_the_stall_generations_and_says_so(kaul):
    """Objectives that no variable moves: the front is one point from the first generation on,
    so the hypervolume never grows and the run stops after 1 + 3 generations."""
    study = study_of(kaul, FLAT)
    with Pool(local="process") as pool:
        result = optimize(study, pool, quiet=True)
    assert len(result.hypervolume) == len(result.history) == 4 and result.evaluations == 16
    assert result.hypervolume == [pytest.approx(1.1**2, rel=1e-14)] * 4
    assert result.stopped.startswith("stopped after generation 4 of 20: the hypervolume grew by no more than "
                                      "a relative 1e-06 over the last 3 generations")
    # one objective, differential evolution: the hypervolume of its best so far, which never worsens
    with Pool(local="process") as pool:
        de = optimize(study_of(kaul, ONE), pool, quiet=True)
    hv, best = np.array(de.hypervolume), np.array([h["best"] for h in de.history])
    assert len(hv) == len(best) == 4 and np.all(np.diff(hv) >= 0) and de.stopped is None
    np.testing.assert_allclose(hv, 1 + REFERENCE_MARGIN - (best - best[0]) / abs(best[0]), rtol=1e-12)

    pytest.importorskip("matplotlib")
    files = pareto_files(study, result, config_text(), study.evaluate(study.start()[None]),
                         {"seconds": 1.0, "where": "this process"})
    doc = json.loads(files["pareto.json"])
    assert doc["hypervolume"] == pytest.approx(result.hypervolume, rel=1e-15) and doc["units"]["hypervolume"] == "1"
    assert doc["hypervolume_reference"]["generation"] == 1 and doc["stopped"] == result.stopped
    assert result.stopped in doc["notes"] and doc["robust"] is None
    page = " ".join(files["index.html"].split())
    assert 'alt="Hypervolume per generation"' in page and result.stopped in page


def test_the_run_records_a_robust_studys_statistics(kaul):
    study = study_of(kaul)
    with Pool(local="process", chunk=40) as pool:
        result = optimize(study, pool, quiet=True)
    assert result.sets_per_design == 16 and len(result.hypervolume) == 2
    files = pareto_files(study, result, config_text(), study.evaluate(study.start()[None]), {"seconds": 1.0},
                         html=False)
    doc = json.loads(files["pareto.json"])
    assert doc["robust"]["samples"] == 16 and doc["robust"]["objectives"] == ["mean + 2.5 sigma", "mean - 2.5 sigma"]
    assert [c.get("probability") for c in doc["constraints"]] == [None, 0.75]
    assert [c["margin_unit"] for c in doc["constraints"]] == ["m/N", "1"]
    header = files["pareto.csv"].splitlines()[0]
    assert "mean + 2.5 sigma of max powertrain mode frequency (Hz)" in header
    assert "worst margin: rear-axle fore-aft compliance (m/N)" in header
    assert "probability margin: min powertrain mode frequency (1)" in header


def test_the_shipped_robust_study(kaul):
    study = load_study("kaul2019-isolators-robust", kaul)
    nominal = load_study("kaul2019-isolators", kaul)
    assert study.robust.samples == 32 and [c.probability for c in study.constraints] == [None, None, 0.95]
    assert [v.name for v in study.variables] == [v.name for v in nominal.variables]
    assert study.quantities == nominal.quantities


# --------------------------------------------------------------------------- config errors

BASE = """
[variables]
iso1_ky = ["0.5x", "2x"]
[[objectives]]
quantity = "handling"
[[constraints]]
quantity = "powertrain_hz"
max = "30 Hz"
"""


@pytest.mark.parametrize("extra, key, words", [
    ("[robust]\nsamples = 1\n", "robust.samples", "a whole number from 2 to 100000"),
    ("[robust]\nsamples = 8.0\n", "robust.samples", "a whole number"),
    ("[robust]\nsample = 8\n", "robust.sample", "unknown key; allowed: samples, k, method, seed"),
    ("[robust]\nk = -1\n", "robust.k", "0 or more"),
    ("[robust]\nk = \"3\"\n", "robust.k", "a number of sigmas"),
    ("[robust]\nmethod = \"halton\"\n", "robust.method", "one of 'sobol', 'lhs'"),
    ("[robust]\nseed = -1\n", "robust.seed", "a whole number"),
    ("robust = 3\n", "robust", "expected a table"),
    ("[robust]\n[scatter]\niso9_ky = \"20 %\"\n", "scatter.iso9_ky", "unknown parameter 'iso9_ky'"),
    ("[scatter]\niso1_ky = \"20 N\"\n", "scatter.iso1_ky", "cannot read '20 N'"),
    ("[optimizer]\nstall_generations = 0\n", "optimizer.stall_generations", "at least 1"),
    ("[robust]\n[scater]\n", "scater", "unknown table"),
    ("[robust]\nsamples = 8\n[scatter]\niso1_ky = \"500 %\"\n", "scatter.iso1_ky",
     "500 % at three sigma: the lowest of the 8 draws scales iso1_ky by -1.05, to zero or below, for every design"),
    ("[robust]\nsamples = 8\n[scatter]\np = \"500 %\"\n", "scatter.p", "scales p by .*, to zero or below"),
    ("[robust]\nsamples = 8\n[scatter]\niso1_cx = \"500 %\"\n", "scatter.iso1_cx", "scales iso1_cx by .*, below zero"),
    # absolute: at the lowest value a design gives it (it stopped the optimiser at a design there)
    ("[robust]\nsamples = 8\n[scatter]\niso1_ky = \"500 kN/m\"\n", "scatter.iso1_ky",
     "500000 N/m at three sigma: the lowest of the 8 draws takes iso1_ky from variables.iso1_ky's lower bound, "
     ".* N/m, to -.* N/m; narrow it .* or raise the bound"),
    ("[robust]\nsamples = 8\n[scatter]\niso2_ky = \"5000 kN/m\"\n", "scatter.iso2_ky",
     "takes iso2_ky from the config's value, .* N/m, to -.* N/m; narrow it \\(below .* N/m with these draws\\)$"),
])
def test_a_bad_table_names_the_file_and_the_key(kaul, tmp_path, extra, key, words):
    path = tmp_path / "robust.toml"
    path.write_text(extra + BASE if extra.startswith("robust =") else BASE + extra, encoding="utf-8")
    with pytest.raises(ConfigError, match=f"robust.toml: {key}: .*{words}") as info:
        load_study(path, kaul)
    assert info.value.key == key


def test_an_absolute_scatter_is_checked_where_the_sets_are_drawn(kaul, tmp_path):
    """In a study the lowest design is the variable's lower bound; `isoride robust --study` draws
    about the config alone (design=False), so the same scatter, harmless at the config's value, is
    not refused there for a bound no set is drawn at (it was)."""
    from isoride.studies.study import parse_study

    data = {"variables": {"iso1_ky": ["0.5x", "2x"]}, "objectives": [{"quantity": "handling"}],
            "robust": {"samples": 8}, "scatter": {"iso1_ky": "400 kN/m"}}
    with pytest.raises(ConfigError, match=r"scatter\.iso1_ky: .* from variables\.iso1_ky's lower bound"):
        parse_study(data, kaul, "s.toml")
    assert parse_study(data, kaul, "s.toml", design=False).robust.samples == 8


@pytest.mark.parametrize("value, with_robust, words", [
    ("1.5", True, "a probability between 0 and 1"),
    ("0", True, "a probability between 0 and 1"),
    ("\"99 %\"", True, "a probability between 0 and 1"),
    ("0.9", False, "needs a \\[robust\\] table"),
])
def test_a_bad_probability_names_the_file_and_the_key(kaul, tmp_path, value, with_robust, words):
    path = tmp_path / "p.toml"
    path.write_text(BASE + f"probability = {value}\n" + ("[robust]\n" if with_robust else ""), encoding="utf-8")
    with pytest.raises(ConfigError, match=f"p.toml: constraints\\[0\\].probability: .*{words}"):
        load_study(path, kaul)


def test_robust_with_nothing_scattering_is_refused(kaul, tmp_path):
    held = "".join(f'{n} = "0"\n' for n in kaul.parameter_names)
    path = tmp_path / "held.toml"
    path.write_text(BASE + "[robust]\n[scatter]\n" + held, encoding="utf-8")
    with pytest.raises(ConfigError, match="held.toml: scatter: nothing scatters"):
        load_study(path, kaul)
