"""Parametric drive and geometry: the joints' elastic joint, friction and DC motor, the hub radii, the payload
offset and a locked joint's angle as run-time parameters (``flmgen derive --parametric``).

The reference is an ordinary (fixed) derivation of the same arm at the same values, with its own constants;
the parametric model is bound at those values by their names (``link1.joint_stiffness``,
``link2.torque_constant``, ``link1.hub_radius``, ``payload.offset_a``, ``link2.angle``, ...), in NumPy and in C.
"""

from __future__ import annotations

import ctypes
import json

import numpy as np
import pytest
from arms import TABLE1_LINK
from bounds import solve_agreement
from conftest import import_generated

from flmgen.errors import ParameterError
from flmgen.model.cbuild import build_shared

pytestmark = pytest.mark.numerics

#: joint 1: elastic joint, viscous and Coulomb friction, a geared DC motor; joint 2: viscous friction and a motor
DRIVE = ({"joint_stiffness": 40.0, "joint_damping": 0.02, "rotor_inertia": 2e-3, "viscous_friction": 0.004,
          "coulomb_friction": 0.01, "coulomb_smoothing": 0.02, "motor_torque_constant": 0.05,
          "motor_back_emf": 0.06, "motor_resistance": 2.0, "motor_gear_ratio": 5.0},
         {"joint_mass": 0.1, "viscous_friction": 0.002, "motor_torque_constant": 0.04, "motor_back_emf": 0.05,
          "motor_resistance": 3.0})
#: the drive model's parameters at other values: every drive parameter changed, and a beam's
DRIVE_AT = {"link1.joint_stiffness": 55.0, "link1.joint_damping": 0.035, "link1.rotor_inertia": 3.1e-3,
            "link1.viscous_friction": 0.007, "link1.coulomb_friction": 0.016, "link1.coulomb_smoothing": 0.05,
            "link1.torque_constant": 0.07, "link1.back_emf": 0.045, "link1.resistance": 1.6, "link1.gear_ratio": 7.0,
            "link2.viscous_friction": 0.0031, "link2.torque_constant": 0.033, "link2.back_emf": 0.071,
            "link2.resistance": 2.4, "link2.gear_ratio": 2.5, "link2.length": 0.7}
#: the geometry model: hub radii on both links, an offset payload, joint 2 locked
GEOMETRY = ({"hub_radius": 0.05}, {"hub_radius": 0.02, "joint_mass": 0.1, "locked": True, "angle": 0.4})
GEOMETRY_AT = {"link1.hub_radius": 0.08, "link2.hub_radius": 0.031, "link2.angle": -0.7,
               "payload.offset_a": 0.045, "payload.offset_b": -0.02, "payload.mass": 0.15}
PAYLOAD = {"mass": 0.1, "inertia": 1e-4, "offset": [0.03, 0.01]}

#: the [[link]] key of each run-time parameter field where they differ
_LINK_KEY = {"torque_constant": "motor_torque_constant", "back_emf": "motor_back_emf",
             "resistance": "motor_resistance", "gear_ratio": "motor_gear_ratio"}


def _toml(links, payload=None, at=None) -> str:
    """The arm file of *links* (dicts of [[link]] keys appended to Table 1's link) and *payload*, with the
    run-time parameter values *at* written in."""
    links = [dict(link) for link in links]
    payload = dict(payload or {})
    for name, value in (at or {}).items():
        head, field = name.split(".")
        if head == "payload":
            if field.startswith("offset_"):
                payload["offset"][{"offset_a": 0, "offset_b": 1}[field]] = value
            else:
                payload[field] = value
        else:
            links[int(head[4:]) - 1][_LINK_KEY.get(field, field)] = value
    out = ""
    for link in links:
        body = TABLE1_LINK
        for key, value in link.items():
            if key + " = " in body:
                body = body.replace(next(ln for ln in body.splitlines() if ln.startswith(key + " = ")),
                                    f"{key} = {value!r}")
            else:
                body += f"{key} = {'true' if value is True else repr(value)}\n"
        out += body
    if payload:
        out += "[payload]\n" + "".join(f"{k} = {v!r}\n" for k, v in payload.items())
    return out


def _states(mod, rng, k: int = 5) -> np.ndarray:
    scale = np.ones(mod.N_STATES)
    for states in mod.LINK_MODE_STATES:
        for j in states:
            scale[j], scale[j + 1] = 0.004, 0.5
    return rng.uniform(-1.0, 1.0, (k, mod.N_STATES)) * scale


def _close(a, b, what, rtol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    err = np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:.3g}"


