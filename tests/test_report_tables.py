"""The report's tables without a browser: the engine and statics sections show
model.decoupling() and model.exposure() as they are, the parameter table each value as written
in the config or the config it extends: the tables' cells against the analyses' own numbers."""
import matplotlib
import numpy as np

import isoride
from conftest import ROOT
from isoride.present.engine_section import EXPOSURE_HOURS, engine_section, statics_section

matplotlib.use("Agg")


def test_the_engine_section_tabulates_decoupling_and_exposure(tmp_path):
    import matplotlib.pyplot as plt

    model = isoride.load("kaul2019")
    saved = []

    def save(fig, out, stem, figures, caption):
        saved.append(stem)
        plt.close(fig)

    sec = engine_section(model, tmp_path, [], save, speed=20.0, road="A")
    statics = statics_section(model)
    dec = model.decoupling()
    rows = statics["decoupling"].rows
    assert [r[0] for r in rows] == [f"{m} ({d})" for d, m in zip(dec.powertrain_dofs, dec.powertrain_motions)]
    for r, hz, share, mode in zip(rows, dec.powertrain_hz, dec.powertrain_share, dec.powertrain_modes):
        assert r[2] == f"{hz:.2f}" and r[3] == f"{100 * share:.1f} %"
        assert r[4] == f"{100 * dec.isolator_share[mode]:.1f} %"              # what chose the mode
    assert f"{abs(dec.margin_hz):.2f} Hz above" in statics["firing"]        # kaul2019's mounts sit above the limit
    spec = model.engine
    x = model.exposure(rpm=float(spec.idle_rpm), speed=20.0, road="A", hours=EXPOSURE_HOURS)
    first = {r[0]: r for r in sec["exposure"].rows if r[1] == f"{spec.idle_rpm:.0f} rpm"}
    assert first["handlebar"][2] == f"{x.a_hv['handlebar']:.3f} m/s²"
    assert first["seat"][3] == f"{x.a8['seat']:.3f} m/s²"
    assert np.isclose(x.a8["handlebar"], x.a_hv["handlebar"] * np.sqrt(EXPOSURE_HOURS / 8.0), rtol=1e-15)


def test_statics_and_decoupling_need_no_engine_table():
    """A model with isolators and no [engine] (three-isolator) still gets the static sag, the modes'
    kinetic energy and the decoupling tables, as isoride modal prints them; the firing margin says
    why there is none; a bolted model gets none."""
    model = isoride.load("three-isolator")
    sec = statics_section(model)
    dec = model.decoupling()
    assert [r[2] for r in sec["decoupling"].rows] == [f"{hz:.2f}" for hz in dec.powertrain_hz]
    assert len(sec["sag"].rows) == 3 and sec["firing"].startswith("no firing margin")
    assert statics_section(isoride.load("kaul2019-rigid")) is None


def test_the_parameter_table_reads_values_a_config_inherits_from_its_base(tmp_path):
    """kaul2019-rider extends kaul2019: the front suspension's rate, written only in the base, is
    shown as written there with its [paper] tag and the base's name, not as the spec's default; a
    key left out of an array of tables the config replaces whole is the spec's default."""
    from isoride.present.content import parameter_table

    rows = {r[0]: r for r in parameter_table(isoride.load("kaul2019-rider")).rows}
    assert rows["k_f"][3] == "15 kN/m" and rows["k_f"][4] == "[paper]" and "from kaul2019.toml" in rows["k_f"][5]
    assert rows["m_rider"][4] == "[assumed]" and "from" not in rows["m_rider"][5]       # its own
    kaul = (ROOT / "models" / "kaul2019.toml").read_text()
    isolators = kaul[kaul.index("[[isolators]]"):kaul.index("\n\n", kaul.rindex("[[isolators]]"))] + "\n"
    assert isolators.count('angle = "0 deg"\n') == 2
    path = tmp_path / "own.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "own"\n' + isolators.replace('angle = "0 deg"\n', "", 1))
    rows = {r[0]: r for r in parameter_table(isoride.load(path)).rows}
    assert rows["iso1_angle"][4] == "default" and rows["iso2_angle"][3] == "0 deg"
