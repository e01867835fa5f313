"""``flmgen export-fmu``: the FMUs validate with fmpy and reproduce the NumPy model and the compiled closed loop."""

from __future__ import annotations

import json
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from arms import TABLE1_BEAM
from click.testing import CliRunner
from conftest import GENERATED
from scipy.integrate import solve_ivp

from flmgen import load_model
from flmgen.errors import CompilerError, ParameterError
from flmgen.model.cbuild import STRICT_FLAGS, build_shared, find_compiler

fmpy = pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
try:
    find_compiler()
except CompilerError as exc:  # pragma: no cover - environment without a C compiler
    pytest.skip(f"no C compiler: {exc}", allow_module_level=True)

from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from flmgen.control.kalman import NO_NOISE  # noqa: E402
from flmgen.export.fmu import export_fmu  # noqa: E402
from flmgen.sim.metrics import settling_time  # noqa: E402
from flmgen.sim.scenario import Scenario, run_case  # noqa: E402

PULSE = 0.5      # N m
PULSE_END = 0.02  # s
STOP = 0.1       # s


@pytest.fixture(scope="module")
def plant_fmu(tmp_path_factory):
    return export_fmu(GENERATED / "flm2", tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="module")
def loop_fmu(tmp_path_factory):
    return export_fmu(GENERATED / "flm2", tmp_path_factory.mktemp("fmu_cl"), controller=True)


def _reference(model, times):
    """The torque pulse integrated by DOP853 on the NumPy module, in two pieces (no step inside one)."""
    x0 = np.zeros(model.n_states)
    a = solve_ivp(lambda t, x: model.f(x, PULSE), (0.0, PULSE_END), x0, method="DOP853", rtol=1e-12, atol=1e-15,
                  dense_output=True)
    b = solve_ivp(lambda t, x: model.f(x, 0.0), (PULSE_END, STOP), a.y[:, -1], method="DOP853", rtol=1e-12,
                  atol=1e-15, dense_output=True)
    return np.array([a.sol(t) if t <= PULSE_END else b.sol(t) for t in times])


def test_both_fmus_validate(plant_fmu, loop_fmu, tmp_path):
    assert validate_fmu(str(plant_fmu)) == []
    assert validate_fmu(str(loop_fmu)) == []
    filt = export_fmu(GENERATED / "flm2_hub", tmp_path, controller=True, filter="full", control_rate=5000.0)
    assert validate_fmu(str(filt)) == []


def test_plant_description_lists_every_state_output_and_parameter(plant_fmu):
    model = load_model(GENERATED / "flm2")
    with zipfile.ZipFile(plant_fmu) as zf:
        names = set(zf.namelist())
        root = ET.fromstring(zf.read("modelDescription.xml"))
    assert {"binaries/linux64/flm2.so", "sources/flm2.c", "sources/flm2.h", "sources/flm2_fmi2.c",
            "sources/fmi2Functions.h", "sources/fmi2FunctionTypes.h", "sources/fmi2TypesPlatform.h"} <= names
    assert root.find("ModelExchange") is not None and root.find("CoSimulation") is not None
    sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
    for name, unit in zip(model.state_names, model.module.STATE_UNITS):
        assert sv[name].find("Real").get("unit") == unit
        assert sv[f"der({name})"].find("Real").get("derivative") is not None
    assert sv["tau"].get("causality") == "input"
    outputs = {n for n, v in sv.items() if v.get("causality") == "output"}
    assert outputs == {"theta", "y", "tip_deflection"} | {f"delta{i + 1}" for i in range(model.n_modes)}
    link = json.loads((GENERATED / "flm2" / "model.json").read_text())["arm"]["links"][0]
    documented = {n[len("params."):] for n in sv if n.startswith("params.")}
    assert documented == {f"link1.{k}" for k in link if k != "modes"}
    for k, v in link.items():
        if k == "modes":
            continue
        p = sv[f"params.link1.{k}"]
        assert (p.get("causality"), p.get("variability")) == ("local", "constant")
        assert float(p.find("Real").get("start")) == v
    ms = root.find("ModelStructure")
    assert len(ms.find("Derivatives")) == model.n_states
    assert len(ms.find("Outputs")) == len(outputs)


