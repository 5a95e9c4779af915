"""Tolerances: the Monte Carlo over production scatter against closed forms on a one-DOF mount,
chunks on a Dask pool against one batch, the variance shares of an exactly linear quantity,
the default scatter of the spec, the [scatter] table and the command line."""
import json
import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import norm

import isoride
from conftest import cli
from isoride.core.errors import ConfigError, InputError
from isoride.core.spec import KINDS
from isoride.core.specdoc import scatter_text
from isoride.studies.distributed import Pool
from isoride.studies.robust import QUANTILES, load_robust_study, read_scatter, robust, scattered_parameters
from isoride.studies.study import Constraint, Objective, Study, load_study

# Sampling errors are bounded by this many standard errors of plain Monte Carlo: a Sobol or
# Latin-hypercube estimate of a smooth one-dimensional statistic is far closer than that.
MARGIN = 10


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


@pytest.fixture
def here_pool():
    """This process as the pool: chunks run where the test runs."""
    with Pool(local="process") as pool:
        yield pool


def held_but(model, *names):
    """A scatter that holds every parameter but ``names`` at its value."""
    return {n: "0" for n in model.parameter_names if n not in names}


# --------------------------------------------------------------------------- the spec's default

def test_the_spec_states_each_kinds_production_scatter(kaul):
    want = {"stiffness": ("relative", 0.15), "damping": ("relative", 0.15), "mass": ("relative", 0.02),
            "inertia": ("relative", 0.02), "length": ("absolute", 2e-3), "angle": ("absolute", math.pi / 180),
            "time": ("relative", 0.15), "order": ("absolute", 0.03), "area": ("relative", 0.02),
            "compliance": ("relative", 0.15), "inertance": ("relative", 0.1), "resistance": ("relative", 0.15)}
    assert {k: v.scatter for k, v in KINDS.items()} == want
    assert {k: scatter_text(v) for k, v in KINDS.items()} == {
        "stiffness": "±15 %", "damping": "±15 %", "mass": "±2 %", "inertia": "±2 %", "length": "±2 mm",
        "angle": "±1 deg", "time": "±15 %", "order": "±0.03", "area": "±2 %", "compliance": "±15 %",
        "inertance": "±10 %", "resistance": "±15 %"}
    for p in kaul.parameters:
        assert p.scatter == KINDS[p.kind.name].scatter
    # three sigma of the default: 15 % of a stiffness, 2 mm of a length, whatever its value
    chosen = {par.name: sigma for _, par, _, _, sigma in scattered_parameters(kaul)}
    values = dict(zip(kaul.parameter_names, kaul.parameter_vector()))
    assert chosen["iso1_ky"] == pytest.approx(0.05 * values["iso1_ky"], rel=1e-15)
    assert chosen["iso1_x"] == pytest.approx(2e-3 / 3, rel=1e-15)
    assert chosen["m"] == pytest.approx(0.02 / 3 * values["m"], rel=1e-15)
    assert chosen["alpha_sa"] == pytest.approx(math.pi / 180 / 3, rel=1e-15)
    assert "iso1_angle" in chosen                                   # absolute: scatters about 0 too


# --------------------------------------------------------------------------- closed forms

@dataclass(frozen=True)
class OneDofFrequency:
    """f = sqrt(k / m) / 2 pi of the powertrain on its first isolator's vertical stiffness alone."""

    kind: str = "one_dof"
    label: str = "one-DOF mount frequency"
    unit: str = "Hz"

    def values(self, model, P, cache=None):
        k, m = (P[:, model.parameter_names.index(n)] for n in ("iso1_ky", "m_p"))
        return np.sqrt(k / m) / (2 * np.pi)


def one_dof_study(model, f_max):
    q = OneDofFrequency()
    return Study("<test>", "one-DOF mount", model, (), (Objective(q, 1.0),), (Constraint(q, -math.inf, f_max),), {})