@pytest.fixture(scope="module")
def drive(derived):
    """(parametric drive folder, its module, the fixed arm at DRIVE_AT's module)."""
    pfolder = derived("pdrive", _toml(DRIVE, {"mass": 0.1, "inertia": 1e-4}), n_modes=1, parametric=True)
    ffolder = derived("fdrive", _toml(DRIVE, {"mass": 0.1, "inertia": 1e-4}, DRIVE_AT), n_modes=1)
    return pfolder, import_generated(pfolder), import_generated(ffolder)


@pytest.fixture(scope="module")
def geometry(derived):
    """(parametric geometry folder, its module, the fixed arm at GEOMETRY_AT's module)."""
    pfolder = derived("pgeom", _toml(GEOMETRY, PAYLOAD), n_modes=1, parametric=True)
    ffolder = derived("fgeom", _toml(GEOMETRY, {**PAYLOAD, "offset": list(PAYLOAD["offset"])}, GEOMETRY_AT),
                      n_modes=1)
    return pfolder, import_generated(pfolder), import_generated(ffolder)


def test_drive_and_geometry_parameters_are_named_by_link(drive, geometry):
    _, pm, _ = drive
    assert set(DRIVE_AT) <= set(pm.PARAM_DEFAULTS)
    assert pm.PARAM_DEFAULTS["link2.gear_ratio"] == 1.0   # the key's default where the arm gives none
    assert pm.PARAM_KINDS["link1.joint_stiffness"] == "positive" and pm.PARAM_KINDS["link1.back_emf"] == "nonneg"
    arm = pm.params_at(DRIVE_AT)
    assert arm["links"][0]["joint_stiffness"] == 55.0 and arm["links"][1]["torque_constant"] == 0.033
    _, gm, _ = geometry
    assert set(GEOMETRY_AT) <= set(gm.PARAM_DEFAULTS) and gm.PARAM_KINDS["payload.offset_b"] == "real"
    assert gm.params_at(GEOMETRY_AT)["payload_offset"] == (0.045, -0.02)
    assert gm.params_at(GEOMETRY_AT)["links"][1]["angle"] == -0.7


def _agree(pm, ref, at, seed):
    """f (with random inputs), M, the SDC pair, the linearisation's B and the energy of the parametric model
    at *at* against the fixed model *ref*."""
    rng = np.random.default_rng(seed)
    for x in _states(pm, rng):
        u = rng.uniform(-2.0, 2.0, pm.N_INPUTS)
        tol = max(1e-12, solve_agreement(ref.mass_matrix(x[::2])))
        _close(pm.mass_matrix(x[::2], at), ref.mass_matrix(x[::2]), "M", 1e-12)
        # both solve with the same LAPACK: f differs only through the constants' last bits (M agrees to
        # ~3e-16) times cond(M), 1.4e-13 measured, so f holds to 1e-12 (the general bound tol is 4e-11)
        _close(pm.f(x, u, at), ref.f(x, u), "f", 1e-12)
        for a, b in zip(pm.sdc(x, 0.3, at), ref.sdc(x, 0.3)):
            _close(a, b, "sdc", tol)
        _close(pm.energy(x, at), ref.energy(x), "energy", 1e-12)
        _close(pm.tip_position(x, at), ref.tip_position(x), "tip position", 1e-12)
    _close(pm.damping(at), ref.damping(), "D", 1e-12)
    _close(pm.stiffness(at), ref.stiffness(), "K", 1e-12)
    _close(pm.linearize(params=at).B, ref.linearize().B, "B", 1e-11)


def test_numpy_drive_matches_an_arm_derived_at_the_same_values(drive):
    _, pm, ref = drive
    _agree(pm, ref, DRIVE_AT, 30)
    # the defaults are not the values: the comparison can fail
    x = _states(pm, np.random.default_rng(31), 1)[0]
    assert np.max(np.abs(pm.f(x, [1.0, 1.0]) - ref.f(x, [1.0, 1.0]))) > 1e-3 * np.max(np.abs(ref.f(x, [1.0, 1.0])))


def test_numpy_geometry_matches_an_arm_derived_at_the_same_values(geometry):
    _, pm, ref = geometry
    _agree(pm, ref, GEOMETRY_AT, 32)


_DP = ctypes.POINTER(ctypes.c_double)