def test_the_archive_is_deterministic(plant_fmu, tmp_path):
    again = export_fmu(GENERATED / "flm2", tmp_path)
    with zipfile.ZipFile(plant_fmu) as a, zipfile.ZipFile(again) as b:
        assert a.read("modelDescription.xml") == b.read("modelDescription.xml")
        assert a.read("sources/flm2_fmi2.c") == b.read("sources/flm2_fmi2.c")


def test_wrapper_compiles_with_the_strict_flags(plant_fmu, loop_fmu, tmp_path):
    for fmu, ident, extra in ((plant_fmu, "flm2", ()), (loop_fmu, "flm2_closed_loop", ("flm2_sdre.c",))):
        src = tmp_path / ident
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(src, [n for n in zf.namelist() if n.startswith("sources/")])
        srcs = [src / "sources" / f"{ident}_fmi2.c", src / "sources" / "flm2.c"]
        srcs += [src / "sources" / e for e in extra]
        build_shared(srcs, f"strict_{ident}", flags=STRICT_FLAGS, include_dirs=[src / "sources"], directory=tmp_path)


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_torque_pulse_matches_the_numpy_module(plant_fmu, kind):
    model = load_model(GENERATED / "flm2")
    names = list(model.state_names)
    signal = np.array([(0.0, PULSE), (PULSE_END, PULSE), (PULSE_END, 0.0), (STOP, 0.0)],
                      dtype=[("time", float), ("tau", float)])
    extra = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    res = simulate_fmu(str(plant_fmu), fmi_type=kind, stop_time=STOP, output_interval=1e-3, input=signal,
                       output=names + ["y", "tip_deflection"], **extra)
    x = np.array([res[n] for n in names]).T
    ref = _reference(model, res["time"])
    scale = np.abs(ref).max(axis=0)
    assert np.all(scale > 0)
    assert np.all(np.abs(x - ref).max(axis=0) <= 1e-6 * scale), np.abs(x - ref).max(axis=0) / scale
    # the outputs are the model's own output functions of the state
    assert np.allclose(res["y"], model.output(x.T)[0], rtol=0, atol=1e-12)
    assert np.allclose(res["tip_deflection"], model.tip_deflection(x.T)[0], rtol=0, atol=1e-14)
    assert abs(res["theta"][-1]) > 1e-3  # the pulse moved the hub


def test_directional_derivatives_match_finite_differences(plant_fmu, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    model = load_model(GENERATED / "flm2")
    md = read_model_description(str(plant_fmu))
    unzipped = extract(str(plant_fmu), unzipdir=str(tmp_path / "x"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="flm2", instanceName="dd")
    x = np.array([0.7, -1.3, 0.004, 0.2, -0.0007, 0.05])
    u = 0.3
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr[n] for n in model.state_names], x.tolist())  # start values of the states
    fmu.setReal([vr["tau"]], [u])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    names = list(model.state_names)
    unknowns = [vr[f"der({n})"] for n in names] + [vr["y"], vr["tip_deflection"], vr["theta"]]
    knowns = [vr[n] for n in names] + [vr["tau"]]

    def g(z):
        xx, uu = z[:-1], z[-1]
        return np.concatenate([model.f(xx, uu), model.output(xx), model.tip_deflection(xx), [xx[0]]])

    z0 = np.concatenate([x, [u]])
    steps = np.concatenate([np.full(2, 1e-6), np.tile([1e-8, 1e-6], 2), [1e-6]])
    fd = np.empty((len(unknowns), len(knowns)))
    for j in range(len(knowns)):
        e = np.zeros(len(knowns))
        e[j] = steps[j]
        fd[:, j] = (g(z0 + e) - g(z0 - e)) / (2 * steps[j])
    seed = np.random.default_rng(3).normal(size=len(knowns))
    got = np.array(fmu.getDirectionalDerivative(unknowns, knowns, seed.tolist()))
    want = fd @ seed
    fmu.terminate()
    fmu.freeInstance()
    assert np.allclose(got, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())