@pytest.mark.parametrize("method", ["sobol", "lhs"])
def test_one_dof_mount_frequency_against_its_distribution(kaul, method, here_pool):
    """k normal (sigma 5 % of k0, the default ±15 % at three sigma), m fixed: f = sqrt(k/m)/2pi is
    monotone in k, so its quantiles are f at k's (k0 -+ 3 sigma at 0.135 %, 99.865 %); its mean
    and sigma are integrals over k's normal density; P(f <= f_max) = Phi((k_max - k0) / sigma)."""
    values = dict(zip(kaul.parameter_names, kaul.parameter_vector()))
    k0, m = values["iso1_ky"], values["m_p"]
    sigma = 0.05 * k0
    f = lambda z: np.sqrt((k0 + sigma * z) / m) / (2 * np.pi)          # noqa: E731
    z_max = 1.5
    n = 2**13
    # every parameter but m_p scatters: the quantity reads iso1_ky alone of them
    r = robust(kaul, n, study=one_dof_study(kaul, float(f(z_max))), method=method, seed=3,
               scatter={"m_p": "0"}, pool=here_pool)
    assert r.evaluated == n and r.excluded == 0 and "m_p" not in r.parameters
    lo = -k0 / sigma                                                    # k = 0: 20 sigma below
    mean = integrate.quad(lambda z: f(z) * norm.pdf(z), lo, np.inf, epsabs=0, epsrel=1e-13)[0]
    moment = lambda k: integrate.quad(lambda z: (f(z) - mean) ** k * norm.pdf(z), lo, np.inf,  # noqa: E731
                                      epsabs=0, epsrel=1e-13)[0]
    sd, fourth = math.sqrt(moment(2)), moment(4)
    assert abs(r.mean[0] - mean) <= MARGIN * sd / math.sqrt(n)
    # the standard error of a sample sigma: sqrt((mu4 - sigma^4) / (4 sigma^2 n))
    assert abs(r.std[0] - sd) <= MARGIN * math.sqrt((fourth - sd**4) / (4 * sd**2 * n))
    dfdz = lambda z: sigma / (2 * (2 * np.pi) ** 2 * m * f(z))          # noqa: E731
    for level, z, got in ((QUANTILES[0], -3.0, r.low[0]), (QUANTILES[1], 3.0, r.high[0])):
        assert level == pytest.approx(norm.cdf(z), rel=1e-12)
        se = math.sqrt(level * (1 - level) / n) / norm.pdf(z) * dfdz(z)
        assert abs(got - f(z)) <= MARGIN * se, (level, got, f(z), se)
    p = norm.cdf(z_max)
    assert np.isnan(r.p_met[0]) and abs(r.p_met[1] - p) <= MARGIN * math.sqrt(p * (1 - p) / n)


def test_a_quantity_linear_in_the_scatter_is_all_one_parameters_share(kaul, here_pool):
    """ratio = iso1_ky / iso1_kx with iso1_kx held is exactly linear in iso1_ky's standard normal:
    a normal of mean k0/kx and sigma 5 % of it, R^2 = 1 and iso1_ky's share 1 (every other
    parameter scatters and explains nothing), to rounding."""
    study = load_study_text(kaul, """
        [variables]
        iso1_ky = ["0.5x", "2x"]
        [[objectives]]
        quantity = "ratio"
        of = ["iso1_ky", "iso1_kx"]
    """)
    values = dict(zip(kaul.parameter_names, kaul.parameter_vector()))
    n = 2**12
    r = robust(kaul, n, study=study, scatter={"iso1_kx": "0"}, pool=here_pool)
    ratio, sd = values["iso1_ky"] / values["iso1_kx"], 0.05 * values["iso1_ky"] / values["iso1_kx"]
    assert abs(r.mean[0] - ratio) <= MARGIN * sd / math.sqrt(n)
    for got, z, level in ((r.low[0], -3, QUANTILES[0]), (r.high[0], 3, QUANTILES[1])):
        se = math.sqrt(level * (1 - level) / n) / norm.pdf(z) * sd
        assert abs(got - (ratio + z * sd)) <= MARGIN * se
    j = r.parameters.index("iso1_ky")
    assert len(r.parameters) == len(kaul.parameter_names) - 1
    np.testing.assert_allclose(r.r2[0], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.shares[0, j], 1.0, rtol=0, atol=1e-12)
    assert np.max(np.delete(r.shares[0], j)) < 1e-20
    np.testing.assert_allclose(r.shares[0].sum(), r.r2[0], rtol=0, atol=1e-12)
    assert r.top(0)[0] == ("iso1_ky", pytest.approx(1.0, abs=1e-12))


