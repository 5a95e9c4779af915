"""The report's engine section shows model.decoupling() and model.exposure() as they are,
without a browser: the tables' cells against the analyses' own numbers."""
import matplotlib
import numpy as np

import isoride
from isoride.present.engine_section import EXPOSURE_HOURS, engine_section

matplotlib.use("Agg")


def test_the_engine_section_tabulates_decoupling_and_exposure(tmp_path):
    import matplotlib.pyplot as plt

    model = isoride.load("kaul2019")
    saved = []

    def save(fig, out, stem, figures, caption):
        saved.append(stem)
        plt.close(fig)

    sec = engine_section(model, tmp_path, [], save, speed=20.0, road="A")
    dec = model.decoupling()
    rows = sec["decoupling"].rows
    assert [r[0] for r in rows] == [f"{m} ({d})" for d, m in zip(dec.powertrain_dofs, dec.powertrain_motions)]
    for r, hz, share in zip(rows, dec.powertrain_hz, dec.powertrain_share):
        assert r[2] == f"{hz:.2f}" and r[3] == f"{100 * share:.1f} %"
    assert f"{abs(dec.margin_hz):.2f} Hz above" in sec["firing"]        # kaul2019's mounts sit above the limit
    spec = model.engine
    x = model.exposure(rpm=float(spec.idle_rpm), speed=20.0, road="A", hours=EXPOSURE_HOURS)
    first = {r[0]: r for r in sec["exposure"].rows if r[1] == f"{spec.idle_rpm:.0f} rpm"}
    assert first["handlebar"][2] == f"{x.a_hv['handlebar']:.3f} m/s²"
    assert first["seat"][3] == f"{x.a8['seat']:.3f} m/s²"
    assert np.isclose(x.a8["handlebar"], x.a_hv["handlebar"] * np.sqrt(EXPOSURE_HOURS / 8.0), rtol=1e-15)