@pytest.mark.parametrize("which", ["drive", "geometry"])
def test_c_matches_an_arm_derived_at_the_same_values(request, which):
    folder, pm, ref = request.getfixturevalue(which)
    at = DRIVE_AT if which == "drive" else GEOMETRY_AT
    name = folder.name
    par = json.loads((folder / "model.json").read_text())["parametric"]
    lib = ctypes.CDLL(str(build_shared([folder / f"{name}.c"], f"{name}_ctest", flags=("-std=c99", "-O2"),
                                       symbols=(f"{name}_f", f"{name}_consts_init"))))
    p = pm.resolve_params(at)
    values = np.array([v for q in par["params"] for v in (p[q["name"]] if q["kind"] == "ratios" else [p[q["name"]]])])
    c = np.zeros(len(par["formulas"]))
    init = getattr(lib, f"{name}_consts_init")
    init.restype = ctypes.c_int
    assert init(values.ctypes.data_as(_DP), c.ctypes.data_as(_DP)) == 0
    ns, nu = pm.N_STATES, pm.N_INPUTS
    rng = np.random.default_rng(33)
    for x in _states(pm, rng, 3):
        u = rng.uniform(-2.0, 2.0, nu)
        tol = max(1e-12, solve_agreement(ref.mass_matrix(x[::2])))
        xd, A, B = np.zeros(ns), np.zeros(ns * ns), np.zeros(ns * nu)
        assert getattr(lib, f"{name}_f")(c.ctypes.data_as(_DP), x.ctypes.data_as(_DP), u.ctypes.data_as(_DP),
                                         xd.ctypes.data_as(_DP)) == 0
        _close(xd, ref.f(x, u), "C f", tol)
        assert getattr(lib, f"{name}_sdc")(c.ctypes.data_as(_DP), x.ctypes.data_as(_DP), ctypes.c_double(1.0),
                                           A.ctypes.data_as(_DP), B.ctypes.data_as(_DP)) == 0
        ra, rb = ref.sdc(x, 1.0)
        _close(A.reshape(ns, ns), ra, "C sdc A", tol)
        _close(B.reshape(ns, nu), rb, "C sdc B", tol)
    # a negative resistance is refused by the C check too (NOT_POSITIVE = 3)
    if which == "drive":
        values[[q["name"] for q in par["params"]].index("link1.resistance")] = -1.0
        assert init(values.ctypes.data_as(_DP), c.ctypes.data_as(_DP)) == 3


@pytest.mark.parametrize("key, value, why", [("link1.resistance", 0.0, "must be positive"),
                                             ("link1.back_emf", -0.1, "must not be negative"),
                                             ("link1.joint_stiffness", np.nan, "must be finite"),
                                             ("link2.joint_stiffness", 10.0, "unknown parameter")])
def test_bad_drive_parameter_names_it(drive, key, value, why):
    _, pm, _ = drive
    with pytest.raises(ParameterError) as err:
        pm.f(np.zeros(pm.N_STATES), np.zeros(pm.N_INPUTS), {key: value})
    assert repr(key) in str(err.value) and why in str(err.value)


def test_a_negative_offset_and_angle_are_accepted_a_huge_one_is_not(geometry):
    _, pm, _ = geometry
    assert pm.resolve_params({"payload.offset_b": -0.3, "link2.angle": -2.0})["link2.angle"] == -2.0
    with pytest.raises(ParameterError, match="payload.offset_a"):
        pm.resolve_params({"payload.offset_a": -1e70})