def load_study_text(model, text):
    import textwrap
    import tomllib

    from isoride.studies.study import parse_study

    return parse_study(tomllib.loads(textwrap.dedent(text)), model, "<test>")


# --------------------------------------------------------------------------- chunks, pools

def test_a_local_dask_pool_gives_one_in_process_batch(kaul):
    pytest.importorskip("dask.distributed", reason="the distributed extra is not installed")
    study = load_study("kaul2019-isolators", kaul)
    n = 256
    with Pool(local="dask", workers=2, chunk=48) as pool:
        pooled = robust(kaul, n, study=study, seed=5, method="lhs", pool=pool)
        assert pooled.where.startswith("a local Dask cluster")
    with Pool(local="process", chunk=n) as pool:
        batch = robust(kaul, n, study=study, seed=5, method="lhs", pool=pool)
    assert pooled.labels == batch.labels and len(pooled.labels) == 5 and pooled.roles.count("constraint") == 3
    np.testing.assert_array_equal(pooled.samples, batch.samples)
    np.testing.assert_allclose(pooled.values, batch.values, rtol=1e-12, atol=0)
    for name in ("mean", "std", "low", "high", "p_met", "shares", "r2"):
        np.testing.assert_allclose(getattr(pooled, name), getattr(batch, name), rtol=1e-12, atol=1e-12,
                                   err_msg=name)
    # and the batch is each quantity over every set at once, as a study evaluates it
    P, cache = batch.parameter_sets(), {}
    quantities = [o.quantity for o in study.objectives] + [c.quantity for c in study.constraints]
    direct = np.stack([q.values(kaul, P, cache) for q in quantities], axis=-1)
    np.testing.assert_allclose(batch.values, direct, rtol=1e-12, atol=0)
    met = [(direct[:, 2 + i] >= c.lower) & (direct[:, 2 + i] <= c.upper) for i, c in enumerate(study.constraints)]
    np.testing.assert_array_equal(batch.p_met[2:], np.mean(met, axis=1))


def test_the_draws_follow_the_seed_and_the_method(kaul, here_pool):
    pool = here_pool
    a, b = (robust(kaul, 64, seed=1, pool=pool) for _ in range(2))
    c = robust(kaul, 64, seed=2, pool=pool)
    d = robust(kaul, 64, seed=1, method="lhs", pool=pool)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert not np.array_equal(a.samples, c.samples) and not np.array_equal(a.samples, d.samples)
    assert a.labels == tuple(f"mode {k} frequency" for k in range(1, 9)) and set(a.units) == {"Hz"}
    with pytest.warns(UserWarning, match="100 samples is not a power of two"):
        e = robust(kaul, 100, pool=pool)
    assert e.drawn == 100 and any("power of two" in w for w in e.warnings)


# --------------------------------------------------------------------------- refused sets

