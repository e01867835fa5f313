"""The Section 6 scenario (flmgen/sim/scenario.py, loops.py, metrics.py, figures.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flmgen.atomic import MARKER, marker_text
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import SimulationError
from flmgen.model.loader import load_model
from flmgen.sim.loops import LoopOptions, run_continuous, run_sampled
from flmgen.sim.metrics import decay_time, overshoot_pct, settling_time
from flmgen.sim.scenario import Scenario, run_case, run_scenario, write_outputs


@pytest.fixture(scope="module")
def model():
    return load_model("flm2")


@pytest.fixture(scope="module")
def sdre_run(model):
    return run_case(model, "sdre", Scenario(duration=5.0))


def test_metric_helpers_on_known_signals():
    t = np.linspace(0, 10, 10001)
    y = 1 - np.exp(-t)  # first order: 2 % band at ln(50) = 3.912 s, no overshoot
    assert settling_time(t, y, 1.0) == pytest.approx(np.log(50), abs=2e-3)
    assert overshoot_pct(y, 0.0, 1.0) == 0.0
    assert overshoot_pct(np.array([0, 1.2, 1.0]), 0.0, 1.0) == pytest.approx(20.0)
    d = np.exp(-t) * np.cos(20 * t)
    assert decay_time(t, d) == pytest.approx(np.log(50), abs=0.2)


def test_section_6_1_claims_on_the_default_model(sdre_run, model):
    """Figure 3: 1.57 rad in about 4 s without overshoot; modes damped in about 1.5 s."""
    from flmgen.sim.metrics import run_metrics

    m = run_metrics(sdre_run, model)
    assert m["settling_time_s"] <= 4.2
    assert m["overshoot_pct"] < 0.5
    for mode, t in m["vibration_decay_s"].items():
        assert t <= 1.6, (mode, t)
    assert m["care_failures"] == 0
    assert abs(sdre_run.x[-1, 0] - 1.57) < 0.02 * 1.57


def test_sampled_loop_matches_continuous(model):
    ref = np.zeros(6)
    ref[0] = 1.57
    opts = LoopOptions(record_rate_hz=1000.0)
    cont = run_continuous(model, SDRERegulator(model), ref, 0.2, options=LoopOptions(record_rate_hz=1000.0,
                                                                                   rtol=1e-9, atol=1e-12))
    samp = run_sampled(model, SDRERegulator(model), ref, 0.2, options=opts)
    assert np.abs(samp.x[:, 0] - cont.x[:, 0]).max() < 1e-4
    # the first held sample (0.1 ms of the initial 5.6 N m) leaves a 2e-5 m offset in delta1 that then decays
    assert np.abs(samp.x[:, 2] - cont.x[:, 2]).max() < 1e-3 * np.abs(cont.x[:, 2]).max()
    assert np.abs(samp.u[5:] - cont.u[5:]).max() < 0.02


def test_slow_sampled_loop_diverges_with_advice(model):
    ref = np.zeros(6)
    ref[0] = 1.57
    with pytest.raises(SimulationError, match="use --control-rate [0-9]+"):
        run_sampled(model, SDRERegulator(model), ref, 0.05, options=LoopOptions(control_rate_hz=2000.0))


def test_outputs_are_written_atomically(model, tmp_path, monkeypatch):
    scen = Scenario(duration=0.02, options=LoopOptions(control_rate_hz=5000.0, record_rate_hz=1000.0))
    runs = run_scenario(model, ("sdre", "kf-hub", "kf-full"), scen)
    out = tmp_path / "res"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    (out / MARKER).write_text(marker_text())  # an earlier flmgen output: may be replaced whole
    metrics = write_outputs(model, runs, scen, out)
    assert not (out / "stale.txt").exists()
    header = (out / "kf-full.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "u"] and header[2:8] == list(model.state_names)
    assert header[8:] == [f"{n}_hat" for n in model.state_names]
    assert (out / "sdre.csv").read_text().splitlines()[0].split(",") == ["t", "u", *model.state_names]
    data = np.loadtxt(out / "kf-hub.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, 2:8], runs["kf-hub"].x, rtol=1e-9)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc == json.loads(json.dumps(metrics))
    for case in ("sdre", "kf-hub", "kf-full"):
        c = doc["cases"][case]
        for key in ("settling_time_s", "overshoot_pct", "peak_torque_Nm", "peak_delta_m", "vibration_decay_s",
                    "care_solves", "care_failures", "wall_s"):
            assert key in c
    assert set(doc["cases"]["kf-full"]["estimation_rms"]) == set(model.state_names)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == ["fig2_control_input.png", "fig3_hub_angle.png", "fig4_mode1.png", "fig5_mode2.png",
                    "fig6_kf_hub_angle.png", "fig7_kf_mode1.png", "fig8_kf_mode2.png"]

    import flmgen.plots.figures

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(flmgen.plots.figures, "write_figures", boom)
    with pytest.raises(RuntimeError):
        write_outputs(model, runs, scen, out)
    assert (out / "metrics.json").exists()  # the previous result is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["res"]  # no temporary folder left behind


def test_torque_saturation_and_gain_hold_options(model):
    ref = np.zeros(6)
    ref[0] = 1.57
    reg = SDRERegulator(model)
    run = run_sampled(model, reg, ref, 0.02, options=LoopOptions(u_max=1.0, gain_every=4, record_rate_hz=5000.0))
    assert np.abs(run.u).max() == pytest.approx(1.0)
    assert run.stats["sdre_care_solves"] == len(range(0, 201, 4))  # 10 kHz, gains every 4th of 201 samples


def test_same_seed_same_scenario_numbers(model):
    scen = Scenario(duration=0.01, seed=7)
    a = run_case(model, "kf-hub", scen)
    b = run_case(model, "kf-hub", scen)
    np.testing.assert_array_equal(a.xhat, b.xhat)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_the_layout_is_read_once_when_the_model_is_loaded(backend, monkeypatch, tmp_path):
    """A whole simulate (every case, metrics, CSV, figures) reads the layout the model carries: layout_of
    runs once, when the model is loaded, and never again."""
    import flmgen.model.loader as loader
    from flmgen.model.layout import layout_of

    calls = []
    monkeypatch.setattr(loader, "layout_of", lambda module: calls.append(module) or layout_of(module))
    m = load_model("flm2", backend=backend)
    assert len(calls) == 1 and m.layout.n_inputs == 1
    scenario = Scenario(duration=0.01, loop="sampled", options=LoopOptions(record_rate_hz=1000.0))
    runs = run_scenario(m, ("sdre", "kf-hub", "kf-full"), scenario)
    write_outputs(m, runs, scenario, tmp_path / "out", figures=True)
    assert len(calls) == 1


def test_one_metrics_schema_for_every_model():
    """One link or two: the same keys, per joint and per link plus the summary over them."""
    from flmgen.sim.metrics import run_metrics

    keys = {}
    for name, ref in (("flm2", 1.0), ("arm2", (1.0, -0.5))):
        m = load_model(name)
        run = run_case(m, "kf-full", Scenario(reference=ref, duration=0.01, loop="sampled",
                                              options=LoopOptions(record_rate_hz=1000.0)))
        metrics = run_metrics(run, m)
        keys[name] = set(metrics)
        assert list(metrics["joints"]) == list(m.layout.joint_names)
        assert list(metrics["links"]) == [str(k + 1) for k in range(m.n_links)]
        joint = metrics["joints"][m.layout.joint_names[0]]
        assert set(joint) == {"reference_rad", "settling_time_s", "overshoot_pct", "final_theta_rad", "peak_torque_Nm"}
        assert metrics["peak_torque_Nm"] == max(j["peak_torque_Nm"] for j in metrics["joints"].values())
        assert metrics["peak_torque_Nm"] == np.abs(run.u).max()
        assert set(metrics["peak_delta_m"]) == {m.state_names[i] for i in m.layout.mode_states}
    assert keys["flm2"] == keys["arm2"]
    assert {"joints", "links", "settling_time_s", "peak_tip_deflection_m", "estimation_rms"} <= keys["flm2"]