def test_fmu_takes_the_drive_parameters_as_fmi_parameters(drive, derived, tmp_path):
    """The FMU of the parametric drive started at DRIVE_AT runs the arm derived at those values (DOP853)."""
    fmpy = pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
    from scipy.integrate import solve_ivp

    from flmgen import load_model
    from flmgen.export.fmu import export_fmu

    folder, _, _ = drive
    fmu = export_fmu(folder, tmp_path)
    md = fmpy.read_model_description(str(fmu))
    kinds = {v.name: (v.causality, v.variability) for v in md.modelVariables}
    assert all(kinds[k] == ("parameter", "fixed") for k in DRIVE_AT)
    fixed = load_model(derived("fdrive", _toml(DRIVE, {"mass": 0.1, "inertia": 1e-4}, DRIVE_AT), n_modes=1))
    u = np.array([1.5, -0.8])
    names = list(fixed.state_names)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=0.05, output_interval=1e-3,
                            relative_tolerance=1e-10, output=names,
                            start_values={**DRIVE_AT, "voltage1": u[0], "voltage2": u[1]})
    x = np.array([res[n] for n in names]).T
    ref = solve_ivp(lambda t, z: fixed.f(z, u), (0.0, 0.05), np.zeros(fixed.n_states), method="DOP853", rtol=1e-12,
                    atol=1e-15, t_eval=res["time"]).y.T
    err = np.abs(x - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert np.all(err <= 1e-6), f"relative state errors {err}"


def test_a_sweep_varies_drive_and_signed_geometry_parameters(drive, geometry):
    """The sweep spec takes the drive's and the geometry's scalars (a signed offset below 0 too) and refuses a
    negative resistance naming it."""
    from flmgen.sweep.spec import SpecError, _parameter, model_info

    info = model_info(drive[0])
    assert {"link1.joint_stiffness", "link2.torque_constant", "link1.gear_ratio"} <= set(info.scalars)
    p = _parameter("link1.joint_stiffness", {"distribution": "uniform", "low": 30.0, "high": 60.0}, info)
    assert (p.low, p.high) == (30.0, 60.0)
    with pytest.raises(SpecError, match="link1.resistance"):
        _parameter("link1.resistance", {"distribution": "uniform", "low": -1.0, "high": 2.0}, info)
    ginfo = model_info(geometry[0])
    q = _parameter("payload.offset_b", {"distribution": "uniform", "low": -0.05, "high": 0.05}, ginfo)
    assert q.low == -0.05


@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_load_model_with_params_runs_either_backend_at_them(drive, derived, backend):
    """``load_model(folder, backend, params=...)``: every function, PARAMS and the natural frequencies at the
    values (the fixed derivation's own 50-digit frequencies, the rotor's on its spring among them)."""
    from flmgen.model.loader import load_model

    folder, _, _ = drive
    at = load_model(folder, backend, params=DRIVE_AT)
    ref = load_model(derived("fdrive", _toml(DRIVE, {"mass": 0.1, "inertia": 1e-4}, DRIVE_AT), n_modes=1))
    assert at.params["links"][0]["joint_stiffness"] == 55.0 and at.module.PARAM_VALUES["link1.gear_ratio"] == 7.0
    np.testing.assert_allclose(at.natural_frequencies_hz, ref.natural_frequencies_hz, rtol=1e-9)
    rng = np.random.default_rng(34)
    for x in _states(at.module, rng, 3):
        u = rng.uniform(-2.0, 2.0, at.n_inputs)
        tol = max(1e-12, solve_agreement(ref.mass_matrix(x[::2])))
        _close(at.f(x, u), ref.f(x, u), "f", tol)
        _close(at.mass_matrix(x[::2]), ref.mass_matrix(x[::2]), "M", 1e-12)
        _close(at.energy(x), ref.energy(x), "energy", 1e-12)
        for a, b in zip(at.linearize(x, u)[:2], ref.linearize(x, u)[:2]):
            _close(a, b, "linearize", tol)
    _close(at.module.damping(), ref.module.damping(), "D", 1e-12)


def test_params_on_a_fixed_model_or_bad_values_are_parameter_errors(drive, derived):
    from flmgen.model.loader import load_model

    folder, _, _ = drive
    fixed = derived("fdrive", _toml(DRIVE, {"mass": 0.1, "inertia": 1e-4}, DRIVE_AT), n_modes=1)
    for backend in ("numpy", "c"):
        with pytest.raises(ParameterError, match="not parametric"):
            load_model(fixed, backend, params={"link1.joint_stiffness": 1.0})
        with pytest.raises(ParameterError, match="'link1.resistance'"):
            load_model(folder, backend, params={"link1.resistance": -2.0})


def test_one_link_cli_prints_the_drive_parameters_and_reads_them_without_link1(tmp_path):
    """``flmgen derive --parametric`` of one link with [joint] and [motor]: the run-time parameters listed,
    the one-link spellings accepted, the motor's input gain n K_t/R following them."""
    from click.testing import CliRunner

    from flmgen.cli.main import main

    path = tmp_path / "one.toml"
    path.write_text(TABLE1_LINK.replace("[[link]]", "[beam]").replace("hub_inertia = 5.8598e-4\n", "[hub]\ninertia = 5.8598e-4\n")
                    + "[joint]\nstiffness = 30.0\nrotor_inertia = 2e-3\ncoulomb_friction = 0.01\n"
                    + "[motor]\ntorque_constant = 0.05\nback_emf = 0.06\nresistance = 2.0\n")
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--modes", "0", "--parametric",
                                    "--name", "one_p", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "link1.joint_stiffness" in res.output and "link1.gear_ratio" in res.output
    pm = import_generated(tmp_path / "one_p")
    assert pm.resolve_params({"joint_stiffness": 3.0, "gear_ratio": 4.0})["link1.joint_stiffness"] == 3.0
    # at rest with the spring relaxed the rotor's acceleration is n K_t V / (R J_r)
    x, v = np.zeros(pm.N_STATES), 1.5
    for n, kt, r in ((1.0, 0.05, 2.0), (4.0, 0.03, 1.2)):
        xd = pm.f(x, v, {"gear_ratio": n, "torque_constant": kt, "resistance": r})
        assert xd[1] == pytest.approx(n * kt * v / (r * 2e-3), rel=1e-13)