def test_sets_the_spec_refuses_are_counted_and_excluded(kaul, here_pool):
    """iso1_ky at ±150 % (sigma 50 %) is drawn at or below 0 with probability Phi(-2)."""
    n = 2**12
    with pytest.warns(UserWarning, match="refused by the parameter spec"):
        r = robust(kaul, n, scatter={**held_but(kaul, "iso1_ky"), "iso1_ky": "150 %"}, pool=here_pool)
    p = norm.cdf(-2.0)
    assert abs(r.excluded - n * p) <= MARGIN * math.sqrt(n * p * (1 - p))
    assert r.evaluated == n - r.excluded and r.values.shape == (r.evaluated, 8)
    assert np.all(r.samples[:, 0] >= 1.0)                          # the spec's plausible stiffness
    assert any(f"{r.excluded} of {n} drawn sets" in w and "iso1_ky" in w for w in r.warnings)
    assert r.parameters == ("iso1_ky",)


def test_bad_arguments_are_refused(kaul, here_pool):
    pool = here_pool
    for samples in (1, 0, 10**7 + 1, 2.5, True, "100"):
        with pytest.raises(InputError, match="samples must be a whole number from 2 to 10000000"):
            robust(kaul, samples, pool=pool)
    with pytest.raises(InputError, match="method must be one of 'sobol', 'lhs'"):
        robust(kaul, 8, method="halton", pool=pool)
    with pytest.raises(InputError, match="seed"):
        robust(kaul, 8, seed=-1, pool=pool)
    with pytest.raises(InputError, match="nothing scatters"):
        robust(kaul, 8, scatter=held_but(kaul), pool=pool)
    with pytest.raises(InputError, match="every one of the 8 drawn sets is refused"):
        robust(kaul, 8, scatter={**held_but(kaul, "k_f"), "k_f": "1e20 N/m"}, pool=pool)   # beyond 1e11 N/m


# --------------------------------------------------------------------------- the [scatter] table

def test_the_scatter_table_reads_tolerances(kaul):
    got = read_scatter({"iso1_ky": "20 %", "iso1_x": "3 mm", "m": "0", "iso1_angle": "0.5 deg", "k_f": 2000,
                        "c_f": "0 %", "I": ("relative", 0.01)}, kaul)
    assert got == {"iso1_ky": ("relative", 0.2), "iso1_x": ("absolute", pytest.approx(3e-3, rel=1e-15)),
                   "m": ("absolute", 0.0), "iso1_angle": ("absolute", pytest.approx(math.pi / 360, rel=1e-15)),
                   "k_f": ("absolute", 2000.0), "c_f": ("relative", 0.0), "I": ("relative", 0.01)}
    chosen = {par.name: s for _, par, _, _, s in scattered_parameters(kaul, got)}
    assert "m" not in chosen and "c_f" not in chosen
    assert chosen["iso1_x"] == pytest.approx(1e-3, rel=1e-15) and chosen["k_f"] == pytest.approx(2000 / 3)
    for bad, match in ((("iso9_ky", "20 %"), "scatter\\['iso9_ky'\\]: unknown parameter 'iso9_ky'"),
                       (("iso1_ky", "20"), "has no unit"), (("iso1_x", "20 N"), "is not a unit of m"),
                       (("iso1_ky", "-5 %"), "finite and not negative"), (("iso1_ky", [1]), "expected a tolerance"),
                       (("iso1_ky", "inf %"), "cannot read|finite")):
        with pytest.raises(InputError, match=match):
            read_scatter(dict([bad]), kaul)


