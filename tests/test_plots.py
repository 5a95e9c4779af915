"""Result plots on the caller's Axes: what is drawn (lines, labels, data) is the result's values."""
import numpy as np
import pytest

import isoride
from isoride.analysis.roads import Sinusoid
from isoride.core.errors import InputError

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


@pytest.fixture(autouse=True)
def _close():
    yield
    plt.close("all")


def _one_axes():
    return plt.subplots()[1]


def _labels(ax):
    return [line.get_label() for line in ax.get_lines()]


def test_frf_on_one_axes_draws_every_dof_and_input_labelled_with_its_unit(model):
    f = np.geomspace(0.5, 50, 60)
    T = model.frf(f)
    ax = _one_axes()
    fig = T.plot(ax=ax)
    assert fig is ax.figure
    lines = ax.get_lines()
    assert len(lines) == 2 * len(model.dofs)
    for line in lines:
        dof, rest = line.get_label().split(", ", 1)
        i = model.dofs.index(dof)
        j = 0 if rest.startswith("front") else 1
        assert rest.endswith(f"[{T.unit(i)}]")
        np.testing.assert_array_equal(line.get_xdata(), f)
        np.testing.assert_array_equal(line.get_ydata(), np.abs(T.values[:, i, j]))
    assert "y, front tyre input [m/m]" in _labels(ax)
    assert "theta, rear tyre input [rad/m]" in _labels(ax)
    assert ax.get_legend() is not None


def test_frf_dofs_picked_on_one_axes_and_phase_on_a_second(model):
    f = np.geomspace(1, 20, 30)
    T = model.frf(f, kind="acceleration", speed=20.0)
    fig, (mag, ph) = plt.subplots(1, 2)
    T.plot(dofs=["y", "theta"], ax=[mag, ph], phase=True)
    assert _labels(mag) == ["y, V = 20 m/s [(m/s²)/m]", "theta, V = 20 m/s [(rad/s²)/m]"]
    np.testing.assert_array_equal(mag.get_lines()[1].get_ydata(), np.abs(T.values[:, 1]))
    np.testing.assert_allclose(ph.get_lines()[0].get_ydata(), np.degrees(np.unwrap(np.angle(T.values[:, 0]))))
    assert mag.get_ylabel() == "magnitude [units in the legend]"


def test_frf_one_axes_per_dof_keeps_one_dof_each(model):
    f = np.geomspace(0.5, 50, 20)
    T = model.frf(f)
    fig, axes = plt.subplots(3, 1)
    T.plot(dofs=["y", "theta", "y_f"], ax=axes)
    for a, d in zip(axes, ["y", "theta", "y_f"]):
        i = model.dofs.index(d)
        assert _labels(a) == ["front tyre input", "rear tyre input"]
        assert a.get_ylabel() == f"|{d}| [{T.unit(i)}]"
        np.testing.assert_array_equal(a.get_lines()[1].get_ydata(), np.abs(T.values[:, i, 1]))


@pytest.mark.parametrize("n", [2, 7, 9])
def test_a_wrong_number_of_axes_is_an_input_error(model, n):
    T = model.frf(np.geomspace(1, 10, 5))
    fig, axes = plt.subplots(n, 1)
    with pytest.raises(InputError, match=rf"ax must hold 1 Axes .* or 8 .*got {n}"):
        T.plot(ax=axes)


def test_something_other_than_axes_is_an_input_error(model):
    with pytest.raises(InputError, match="ax must be a matplotlib Axes"):
        model.frf(np.geomspace(1, 10, 5)).plot(ax=5)


def test_psd_on_one_axes(model):
    f = np.geomspace(0.5, 80, 50)
    S = model.psd(f, 20.0, "A")
    ax = _one_axes()
    S.plot(ax=ax)
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == [f"{d} [{S.unit(i)}]" for i, d in enumerate(model.dofs)]
    assert lines[0].get_label() == "y [(m/s²)²/Hz]"
    for i, line in enumerate(lines):
        np.testing.assert_array_equal(line.get_ydata(), S.values[:, i])
    assert ax.get_ylabel() == "PSD [units in the legend]"
    ax = _one_axes()
    S.plot(dofs=["y_f", "y_r"], ax=ax)
    assert _labels(ax) == ["y_f [(m/s²)²/Hz]", "y_r [(m/s²)²/Hz]"]
    assert ax.get_ylabel() == "PSD [(m/s²)²/Hz]"