def test_closed_loop_fmu_reproduces_the_compiled_paper_scenario(loop_fmu):
    model = load_model(GENERATED / "flm2", backend="c")
    run = run_case(model, "sdre", Scenario(solver="fast"))
    res = simulate_fmu(str(loop_fmu), stop_time=8.0, output_interval=1e-3, output=["theta", "u"],
                       start_values={"theta_ref": 1.57})
    ts_run = settling_time(run.t, run.x[:, 0], 1.57)
    ts_fmu = settling_time(res["time"], res["theta"], 1.57)
    peak_run, peak_fmu = np.abs(run.u).max(), np.abs(res["u"]).max()
    assert abs(ts_fmu - ts_run) <= 0.01
    assert abs(peak_fmu - peak_run) <= 1e-3 * peak_run
    assert 3.5 < ts_fmu < 4.5 and 5.0 < peak_fmu < 6.5  # the paper scenario's values (3.92 s, 5.62 N m)
    # the same per-sample calls: identical trajectories on the common time grid
    at = {round(t, 6): i for i, t in enumerate(res["time"])}
    k = np.array([at[round(t, 6)] for t in run.t])
    assert np.allclose(res["theta"][k], run.x[:, 0], rtol=0, atol=1e-9)
    assert np.allclose(res["u"][k], run.u[:, 0], rtol=0, atol=1e-9)


def test_closed_loop_with_the_filter_matches_the_compiled_noise_free_loop(tmp_path):
    fmu = export_fmu(GENERATED / "flm2", tmp_path, controller=True, filter="hub")
    model = load_model(GENERATED / "flm2", backend="c")
    run = run_case(model, "kf-hub", Scenario(solver="fast", noise=NO_NOISE, duration=1.0))
    res = simulate_fmu(str(fmu), stop_time=1.0, output_interval=2e-3, output=["theta", "u", "theta_hat"])
    assert np.allclose(res["theta"], run.x[:, 0], rtol=0, atol=1e-9)
    assert np.allclose(res["theta_hat"], run.xhat[:, 0], rtol=0, atol=1e-9)
    assert np.allclose(res["u"], run.u[:, 0], rtol=0, atol=1e-9)


def test_closed_loop_rejects_a_step_that_is_not_a_multiple_of_the_control_period(loop_fmu):
    with pytest.raises(Exception, match="fmi2DoStep"):
        simulate_fmu(str(loop_fmu), stop_time=0.01, output_interval=1.5e-4)


def _slave(fmu_path, tmp_path, logger):
    """A Co-Simulation instance of *fmu_path*, initialised at t = 0, logging through *logger*."""
    from fmpy import extract, read_model_description
    from fmpy.simulation import instantiate_fmu

    md = read_model_description(str(fmu_path))
    unzipped = extract(str(fmu_path), unzipdir=str(tmp_path / "x"))
    fmu = instantiate_fmu(unzipped, md, fmi_type="CoSimulation", logger=logger)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu


@pytest.mark.parametrize("which", ["plant", "closed_loop"])
def test_do_step_at_another_communication_point_is_an_error(plant_fmu, loop_fmu, tmp_path, which, fmu_messages):
    """FMI 2.0: a step starts at the current time (the last step's end); another point is fmi2Error, logged."""
    from fmpy.fmi1 import FMICallException

    messages, logger = fmu_messages
    fmu = _slave(plant_fmu if which == "plant" else loop_fmu, tmp_path, logger)
    fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
    for wrong in (0.5, 1e-3, 0.0):
        with pytest.raises(FMICallException):
            fmu.doStep(currentCommunicationPoint=wrong, communicationStepSize=1e-3)
    assert sum("is not the current time" in m for m in messages) == 3, messages
    fmu.doStep(currentCommunicationPoint=2e-3, communicationStepSize=1e-3)  # the right point still works
    fmu.terminate()
    fmu.freeInstance()


