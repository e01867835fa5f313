"""FMUs of parametric models: the physical parameters are FMI parameters (causality parameter, variability
fixed), and the FMU started at other values reproduces a model derived at those values.

The reference is always a fixed (non-parametric) derivation at the same values, its NumPy module
integrated by DOP853 with tight tolerances.
"""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from arms import TABLE1_BEAM
from chain_models import PCHAIN_AT, PCHAIN_AT_TOML, param_chain
from conftest import GENERATED
from scipy.integrate import solve_ivp

from flmgen import load_model
from flmgen.errors import CompilerError
from flmgen.model.cbuild import find_compiler

fmpy = pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
try:
    find_compiler()
except CompilerError as exc:  # pragma: no cover - environment without a C compiler
    pytest.skip(f"no C compiler: {exc}", allow_module_level=True)

from fmpy import simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from flmgen.export.fmu import export_fmu  # noqa: E402

ONE = TABLE1_BEAM + "[payload]\nmass = 0.1\ninertia = 1e-4\n"
#: the FMU's start values and the same link written as a file
AT = {"link1.youngs_modulus": 60e9, "payload.mass": 0.3}
ONE_AT = ONE.replace("youngs_modulus = 71e9", "youngs_modulus = 60e9").replace("mass = 0.1", "mass = 0.3")
STOP = 0.05  # s


@pytest.fixture(scope="module")
def one(derived, tmp_path_factory):
    """(parametric FMU, fixed model at AT) of the Table 1 link with a payload (2 modes)."""
    fmu = export_fmu(derived("fmup", ONE, parametric=True), tmp_path_factory.mktemp("pfmu"))
    return fmu, load_model(derived("fmupat", ONE_AT))


def _variables(fmu) -> dict:
    with zipfile.ZipFile(fmu) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    return {v.get("name"): v for v in root.iter("ScalarVariable")}


def _dop853(model, u, times):
    return solve_ivp(lambda t, x: model.f(x, u), (0.0, times[-1]), np.zeros(model.n_states), method="DOP853",
                     rtol=1e-12, atol=1e-15, t_eval=times).y.T


