"""Figures 2-8 (flmgen/plots/figures.py): decimation, PNG writer, reuse of one figure, zoom insets."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import one_link

import flmgen.plots.figures as figures
from flmgen.plots.figures import _Canvas, decimate, write_figures, write_png
from flmgen.sim.loops import Run

NAMES = ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
MODEL = SimpleNamespace(name="toy", natural_frequencies_hz=(13.4, 36.7), layout=one_link(2))


def synthetic_runs(theta_scale=1.0, seed=0):
    t = np.arange(4001) / 500.0
    x = np.zeros((t.size, 6))
    x[:, 0] = theta_scale * 1.57 * (1 - np.exp(-t))
    x[:, 2] = 0.03 * np.exp(-2 * t) * np.sin(2 * np.pi * 13.4 * t)
    x[:, 4] = 1e-3 * np.exp(-3 * t) * np.sin(2 * np.pi * 36.7 * t)
    u = theta_scale * 5 * np.exp(-3 * t)
    rng = np.random.default_rng(seed)
    ref = np.array([1.57, 0, 0, 0, 0, 0])
    runs = {"sdre": Run("sdre", "sampled", t, u, x, ref, NAMES)}
    for case in ("kf-hub", "kf-full"):
        xhat = x + 1e-5 * rng.standard_normal(x.shape)
        runs[case] = Run(case, "sampled", t, u, x, ref, NAMES, xhat=xhat, y=x[:, :1], measured=(0,))
    return runs


def test_decimate_keeps_every_bins_extremes_in_time_order():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 2, 20001)
    y = np.sin(2 * np.pi * 37 * t) + 0.1 * rng.standard_normal(t.size)
    td, yd = decimate(t, y, 500)
    assert len(td) <= 2 * 500 + 2 and np.all(np.diff(td) > 0)
    assert (td[0], yd[0], td[-1], yd[-1]) == (t[0], y[0], t[-1], y[-1])
    per = -(-t.size // 500)
    for k in range(0, 500, 37):
        sl = slice(k * per, (k + 1) * per)
        inside = (td >= t[sl][0]) & (td <= t[sl][-1])
        assert yd[inside].min() == y[sl].min() and yd[inside].max() == y[sl].max()
    short_t, short_y = decimate(t[:100], y[:100], 500)
    assert short_t is t[:100] or np.array_equal(short_t, t[:100])


def test_decimated_series_draws_the_same_picture():
    t = np.linspace(0, 8, 20001)
    y = 1e-3 * np.exp(-2 * t) * np.sin(2 * np.pi * 36.7 * t) + 2e-6 * np.random.default_rng(0).standard_normal(t.size)
    images = []
    for reduce in (False, True):
        c = _Canvas(two_panels=False)
        c.start("x", "y")
        if reduce:
            c.plot(c.ax, t, y, color="C0")
        else:
            c.ax.plot(t, y, color="C0")
        c.ax.relim()
        c.ax.autoscale_view()
        c.fig.canvas.draw()
        images.append(np.asarray(c.fig.canvas.buffer_rgba())[..., :3].astype(int))
    differs = np.abs(images[0] - images[1]).max(axis=2) > 64
    assert differs.mean() < 0.005, differs.mean()


def test_write_png_round_trips_the_pixels(tmp_path):
    pil = pytest.importorskip("PIL.Image")
    rng = np.random.default_rng(1)
    rgba = rng.integers(0, 256, size=(37, 53, 4), dtype=np.uint8)
    rgba[..., 3] = 255
    write_png(tmp_path / "a.png", rgba)
    back = np.asarray(pil.open(tmp_path / "a.png").convert("RGB"))
    np.testing.assert_array_equal(back, rgba[..., :3])


def test_write_figures_writes_all_seven_with_insets_on_dense_modes(tmp_path, monkeypatch):
    pil = pytest.importorskip("PIL.Image")
    zooms = []
    real_zoom = figures._Canvas.zoom
    monkeypatch.setattr(figures._Canvas, "zoom", lambda self, s, span: (zooms.append(self.ax.get_title()),
                                                                          real_zoom(self, s, span)))
    paths = write_figures(synthetic_runs(), tmp_path, MODEL)
    assert [p.name for p in paths] == ["fig2_control_input.png", "fig3_hub_angle.png", "fig4_mode1.png",
                                       "fig5_mode2.png", "fig6_kf_hub_angle.png", "fig7_kf_mode1.png",
                                       "fig8_kf_mode2.png"]
    sizes = {p.name: pil.open(p).size for p in paths}
    assert sizes["fig2_control_input.png"] == (768, 432) and sizes["fig8_kf_mode2.png"] == (768, 552)
    # 8 s of the 36.7 Hz mode (294 periods) is zoomed, the 13.4 Hz mode (107 periods) is not.
    assert zooms == ["Mode 2 of vibration (SDRE) - model toy",
                     "Mode 2 of vibration (Kalman filter based SDRE) - model toy"]


def test_a_reused_figure_carries_nothing_over(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    write_figures(synthetic_runs(), a, MODEL)
    write_figures(synthetic_runs(theta_scale=3.0), b, MODEL)  # different figures 2, 3 and 6 only
    for name in ("fig4_mode1.png", "fig5_mode2.png", "fig7_kf_mode1.png", "fig8_kf_mode2.png"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "fig2_control_input.png").read_bytes() != (b / "fig2_control_input.png").read_bytes()
    # Without the sdre case (no single-panel figures drawn before) the filter figures are the same.
    c = tmp_path / "c"
    c.mkdir()
    write_figures({"kf-hub": synthetic_runs()["kf-hub"], "kf-full": synthetic_runs()["kf-full"]}, c, MODEL)
    assert (a / "fig8_kf_mode2.png").read_bytes() == (c / "fig8_kf_mode2.png").read_bytes()


def test_the_input_panels_name_each_input_by_its_unit():
    """A motor's input is its armature voltage (V), a joint's a torque (N m): the figure labels say which."""
    from flmgen.model.layout import Layout
    from flmgen.plots.figures import figure_plan

    one = Layout(n_inputs=1, joint_states=(0,), link_mode_states=((2,),), link_lengths=(0.9,),
                 state_names=("theta", "theta_dot", "delta1", "delta1_dot"), input_names=("voltage",),
                 output_names=("theta", "y", "tip_deflection", "tip_x", "tip_y"))
    assert figure_plan(one)[0][0].ylabel == "armature voltage u (V)"
    names = ("theta1", "theta1_dot", "theta2", "theta2_dot", "delta1_1", "delta1_1_dot", "delta2_1", "delta2_1_dot")
    two = Layout(n_inputs=2, joint_states=(0, 2), link_mode_states=((4,), (6,)), link_lengths=(0.9, 0.9),
                 state_names=names, input_names=("tau1", "voltage2"), output_names=())
    labels = [p.ylabel for p in figure_plan(two)[0] if p.stem.startswith("sdre_torque")]
    assert labels == ["joint torque u_1 (N m)", "armature voltage u_2 (V)"]