def test_cli_writes_the_archive_and_reports_errors(tmp_path):
    from flmgen.cli.main import main

    runner = CliRunner()
    ok = runner.invoke(main, ["export-fmu", "--model", str(GENERATED / "flm2"), "--out", str(tmp_path / "o")])
    assert ok.exit_code == 0, ok.output
    assert (tmp_path / "o" / "flm2.fmu").is_file()
    assert ok.output.strip().endswith("flm2.fmu")
    bad = runner.invoke(main, ["export-fmu", "--model", "no_such_model", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2 and "error:" in bad.output and "Traceback" not in bad.output
    assert not (tmp_path / "b").exists()
    opt = runner.invoke(main, ["export-fmu", "--filter", "hub", "--out", str(tmp_path / "c")])
    assert opt.exit_code == 2 and "--controller" in opt.output


def test_cli_without_a_compiler_is_an_error(tmp_path, monkeypatch):
    from flmgen.cli.main import main

    monkeypatch.setenv("CC", str(tmp_path / "no-cc"))
    res = CliRunner().invoke(main, ["export-fmu", "--model", str(GENERATED / "flm2"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "no C compiler" in res.output
    assert not (tmp_path / "o").exists()


FEATURES_TOML = TABLE1_BEAM + """
[payload]
mass = 0.1
inertia = 1e-4

[damping]
modal_ratios = [0.01, 0.02]

[gravity]
g = 9.81
"""


def test_a_model_with_payload_damping_and_gravity(tmp_path, derived):
    """Every feature on (the closed loop then tracks about the gravity equilibrium inside the embedded step)."""
    folder = derived("feat2", FEATURES_TOML, family="hub-exact")
    plant = export_fmu(folder, tmp_path / "out")
    loop = export_fmu(folder, tmp_path / "out", controller=True)
    assert validate_fmu(str(plant)) == [] and validate_fmu(str(loop)) == []
    with zipfile.ZipFile(plant) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
    assert float(sv["params.link1.modal_ratios_2"].find("Real").get("start")) == 0.02
    assert float(sv["params.payload_mass"].find("Real").get("start")) == 0.1

    model = load_model(folder)
    names = list(model.state_names)
    res = simulate_fmu(str(plant), stop_time=0.05, output_interval=1e-3, relative_tolerance=1e-10,
                       start_values={"tau": 0.2}, output=names)
    ref = solve_ivp(lambda t, x: model.f(x, 0.2), (0.0, 0.05), np.zeros(len(names)), method="DOP853", rtol=1e-12,
                    atol=1e-15, t_eval=res["time"]).y.T
    x = np.array([res[n] for n in names]).T
    assert np.all(np.abs(x - ref).max(axis=0) <= 1e-6 * np.abs(ref).max(axis=0))

    run = run_case(load_model(folder, backend="c"), "sdre", Scenario(solver="fast", duration=0.5))
    res = simulate_fmu(str(loop), stop_time=0.5, output_interval=2e-3, output=["theta", "u"])
    assert np.allclose(res["theta"], run.x[:, 0], rtol=0, atol=1e-9)
    assert np.allclose(res["u"], run.u[:, 0], rtol=0, atol=1e-9)


def test_a_file_flmgen_did_not_write_is_never_replaced(tmp_path):
    mine = tmp_path / "flm2.fmu"
    mine.write_text("not an FMU")
    with pytest.raises(ParameterError, match="not written by flmgen"):
        export_fmu(GENERATED / "flm2", tmp_path)
    assert mine.read_text() == "not an FMU"
    mine.unlink()
    first = export_fmu(GENERATED / "flm2", tmp_path)
    assert export_fmu(GENERATED / "flm2", tmp_path) == first  # its own FMU is replaced
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flm2.fmu"]  # no temporary file left


def test_without_fmpy_the_export_says_pip_install_fmpy(tmp_path, monkeypatch):
    import sys

    from flmgen.cli.main import main

    monkeypatch.setitem(sys.modules, "fmpy", None)  # import fmpy -> ImportError
    res = CliRunner().invoke(main, ["export-fmu", "--model", str(GENERATED / "flm2"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "pip install fmpy" in res.output
    assert not (tmp_path / "o").exists()


def test_a_two_link_arm_exports_both_fmus(tmp_path):
    """generated/arm2 (two links, two torques): inputs tau1, tau2, outputs per link; the plant reproduces the
    NumPy model, its outputs are the model's, and the closed loop the compiled run (one reference per joint)."""
    from flmgen.cli.main import main

    res = CliRunner().invoke(main, ["export-fmu", "--model", str(GENERATED / "arm2"), "--out", str(tmp_path / "f")])
    assert res.exit_code == 0, res.output
    plant = tmp_path / "f" / "arm2.fmu"
    loop = export_fmu(GENERATED / "arm2", tmp_path / "f", controller=True)
    assert validate_fmu(str(plant)) == [] and validate_fmu(str(loop)) == []
    with zipfile.ZipFile(plant) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    sv = {v.get("name"): v for v in root.iter("ScalarVariable")}
    model = load_model(GENERATED / "arm2")
    assert [n for n, v in sv.items() if v.get("causality") == "input"] == ["tau1", "tau2"]
    outputs = {n for n, v in sv.items() if v.get("causality") == "output"}
    assert outputs == {"y1", "y2", "tip_deflection1", "tip_deflection2", "theta1", "theta2",
                       "delta1_1", "delta1_2", "delta2_1", "delta2_2"}
    names = list(model.state_names)
    signal = np.array([(0.0, 0.3, -0.2), (0.05, 0.3, -0.2)], dtype=[("time", float), ("tau1", float), ("tau2", float)])
    res = simulate_fmu(str(plant), stop_time=0.05, output_interval=1e-3, relative_tolerance=1e-10, input=signal,
                       output=names + ["y1", "y2", "tip_deflection2"])
    u = np.array([0.3, -0.2])
    ref = solve_ivp(lambda t, x: model.f(x, u), (0.0, 0.05), np.zeros(len(names)), method="DOP853", rtol=1e-12,
                    atol=1e-15, t_eval=res["time"]).y.T
    x = np.array([res[n] for n in names]).T
    assert np.all(np.abs(x - ref).max(axis=0) <= 1e-6 * np.abs(ref).max(axis=0))
    y = model.output(x.T)
    assert np.allclose(res["y1"], y[0], rtol=0, atol=1e-12) and np.allclose(res["y2"], y[1], rtol=0, atol=1e-12)
    assert np.allclose(res["tip_deflection2"], model.tip_deflection(x.T)[1], rtol=0, atol=1e-14)
    refs = (1.2, -0.6)
    run = run_case(load_model(GENERATED / "arm2", backend="c"), "sdre",
                   Scenario(reference=refs, solver="fast", duration=0.2))
    res = simulate_fmu(str(loop), stop_time=0.2, output_interval=2e-3, output=["theta1", "theta2", "u1", "u2"],
                       start_values={"theta1_ref": refs[0], "theta2_ref": refs[1]})
    for j, n in enumerate(("theta1", "theta2")):
        assert np.allclose(res[n], run.x[:, model.layout.joint_states[j]], rtol=0, atol=1e-9)
        assert np.allclose(res[f"u{j + 1}"], run.u[:, j], rtol=0, atol=1e-9)