def test_a_study_files_scatter_table(kaul, tmp_path):
    path = tmp_path / "tol.toml"
    path.write_text('[study]\nname = "tolerances"\n[scatter]\niso1_ky = "20 %"\nm = "0"\n', encoding="utf-8")
    study, scatter, source = load_robust_study(path, kaul)
    assert study is None and scatter == {"iso1_ky": ("relative", 0.2), "m": ("absolute", 0.0)}
    shipped, none, _ = load_robust_study("kaul2019-isolators", kaul)
    assert shipped.name == "kaul2019 isolators" and none == {}
    path.write_text('[scatter]\niso9_ky = "20 %"\n', encoding="utf-8")
    with pytest.raises(ConfigError, match=r"tol\.toml.*scatter\.iso9_ky.*unknown parameter"):
        load_robust_study(path, kaul)
    path.write_text('[study]\nnmae = "x"\n[scatter]\niso1_ky = "20 %"\n', encoding="utf-8")    # as a layout study's
    with pytest.raises(ConfigError, match=r"tol\.toml: study\.nmae: unknown key"):
        load_robust_study(path, kaul)
    path.write_text('[scater]\niso1_ky = "20 %"\n', encoding="utf-8")
    with pytest.raises(ConfigError, match="scater: unknown table; allowed: .*, optimizer, scatter"):
        load_robust_study(path, kaul)
    path.write_text('scatter = 3\n', encoding="utf-8")
    with pytest.raises(ConfigError, match="expected a table of parameter = tolerance"):
        load_robust_study(path, kaul)
    path.write_text('[[objectives]]\nquantity = "handling"\n[[constraints]]\nquantity = "sag"\naxis = "y"\n'
                    'max = "2.5 mm"\n[scatter]\niso1_ky = "20 %"\n', encoding="utf-8")      # no design varies here
    study, scatter, _ = load_robust_study(path, kaul)
    assert [q.kind for q in study.quantities] == ["handling", "sag"] and scatter == {"iso1_ky": ("relative", 0.2)}
    with pytest.raises(ConfigError, match="variables: missing"):                 # a layout study needs them
        load_study(path, kaul)


# --------------------------------------------------------------------------- result

def test_the_result_states_its_units_and_plots(kaul, here_pool):
    r = robust(kaul, 64, study=one_dof_study(kaul, 20.0), pool=here_pool)
    d = r.to_dict()
    assert d["quantile_levels"] == list(QUANTILES) and d["units"] == {"quantile_levels": "1"}
    q = d["quantities"][1]
    assert q["role"] == "constraint" and q["max"] == 20.0 and "min" not in q
    assert q["units"] == {"nominal": "Hz", "mean": "Hz", "sigma": "Hz", "quantiles": "Hz", "max": "Hz",
                          "p_met": "1", "r2": "1", "shares": "1"}
    j = d["scatter"]["parameters"].index("iso1_ky")
    assert d["scatter"]["units"]["three_sigma"][j] == "1" and d["scatter"]["units"]["sigma"][j] == "N/m"
    assert d["scatter"]["units"]["three_sigma"][d["scatter"]["parameters"].index("iso1_x")] == "m"
    header, rows = r.csv_rows()
    assert header[j] == "iso1_ky (N/m)" and header[-1] == "one-DOF mount frequency (Hz)" and len(list(rows)) == 64
    pytest.importorskip("matplotlib")
    fig = r.plot(quantity=1)                                        # the constraint
    ax = fig.axes[0]
    lines = {ln.get_label(): ln.get_xdata()[0] for ln in ax.get_lines()}
    assert lines["0.135 % quantile"] == r.low[1] and lines["99.865 % quantile"] == r.high[1]
    assert lines["constraint max"] == 20.0
    with pytest.raises(InputError, match="unknown quantity"):
        r.plot(quantity="nope")


# --------------------------------------------------------------------------- command line

STUDY = """[study]
name = "isolator tolerances"
[variables]
iso1_ky = ["0.5x", "2x"]
[[objectives]]
quantity = "ratio"
of = ["iso1_ky", "iso2_ky"]
[[constraints]]
quantity = "powertrain_hz"
max = "17 Hz"
[scatter]
iso1_ky = "20 %"
m = "0"
"""


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("ISORIDE_SCHEDULER", raising=False)
    return tmp_path