def test_time_response_on_one_axes_draws_each_road_once(model):
    t = np.arange(0, 0.5, 1e-3)
    r = model.time_response(t, Sinusoid(0.02, 6.0, 17.0))
    ax = _one_axes()
    r.plot(dofs=["y", "theta", "y_f", "y_r"], ax=ax)
    assert _labels(ax) == ["y [mm]", "road under the front tyre [mm]", "theta [deg]", "y_f [mm]", "y_r [mm]",
                           "road under the rear tyre [mm]"]
    lines = {line.get_label(): line for line in ax.get_lines()}
    np.testing.assert_allclose(lines["y [mm]"].get_ydata(), 1e3 * r.displacement[:, 0])
    np.testing.assert_allclose(lines["theta [deg]"].get_ydata(), np.degrees(r.displacement[:, 1]))
    np.testing.assert_allclose(lines["road under the rear tyre [mm]"].get_ydata(), 1e3 * r.road[:, 1])
    np.testing.assert_array_equal(lines["y_f [mm]"].get_xdata(), t)


def test_time_response_acceleration_on_a_second_axes(model):
    t = np.arange(0, 0.2, 1e-3)
    r = model.time_response(t, Sinusoid(0.02, 6.0, 17.0))
    fig, (d, a) = plt.subplots(2, 1)
    r.plot(dofs=["theta"], ax=[d, a], acceleration=True)
    assert _labels(a) == ["d²theta/dt² [rad/s²]"]
    np.testing.assert_allclose(a.get_lines()[0].get_ydata(), r.acceleration[:, 1])
    assert d.get_ylabel() == "theta [deg]"


def test_modes_on_one_axes_as_lines_and_on_one_per_mode_as_bars(model):
    m = model.modal()
    ax = _one_axes()
    m.plot(ax=ax)
    assert len(ax.get_lines()) == len(m.undamped_hz) + 1     # and the zero line
    np.testing.assert_array_equal(ax.get_lines()[2].get_ydata(), m.mode_shapes[2])
    fig, axes = plt.subplots(4, 2)
    m.plot(ax=axes)
    for k, a in enumerate(axes.ravel()):
        np.testing.assert_allclose([b.get_height() for b in a.patches], m.mode_shapes[k])
        assert a.get_title().startswith(f"mode {k + 1}: ")


@pytest.fixture(scope="module")
def engine(model):
    return model.engine_response(np.linspace(1000, 11000, 41), route="solve")


def test_engine_response_plot_draws_the_frame_forces_per_order_with_units(engine):
    ax = _one_axes()
    engine.plot(ax=ax)
    labels = _labels(ax)
    assert labels == [f"{o}, order {k:g} [{u}]" for k in engine.orders
                      for o, u in zip(("frame_fx", "frame_fy", "frame_m"), ("N", "N", "N*m"))]
    line = ax.get_lines()[labels.index("frame_m, order 2 [N*m]")]
    np.testing.assert_array_equal(line.get_xdata(), engine.rpm)
    np.testing.assert_array_equal(line.get_ydata(), np.abs(engine.output("frame_m")[:, 1]))
    assert ax.get_xlabel() == "engine speed [rpm]"


def test_engine_response_plot_one_axes_per_order_and_chosen_outputs(engine):
    fig = engine.plot(outputs=["iso1_fy", "iso2_fy"])
    axes = [a for a in fig.axes if a.get_lines()]
    assert len(axes) == len(engine.orders)
    for a, k in zip(axes, engine.orders):
        assert _labels(a) == ["iso1_fy [N]", "iso2_fy [N]"]
        assert a.get_ylabel() == "amplitude [N]"
        assert a.get_title().startswith(f"order {k:g} ")
    np.testing.assert_array_equal(axes[0].get_lines()[1].get_ydata(), np.abs(engine.output("iso2_fy")[:, 0]))
    ax = _one_axes()
    engine.plot(ax=ax, outputs="frame_fy", orders=[2])
    assert _labels(ax) == ["frame_fy, order 2 [N]"]
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), np.abs(engine.output("frame_fy")[:, 1]))


def test_engine_response_plot_refuses_what_it_cannot_draw(model, engine):
    with pytest.raises(InputError, match="outputs: unknown output 'nope'"):
        engine.plot(outputs=["nope"])
    with pytest.raises(InputError, match="orders: the response has no order 3"):
        engine.plot(orders=[3])
    fig, axes = plt.subplots(3, 1)
    with pytest.raises(InputError, match="ax must hold 1 Axes .* or 2 .*1 per order drawn.*got 3"):
        engine.plot(ax=axes)
    P = np.tile(model.parameter_vector(), (2, 1))
    batch = model.engine_response([2000.0, 3000.0], outputs=["frame_fy"], params=P, route="solve")
    with pytest.raises(InputError, match="plot one parameter set"):
        batch.plot()


