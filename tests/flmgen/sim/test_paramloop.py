"""flmgen.sim.parametric_loop: the per-sample compiled closed loop of a parametric model.

References are runs of ordinary (fixed-parameter) models derived at the same parameters, on
the existing compiled path (flmgen.sim.scenario.run_case with the C backend).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flmgen.control.embedded import STATUS, EmbeddedSDRE
from flmgen.errors import ModelError, ParameterError
from flmgen.model.loader import load_model
from flmgen.sim.metrics import run_metrics
from flmgen.sim.parametric_loop import load
from flmgen.sim.scenario import Scenario, run_case

TABLE1 = {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9, "density": 2710.0,
          "second_moment": 5.253e-11, "hub_inertia": 5.8598e-4}
OTHER = {"length": 1.05, "youngs_modulus": 6.5e10, "density": 2800.0, "hub_inertia": 8e-4}


def _toml(p: dict) -> str:
    beam = "\n".join(f"{k} = {p[k]!r}" for k in ("length", "width", "height", "youngs_modulus", "density",
                                                  "second_moment"))
    return f"[beam]\n{beam}\n[hub]\ninertia = {p['hub_inertia']!r}\n"


@pytest.fixture(scope="module")
def folders(derived):
    out = {"param": derived("flm2p", parametric=True)}
    for label, p in (("table1", TABLE1), ("other", {**TABLE1, **OTHER})):
        out[label] = derived(f"fx{label}", _toml(p))
    return out


def _reference(folder, case: str, duration: float, seed: int = 0):
    model = load_model(folder, backend="c")
    run = run_case(model, case, Scenario(reference=math.pi / 2, duration=duration, seed=seed, solver="auto"))
    return run, run_metrics(run, model)


def _agree(res: dict, ref_run, ref_m: dict, rtol: float):
    m = res["metrics"]
    assert res["status"] == "ok", res["message"]
    assert m["settling_time"] == ref_m["settling_time_s"]
    assert m["overshoot"] == pytest.approx(ref_m["overshoot_pct"], rel=rtol, abs=1e-12)
    assert m["peak_torque"] == pytest.approx(ref_m["peak_torque_Nm"], rel=rtol)
    for k, v in enumerate(ref_m["vibration_decay_s"].values()):
        assert m[f"decay_{k + 1}"] == v
    assert m["care_failures"] == ref_m["care_failures"]
    tr = res["trajectory"]
    for key, ref in (("x", ref_run.x), ("u", ref_run.u), ("xhat", ref_run.xhat)):
        if ref is None:
            continue
        err = np.max(np.abs(tr[key] - ref), axis=0) / np.max(np.abs(ref), axis=0)
        assert np.all(err <= rtol), (key, err)
    if ref_run.xhat is not None:
        assert m["estimation_rms"] == pytest.approx(ref_m["estimation_rms"]["theta"], rel=1e-6)


def test_default_params_reproduce_the_fixed_model(folders):
    loop = load(folders["param"])
    res = loop.run({}, case="kf-full", duration=1.0, seed=3, keep_trajectory=True)
    ref_run, ref_m = _reference(folders["table1"], "kf-full", 1.0, seed=3)
    _agree(res, ref_run, ref_m, rtol=1e-8)


def test_other_params_reproduce_a_model_derived_at_them(folders):
    loop = load(folders["param"])
    res = loop.run(OTHER, case="sdre", duration=1.0, keep_trajectory=True)
    ref_run, ref_m = _reference(folders["other"], "sdre", 1.0)
    _agree(res, ref_run, ref_m, rtol=1e-8)
    # and they differ from the defaults' run (the parameters reach the compiled plant and step)
    base = loop.run({}, case="sdre", duration=1.0, keep_trajectory=True)
    assert np.max(np.abs(base["trajectory"]["x"][:, 2] - res["trajectory"]["x"][:, 2])) > 1e-4


def test_diverging_and_invalid_samples_return_a_status(folders):
    loop = load(folders["param"])
    # a beam 1e5 times stiffer: modes near 4 and 12 kHz, beyond what RK4 at 10 kHz can integrate
    res = loop.run({"youngs_modulus": 7.1e15}, case="sdre", duration=0.5)
    assert res["status"] == "diverged" and res["metrics"]["diverged"] is True
    assert "diverged" in res["message"] and res["trajectory"] is None
    assert math.isnan(res["metrics"]["settling_time"])
    res = loop.run({"hub_inertia": 1e-9}, case="kf-hub", duration=0.5)
    assert res["status"] == "diverged"
    # E = 1e40 Pa: modal frequencies near 1e17 Hz; no CARE (nor the origin's) can be certified
    res = loop.run({"youngs_modulus": 1e40}, case="sdre", duration=0.05)
    assert res["status"] == "care_failed" and "no gain to hold" in res["message"]
    assert res["metrics"]["diverged"] is False and res["metrics"]["care_failures"] is None
    for params, key in (({"length": -0.9}, "length"), ({"lenght": 1.0}, "lenght"),
                        ({"density": float("nan")}, "density"), ({"hub_inertia": 1e12}, "hub_inertia")):
        res = loop.run(params, duration=0.1)
        assert res["status"] == "invalid_params" and key in res["message"], res
        assert res["metrics"]["diverged"] is False
    assert loop.run([("length", 1.0)], duration=0.1)["status"] == "invalid_params"
    with pytest.raises(ParameterError, match="case"):
        loop.run({}, case="bogus")
    with pytest.raises(ParameterError, match="duration"):
        loop.run({}, duration=-1.0)


def test_deterministic_and_seeded(folders):
    loop = load(folders["param"])
    p = {"length": 0.95, "payload_mass": 0.0} if "payload_mass" in loop.params else {"length": 0.95}
    a = loop.run(p, case="kf-full", duration=0.5, seed=7)
    b = loop.run(dict(p), case="kf-full", duration=0.5, seed=7)
    assert a == b
    c = loop.run(p, case="kf-full", duration=0.5, seed=8)
    assert c["metrics"]["estimation_rms"] != a["metrics"]["estimation_rms"]


def test_load_is_cached_per_folder_and_content(folders):
    assert load(folders["param"]) is load(str(folders["param"]))
    with pytest.raises(ModelError, match="not parametric"):
        load(folders["table1"])
    with pytest.raises(ModelError):
        load(folders["param"].parent / "missing")


def test_embedded_step_validates_the_parameters_every_call(folders):
    emb = EmbeddedSDRE(folders["param"])
    x, x_ref = np.zeros(6), np.zeros(6)
    x[2] = 1e-3
    x_ref[0] = 1.0
    cfg = emb.paper_sdre_config()
    u0, st = emb.control(cfg, x, x_ref)
    assert st == STATUS["OK"] and u0 != 0.0
    # a fixed model derived at other parameters gives the gain the parametric step computes at them
    fixed = EmbeddedSDRE(folders["other"])
    uf, st = fixed.control(fixed.paper_sdre_config(), x, x_ref)
    emb.set_params(OTHER)
    up, st2 = emb.control(emb.paper_sdre_config(), x, x_ref)
    assert st == st2 == STATUS["OK"] and up == pytest.approx(uf, rel=1e-9) and up != pytest.approx(u0, rel=1e-6)
    for bad in ({"length": -1.0}, {"density": float("inf")}, {"hub_inertia": 1e12}):
        emb.set_params(bad)
        cfg = emb.paper_sdre_config()
        for step in (emb.control, emb.control_held):
            u, st = step(cfg, x, x_ref)
            assert st == STATUS["BAD_CONFIG"] and u == 0.0
        xn, st = emb.kf_step(emb.paper_kf_config(True), x, 0.1, x[[0, 2, 4]], 1e-4)
        assert st == STATUS["BAD_CONFIG"] and np.array_equal(xn, x)
    with pytest.raises(ParameterError, match="unknown parameter"):
        emb.set_params({"colour": 1.0})
    with pytest.raises(ParameterError, match="not parametric"):
        fixed.set_params({})


def test_gravity_payload_damping_sample_matches_a_fixed_model(derived):
    """The vertical-plane step (equilibrium tracking) of a parametric model with every feature."""
    base = {**TABLE1, "payload_mass": 0.1, "payload_inertia": 1e-4, "gravity": 9.81}

    def toml(p):
        return (_toml(p) + f"[payload]\nmass = {p['payload_mass']!r}\ninertia = {p['payload_inertia']!r}\n"
                f"[damping]\nmodal_ratios = {list(p['damping_ratios'])!r}\n[gravity]\ng = {p['gravity']!r}\n"
                "[options]\nforeshortening = true\n")

    sample = {**base, "length": 0.85, "payload_mass": 0.14, "gravity": 9.7, "damping_ratios": [0.02, 0.005]}
    pfolder = derived("gp", toml({**base, "damping_ratios": [0.01, 0.01]}), parametric=True)
    ffolder = derived("gfix", toml(sample))
    change = {k: sample[k] for k in ("length", "payload_mass", "gravity", "damping_ratios")}
    res = load(pfolder).run(change, case="sdre", duration=0.5, reference=1.0, keep_trajectory=True)
    model = load_model(ffolder, backend="c")
    run = run_case(model, "sdre", Scenario(reference=1.0, duration=0.5, seed=0, solver="auto"))
    _agree(res, run, run_metrics(run, model), rtol=1e-8)