def test_cli_robust(here, capsys):
    (here / "tol.toml").write_text(STUDY, encoding="utf-8")
    rc, out, err = cli(capsys, "robust", "kaul2019", "--samples", "100", "--study", "tol.toml", "--csv", "sets.csv")
    assert rc == 0, err
    assert "rounded up to 128" in err and err.count("\n") == 1
    lines = out.splitlines()
    assert lines[0].startswith("kaul2019, isolator tolerances: 128 of 128 parameter sets (sobol, seed 0), "
                               "34 parameters scattered")
    assert "iso1_ky/iso2_ky (1): " in out and "P(max 17 met) = " in out
    share_lines = [ln for ln in lines if "variance share (linear fit, R² " in ln]
    assert len(share_lines) == 2 and share_lines[0].count(" %") == 3
    csv_lines = (here / "sets.csv").read_text(encoding="utf-8").splitlines()
    assert len(csv_lines) == 129 and csv_lines[0].startswith("I (kg*m^2),p (m),")  # m is held

    rc, out, err = cli(capsys, "robust", "kaul2019", "--samples", "50", "--method", "lhs", "--seed", "4", "--json")
    assert rc == 0 and err == "", err
    doc = json.loads(out)
    assert doc["drawn"] == 50 and doc["method"] == "lhs" and len(doc["quantities"]) == 8
    assert doc["quantities"][0]["units"]["mean"] == "Hz"


@pytest.mark.parametrize("argv,message", [
    (["--samples", "1"], "--samples: must be from 2 to 10000000"),
    (["--samples", "20000000"], "--samples: must be from 2 to 10000000"),
    (["--samples", "many"], "--samples: not a whole number"),
    (["--method", "halton"], "--method: invalid choice"),
    (["--study", "bad-value.toml"], "scatter.iso1_ky: cannot read '20 N'"),
    (["--study", "unknown.toml"], "scatter.iso9_ky: unknown parameter 'iso9_ky'"),
    (["--scheduler", "localhost"], "a scheduler address looks like tcp://HOST:PORT"),
])
def test_cli_robust_refuses_bad_input(here, capsys, argv, message):
    (here / "bad-value.toml").write_text('[scatter]\niso1_ky = "20 N"\n', encoding="utf-8")
    (here / "unknown.toml").write_text('[scatter]\niso9_ky = "20 %"\n', encoding="utf-8")
    rc, out, err = cli(capsys, "robust", "kaul2019", *argv)
    assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err


def test_the_cli_offers_the_paths_robust_takes(capsys):
    from isoride.cli.robust import PATH_CHOICES
    from isoride.studies.robust import PATHS

    assert PATH_CHOICES == PATHS
    rc, out, err = cli(capsys, "robust", "kaul2019", "--samples", "64", "--path", "direct", "--json")
    assert rc == 0, err
    assert json.loads(out)["path"] == "direct"


def test_the_text_shows_a_constraint_in_the_unit_its_bound_is_written_in(kaul, here_pool, tmp_path):
    """A sag constraint written max = "2.5 mm" is shown in mm (its statistics and its bound), as
    `isoride optimize` shows its margin; the result's arrays and JSON stay SI."""
    from isoride.cli.robust import summary

    path = tmp_path / "sag.toml"
    path.write_text('[[objectives]]\nquantity = "handling"\n[[constraints]]\nquantity = "sag"\naxis = "y"\n'
                    'max = "2.5 mm"\n[scatter]\niso1_ky = "20 %"\n', encoding="utf-8")
    r = robust(kaul, 16, study=str(path), pool=here_pool)
    assert r.display == (("m/N", 1.0), ("mm", 1e-3)) and r.units[1] == "m"
    line = next(ln for ln in summary(r, 1.0).splitlines() if ln.lstrip().startswith("isolator static sag"))
    assert f"(mm): {r.mean[1] * 1e3:.5g} ± {r.std[1] * 1e3:.3g} (nominal {r.nominal[1] * 1e3:.5g})" in line
    assert "P(max 2.5 met)" in summary(r, 1.0)