# The rigid mount's shares beside Figs. 17 and 18. The frame has no fore-aft DOF; well above every
# mode (the mass line) stiffness and damping drop out and M q'' = B u. With the powertrain bolted at
# (d_x, d_y) from the sprung CoM, q = (y, theta): M = [[m + m_p, m_p d_x], [m_p d_x, J]],
# J = I + I_p + m_p (d_x² + d_y²), and the mounts carry F - m_p a_P, a_P = (-d_y theta'', y'' + d_x theta''):
#   frame_fx / engine_fx = 1 - m_p d_y² (m + m_p) / D,   frame_fy / engine_fy = 1 - m_p (J + (m - m_p) d_x²) / D,
# D = (m + m_p) J - m_p² d_x². Paper kinematics (d = 0): 1 and m / (m + m_p).

def _mass_line_shares(p, dx, dy):
    m, mp = p["m"], p["m_p"]
    J = p["I"] + p["I_p"] + mp * (dx**2 + dy**2)
    D = (m + mp) * J - mp**2 * dx**2
    return 1 - mp * dy**2 * (m + mp) / D, 1 - mp * (J + (m - mp) * dx**2) / D


@pytest.mark.parametrize("name", ["kaul2019", "kaul2019-rigid-body"])
def test_rigid_mount_shares_are_the_mass_line_closed_forms(name):
    from isoride.present.engine_section import MASS_LINE, rigid_mount_shares

    rigid = isoride.load(name).rigid()
    p = dict(zip(rigid.parameter_names, rigid.parameter_vector()))
    dx, dy = (p["d_x"], p["d_y"]) if rigid.topology.kinematics == "rigid-body" else (0.0, 0.0)
    fore_aft, vertical = _mass_line_shares(p, dx, dy)
    if name == "kaul2019":
        assert (fore_aft, vertical) == (1.0, pytest.approx(200 / 325, rel=1e-15))
    # The first correction to the mass line is of relative size (f_n / f)² = MASS_LINE⁻².
    bound = 2 / MASS_LINE**2
    np.testing.assert_allclose(rigid_mount_shares(rigid), (fore_aft, vertical), rtol=bound)
    assert rigid_mount_shares(isoride.load(name)) == rigid_mount_shares(rigid)     # the isolated model: its twin's


def test_paper_kinematics_pass_the_whole_fore_aft_force_at_every_frequency():
    """In paper kinematics a fore-aft force on the bolted powertrain does no virtual work (the
    frame has no fore-aft DOF), so the mounts pass it whole whatever the frequency; the vertical
    one tends to m / (m + m_p) on the mass line."""
    rigid = isoride.load("kaul2019").rigid()
    f = np.geomspace(0.5, 1e6, 40)
    H = rigid.transfer(f, inputs=["engine_fx", "engine_fy"], outputs=["frame_fx", "frame_fy"], route="solve")
    np.testing.assert_allclose(H[:, 0, 0], 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(H[:, 1, 0], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(abs(H[-1, 1, 1]), 200 / 325, rtol=2 * (max(rigid.modal().undamped_hz) / f[-1]) ** 2)


@pytest.mark.slow     # the section's engine responses take the C route (compiled on first use)
def test_engine_figures_state_what_the_model_can_and_cannot_isolate(tmp_path):
    from isoride.present.engine_section import engine_section

    figures = []
    engine_section(isoride.load("kaul2019"), tmp_path, figures,
                   lambda fig, out, stem, figs, cap: (plt.close(fig), figs.append({"stem": stem, "caption": cap})))
    captions = {f["stem"]: f["caption"] for f in figures}
    for stem in ("fig17_engine_frame_force", "fig18_engine_transmissibility"):
        assert "no fore-aft DOF" in captions[stem]
        assert "passes 1.00 of a fore-aft shaking force to it and 0.62 of a vertical one" in captions[stem]
        assert "Lateral, roll and yaw" in captions[stem]


def test_an_unknown_dof_is_named_and_one_name_is_a_list_of_one(model):
    f = np.linspace(2.0, 20.0, 5)
    results = [model.psd(f, 20.0, road="A"), model.frf(f),
               model.time_response(np.linspace(0, 0.2, 41), Sinusoid(0.01, 6.0, 17.0))]
    for r in results:
        with pytest.raises(InputError, match=r"dofs: unknown DOF 'nope'; the result has y, theta, y_f"):
            r.plot(dofs=["y", "nope"])
    ax = _one_axes()
    results[0].plot(dofs="theta", ax=ax)
    assert _labels(ax) == ["theta [(rad/s²)²/Hz]"]