def _close_runs(res, model, u, what):
    names = list(model.state_names)
    x = np.array([res[n] for n in names]).T
    ref = _dop853(model, u, res["time"])
    err = np.abs(x - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert np.all(err <= 1e-6), f"{what}: relative state errors {err}"
    return x


def test_parametric_fmu_validates_and_its_parameters_are_fmi_parameters(one):
    fmu, _ = one
    assert validate_fmu(str(fmu)) == []
    sv = _variables(fmu)
    for name, start in (("link1.youngs_modulus", 71e9), ("link1.length", 0.9), ("payload.mass", 0.1),
                        ("payload.inertia", 1e-4), ("link1.hub_inertia", 5.8598e-4)):
        v = sv[name]
        assert (v.get("causality"), v.get("variability"), v.get("initial")) == ("parameter", "fixed", "exact")
        assert float(v.find("Real").get("start")) == start
    assert not [n for n in sv if n.startswith("params.")]  # no documentation-only copies


@pytest.mark.numerics
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_parametric_fmu_at_other_values_is_the_model_derived_at_them(one, kind):
    fmu, fixed = one
    extra = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    names = list(fixed.state_names)
    res = simulate_fmu(str(fmu), fmi_type=kind, stop_time=STOP, output_interval=1e-3,
                       start_values={**AT, "tau": 0.2}, output=names + ["y", "tip_deflection"], **extra)
    x = _close_runs(res, fixed, 0.2, kind)
    assert np.allclose(res["y"], fixed.output(x.T)[0], rtol=0, atol=1e-12)
    assert np.allclose(res["tip_deflection"], fixed.tip_deflection(x.T)[0], rtol=0, atol=1e-14)
    # the defaults are another arm (the comparison sees the start values)
    res0 = simulate_fmu(str(fmu), fmi_type=kind, stop_time=STOP, output_interval=1e-3, start_values={"tau": 0.2},
                        output=names, **extra)
    assert np.abs(res0["delta1"] - res["delta1"]).max() > 1e-3 * np.abs(res["delta1"]).max()


def test_invalid_parameters_fail_initialisation_naming_the_problem(one, fmu_messages):
    fmu, _ = one
    messages, logger = fmu_messages
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        simulate_fmu(str(fmu), stop_time=0.01, start_values={"link1.length": -0.9}, logger=logger)
    assert any("the parameters are invalid" in m and "NOT_POSITIVE" in m for m in messages), messages


def test_a_fixed_parameter_cannot_change_after_initialisation(one, tmp_path, fmu_messages):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.simulation import instantiate_fmu

    fmu_path, _ = one
    messages, logger = fmu_messages
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = instantiate_fmu(extract(str(fmu_path), unzipdir=str(tmp_path / "x")), md, fmi_type="CoSimulation",
                          logger=logger)
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr["payload.mass"]], [0.3])  # before initialisation ends: fine
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    try:
        with pytest.raises(FMICallException):
            fmu.setReal([vr["payload.mass"]], [0.4])
        assert fmu.getReal([vr["payload.mass"]]) == [0.3]
        assert any("can only be set before initialization ends" in m for m in messages), messages
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_directional_derivatives_at_other_values_match_finite_differences(one, derived, tmp_path):
    """At another length the output gradients (y = theta + v(L)/L) are those of the new length."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    from flmgen.model.numpy_import import import_numpy_module

    fmu_path, _ = one
    folder = derived("fmup", ONE, parametric=True)
    pm = import_numpy_module(folder, folder.name)
    params = {**AT, "link1.length": 0.8}
    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(fmu_path), unzipdir=str(tmp_path / "x")),
                    modelIdentifier=folder.name, instanceName="dd")
    names = list(pm.STATE_NAMES)
    x, u = np.array([0.7, -1.3, 0.004, 0.2, -0.0007, 0.05]), 0.3
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr[n] for n in names] + [vr["tau"]] + [vr[k] for k in params], [*x, u, *params.values()])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    unknowns = [vr[f"der({n})"] for n in names] + [vr["y"], vr["tip_deflection"]]
    knowns = [vr[n] for n in names] + [vr["tau"]]

    def g(z):
        return np.concatenate([pm.f(z[:-1], z[-1], params), pm.output(z[:-1], params),
                               pm.tip_deflection(z[:-1], params)])

    z0 = np.concatenate([x, [u]])
    steps = np.array([1e-6, 1e-6, 1e-8, 1e-6, 1e-8, 1e-6, 1e-6])
    fd = np.empty((len(unknowns), len(knowns)))
    for j, h in enumerate(steps):
        e = np.zeros(len(knowns))
        e[j] = h
        fd[:, j] = (g(z0 + e) - g(z0 - e)) / (2 * h)
    try:
        for j in range(len(knowns)):  # column by column: the output rows are exact, the derivative rows FD
            seed = np.zeros(len(knowns))
            seed[j] = 1.0
            got = np.array(fmu.getDirectionalDerivative(unknowns, knowns, seed.tolist()))
            assert np.allclose(got, fd[:, j], rtol=1e-6, atol=1e-6 * np.abs(fd).max()), j
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_parametric_closed_loop_fmu_runs_the_compiled_loop_at_its_parameters(derived, tmp_path):
    """The closed-loop FMU started at AT is flmgen's compiled closed loop of the model bound at AT."""
    from flmgen.sim.parametric_loop import load
    from flmgen.sim.scenario import Scenario, run_case

    folder = derived("fmup", ONE, parametric=True)
    loop = export_fmu(folder, tmp_path, controller=True)
    assert validate_fmu(str(loop)) == []
    run = run_case(load(folder).model(AT), "sdre", Scenario(solver="fast", duration=0.1))
    res = simulate_fmu(str(loop), stop_time=0.1, output_interval=2e-3, output=["theta", "delta1", "u"],
                       start_values=AT)
    assert np.allclose(res["theta"], run.x[:, 0], rtol=0, atol=1e-9)
    assert np.allclose(res["delta1"], run.x[:, 2], rtol=0, atol=1e-9 * np.abs(run.x[:, 2]).max())
    assert np.allclose(res["u"], run.u[:, 0], rtol=0, atol=1e-9)


@pytest.mark.numerics
def test_parametric_chain_fmu_at_other_values_is_the_chain_derived_at_them(derived, tmp_path):
    fmu = export_fmu(derived("pchain", param_chain(), n_modes=2, parametric=True), tmp_path)
    assert validate_fmu(str(fmu)) == []
    sv = _variables(fmu)
    assert sv["link2.damping_ratios_1"].get("causality") == "parameter"
    fixed = load_model(derived("fchain", PCHAIN_AT_TOML, n_modes=2))
    start = {k: v for k, v in PCHAIN_AT.items() if k != "link2.damping_ratios"}
    start["link2.damping_ratios_1"] = PCHAIN_AT["link2.damping_ratios"][0]
    u = np.array([0.3, -0.2])
    res = simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=STOP, output_interval=1e-3,
                       relative_tolerance=1e-10, start_values={**start, "tau1": u[0], "tau2": u[1]},
                       output=list(fixed.state_names) + ["y2"])
    x = _close_runs(res, fixed, u, "chain")
    assert np.allclose(res["y2"], fixed.output(x.T)[1], rtol=0, atol=1e-12)


@pytest.mark.numerics
def test_arm2_model_exchange_matches_the_numpy_module(tmp_path):
    """generated/arm2 through Model Exchange (CVode; the Co-Simulation path is in test_fmu.py)."""
    fmu = export_fmu(GENERATED / "arm2", tmp_path)
    model = load_model(GENERATED / "arm2")
    u = np.array([0.3, -0.2])
    res = simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=STOP, output_interval=1e-3,
                       relative_tolerance=1e-10, start_values={"tau1": u[0], "tau2": u[1]},
                       output=list(model.state_names))
    _close_runs(res, model, u, "arm2 ME")
