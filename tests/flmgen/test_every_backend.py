"""Every backend on one arm with every option: examples/vertical2.toml (two links in a vertical plane,
gravity, foreshortening, a joint mass, a payload) with modal damping on link 1, one mode per link,
derived ``--parametric`` once for this module and run at non-default parameters (link 2's modulus,
the payload mass) through the NumPy module, the C model, the FMUs, the compiled and the Python closed
loops, python-control, the CLI's ``modes`` and ``animate`` and the embedded SDRE step.

The independent references: the NumPy module against the C functions (constants built by
``NAME_consts_init`` at the parameters); the parametric model against a fixed derivation at those
values; the FMUs against DOP853 on the NumPy module; the compiled loop against the Python loop with
scipy's CARE; python-control's A, B against central differences of f; ``modes``' frequencies
against the eigenvalues of the linearisation at hanging rest; the embedded step against the Python
SDRE law.
"""

from __future__ import annotations

import ctypes
import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT, import_generated
from scipy.integrate import solve_ivp

from flmgen.cli.main import main
from flmgen.control.embedded import STATUS, EmbeddedSDRE, pack_params, param_layout
from flmgen.control.kalman import NO_NOISE
from flmgen.control.sdre import SDRERegulator
from flmgen.export.python_control import statespace
from flmgen.model.cbuild import build_shared
from flmgen.model.loader import load_model
from flmgen.sim.parametric_loop import load as load_param_loop
from flmgen.sim.scenario import Scenario, run_case

_HUB1 = "hub_inertia = 5.8598e-4   # kg m^2, motor hub at joint 1"
VERTICAL2 = (ROOT / "examples" / "vertical2.toml").read_text()
#: the example with modal damping (zeta = 0.01) on link 1's mode
ARM = VERTICAL2.replace(_HUB1, _HUB1 + "\nmodal_ratios = [0.01]")
#: non-default run-time parameters, and the same arm written with them (a fixed derivation's input)
AT = {"link2.youngs_modulus": 60e9, "payload.mass": 0.3}
ARM_AT = ARM.replace("youngs_modulus = 71e9\ndensity = 2710.0\nsecond_moment = 8.1067e-10\n"
                     "hub_inertia = 5.8598e-4   # kg m^2, motor hub at joint 2",
                     "youngs_modulus = 60e9\ndensity = 2710.0\nsecond_moment = 8.1067e-10\n"
                     "hub_inertia = 5.8598e-4   # kg m^2, motor hub at joint 2").replace(
    "[payload]                 # at the tip of link 2\nmass = 0.1", "[payload]\nmass = 0.3")
REF = (1.0, 0.5)
_DP = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def folder(derived):
    return derived("vert2p", ARM, n_modes=1, parametric=True)


@pytest.fixture(scope="module")
def mod(folder):
    return import_generated(folder)


@pytest.fixture(scope="module")
def at_model(folder):
    """The parametric model bound at AT (a Model whose functions are the NumPy module's at AT; its
    compiled loop runs the C step at AT)."""
    return load_param_loop(folder).model(AT)


def _states(mod, rng, k, about=None):
    """*k* seeded states about *about* (None: rest): angles within 1.5 rad, rates 2 rad/s, deflections 4 mm."""
    scale = np.ones(mod.N_STATES)
    for j in mod.JOINT_STATES:
        scale[j], scale[j + 1] = 1.5, 2.0
    for states in mod.LINK_MODE_STATES:
        for j in states:
            scale[j], scale[j + 1] = 0.004, 0.3
    base = np.zeros(mod.N_STATES) if about is None else about
    return [base + rng.uniform(-1.0, 1.0, mod.N_STATES) * scale for _ in range(k)]


def _close(a, b, what, rtol):
    """max |a - b| <= rtol max |b|."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    err = np.max(np.abs(a - b)) / np.max(np.abs(b))
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:.3g}"


def test_the_arm_has_every_option(mod):
    assert ARM_AT.count("youngs_modulus = 60e9") == 1 and "mass = 0.3" in ARM_AT and ARM_AT != ARM
    assert mod.HAS_GRAVITY and mod.N_LINKS == 2 and mod.N_STATES == 8 and mod.N_INPUTS == 2
    assert {"link1.damping_ratios", "link2.youngs_modulus", "payload.mass", "link2.joint_mass"} <= set(mod.PARAM_DEFAULTS)
    arm = mod.params_at(AT)
    assert arm["links"][1]["youngs_modulus"] == 60e9 and arm["payload_mass"] == 0.3
    assert arm["links"][0]["modal_ratios"] == (0.01,)
    # link 1's modal damping: D_11 = 2 zeta sqrt(K_11 m_11) with m_11 the link's own modal mass, so
    # D_11 / K_11 = 2 zeta / w1, w1 the clamped-free beam's first frequency (beta1 L = 1.875104068711961)
    D, K = mod.damping(AT), mod.stiffness(AT)
    i = mod.N_LINKS  # link 1's mode, the first flexible coordinate
    w1 = 1.875104068711961**2 * np.sqrt(71e9 * 8.1067e-10 / (2710.0 * 0.008 * 0.019 * 0.9**4))
    assert D[i, i] / K[i, i] == pytest.approx(2 * 0.01 / w1, rel=1e-9)
    assert D[i + 1, i + 1] == 0.0 and K[i + 1, i + 1] > 0


def _c_at(folder, mod, params):
    """The C library of the parametric model and its constants at *params* (``NAME_consts_init``)."""
    name = folder.name
    desc = json.loads((folder / "model.json").read_text())
    lib = ctypes.CDLL(str(build_shared([folder / f"{name}.c"], f"{name}_every", flags=("-std=c99", "-O2"),
                                       symbols=(f"{name}_f", f"{name}_consts_init"))))
    values = np.array(pack_params(param_layout(desc), params))
    c = np.zeros(len(mod.constants()))
    init = getattr(lib, f"{name}_consts_init")
    init.restype = ctypes.c_int
    assert init(values.ctypes.data_as(_DP), c.ctypes.data_as(_DP)) == 0
    return lib, c


@pytest.mark.numerics
def test_numpy_and_c_agree_at_non_default_parameters(folder, mod):
    name, ns, nq, nu = folder.name, mod.N_STATES, mod.N_COORDS, mod.N_INPUTS
    lib, c = _c_at(folder, mod, AT)
    cp = c.ctypes.data_as(_DP)
    rng = np.random.default_rng(2024)
    x_eq, u_eq = mod.equilibrium(np.array(REF), AT)
    for x in _states(mod, rng, 4) + _states(mod, rng, 2, about=x_eq):
        u = rng.uniform(-3.0, 3.0, nu)
        x = np.ascontiguousarray(x)
        f = mod.f(x, u, AT)
        fc = np.zeros(ns)
        assert getattr(lib, f"{name}_f")(cp, x.ctypes.data_as(_DP), u.ctypes.data_as(_DP), fc.ctypes.data_as(_DP)) == 0
        # M qdd = r: the rounding of the solve is cond(M) eps of the forces
        cond = np.linalg.cond(mod.mass_matrix(x[::2], AT))
        _close(fc, f, "f", 1e3 * cond * np.finfo(float).eps)
        q = np.ascontiguousarray(x[::2])
        M = np.zeros(nq * nq)
        getattr(lib, f"{name}_mass_matrix")(cp, q.ctypes.data_as(_DP), M.ctypes.data_as(_DP))
        _close(M.reshape(nq, nq), mod.mass_matrix(q, AT), "M", 1e-13)
        for alpha in (1.0, 0.3):
            A, B = np.zeros(ns * ns), np.zeros(ns * nu)
            assert getattr(lib, f"{name}_sdc")(cp, x.ctypes.data_as(_DP), ctypes.c_double(alpha), A.ctypes.data_as(_DP),
                                                B.ctypes.data_as(_DP)) == 0
            ra, rb = mod.sdc(x, alpha, AT)
            _close(A.reshape(ns, ns), ra, "sdc A", 1e3 * cond * np.finfo(float).eps)
            _close(B.reshape(ns, nu), rb, "sdc B", 1e3 * cond * np.finfo(float).eps)
            A, B = np.zeros(ns * ns), np.zeros(ns * nu)
            xe = np.ascontiguousarray(x_eq)
            assert getattr(lib, f"{name}_sdc_about")(cp, x.ctypes.data_as(_DP), xe.ctypes.data_as(_DP),
                                                      ctypes.c_double(alpha), A.ctypes.data_as(_DP),
                                                      B.ctypes.data_as(_DP)) == 0
            ra, rb = mod.sdc_about(x, x_eq, alpha, AT)
            _close(A.reshape(ns, ns), ra, "sdc_about A", 1e3 * cond * np.finfo(float).eps)
            _close(B.reshape(ns, nu), rb, "sdc_about B", 1e3 * cond * np.finfo(float).eps)
    # the C backend of load_model runs the defaults: it agrees with the NumPy backend there
    npm, cm = load_model(folder), load_model(folder, backend="c")
    for x in _states(mod, rng, 3):
        u = rng.uniform(-3.0, 3.0, nu)
        _close(cm.f(x, u), npm.f(x, u), "C backend f", 1e-11)
        _close(cm.mass_matrix(x[::2]), npm.mass_matrix(x[::2]), "C backend M", 1e-13)
        _close(cm.sdc_about(x, x_eq, 0.5)[0], npm.sdc_about(x, x_eq, 0.5)[0], "C backend sdc_about", 1e-11)
    assert not np.allclose(mod.f(x, u, AT), npm.f(x, u), rtol=1e-6)  # AT is not the defaults


@pytest.mark.numerics
def test_the_parametric_model_at_AT_is_the_fixed_model_derived_at_AT(derived, mod, at_model):
    fixed = import_generated(derived("vert2f", ARM_AT, n_modes=1))
    assert not hasattr(fixed, "PARAM_DEFAULTS")
    rng = np.random.default_rng(7)
    for x in _states(mod, rng, 5):
        u = rng.uniform(-3.0, 3.0, mod.N_INPUTS)
        cond = np.linalg.cond(fixed.mass_matrix(x[::2]))
        _close(mod.mass_matrix(x[::2], AT), fixed.mass_matrix(x[::2]), "M", 1e-12)
        _close(mod.f(x, u, AT), fixed.f(x, u), "f", 1e4 * cond * np.finfo(float).eps)
    x_eq, u_eq = mod.equilibrium(np.array(REF), AT)
    xf, uf = fixed.equilibrium(np.array(REF))
    _close(x_eq, xf, "x_eq", 1e-10)
    _close(u_eq, uf, "u_eq", 1e-10)
    # the bound model's natural frequencies (computed at run time) are the fixed derivation's (50-digit)
    np.testing.assert_allclose(at_model.natural_frequencies_hz, fixed.NATURAL_FREQUENCIES_HZ, rtol=1e-9)


# --- the FMUs ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plant_fmu(folder, tmp_path_factory):
    pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
    from flmgen.export.fmu import export_fmu

    return export_fmu(folder, tmp_path_factory.mktemp("fmu"))


X0 = {"theta1": 0.6, "theta2": -0.4, "theta1_dot": 0.5, "delta1_1": 0.004, "delta2_1": -0.002}
TAU = {"tau1": 1.5, "tau2": -0.3}
STOP = 0.2


@pytest.mark.numerics
@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_the_plant_fmu_at_AT_matches_the_numpy_module(plant_fmu, mod, at_model, fmu_messages, kind):
    from fmpy import simulate_fmu

    messages, logger = fmu_messages
    names = list(at_model.state_names)
    extra = {"relative_tolerance": 1e-10} if kind == "ModelExchange" else {}
    res = simulate_fmu(str(plant_fmu), fmi_type=kind, stop_time=STOP, output_interval=1e-3, output=names,
                       start_values={**AT, **X0, **TAU}, logger=logger, **extra)
    x0 = np.array([X0.get(n, 0.0) for n in names])
    u = np.array([TAU["tau1"], TAU["tau2"]])
    sol = solve_ivp(lambda t, x: at_model.f(x, u), (0.0, STOP), x0, method="DOP853", rtol=1e-10, atol=1e-13,
                    dense_output=True)
    ref = sol.sol(res["time"]).T
    x = np.array([res[n] for n in names]).T
    scale = np.abs(ref).max(axis=0)
    err = np.abs(x - ref).max(axis=0) / scale
    assert np.all(err <= 1e-6), dict(zip(names, err))
    # the start values reached the FMU: at the default parameters the arm moves differently
    off = solve_ivp(lambda t, x: mod.f(x, u), (0.0, STOP), x0, method="DOP853", rtol=1e-8, atol=1e-11)
    assert np.abs(off.y[:, -1] - ref[-1]).max() > 1e-3 * scale.max()


def test_the_fmus_validate_and_the_closed_loop_moves_toward_the_reference(folder, plant_fmu, at_model,
                                                                         fmu_messages, tmp_path):
    from fmpy import simulate_fmu
    from fmpy.validation import validate_fmu

    from flmgen.export.fmu import export_fmu

    messages, logger = fmu_messages
    loop = export_fmu(folder, tmp_path, controller=True, filter="full")
    assert validate_fmu(str(plant_fmu)) == []
    assert validate_fmu(str(loop)) == []
    res = simulate_fmu(str(loop), stop_time=STOP, output_interval=1e-3, logger=logger,
                       output=["theta1", "theta2", "u1", "u2"],
                       start_values={**AT, "theta1_ref": REF[0], "theta2_ref": REF[1]})
    for k in ("theta1", "theta2", "u1", "u2"):
        assert np.all(np.isfinite(res[k])), k
    # the outer link lags at first (theta2 is relative: it dips while link 1 swings up); link 1's angle and
    # link 2's absolute angle theta1 + theta2 move toward the reference
    for got, r in ((res["theta1"], REF[0]), (res["theta1"] + res["theta2"], REF[0] + REF[1])):
        assert abs(got[-1] - r) < abs(got[0] - r) - 0.05 * abs(r), (got[0], got[-1], r)
    # the same per-sample calls as the compiled loop of the noise-free filter case at AT
    run = run_case(at_model, "kf-full", Scenario(reference=REF, duration=STOP, solver="fast", noise=NO_NOISE))
    at = {round(t, 6): i for i, t in enumerate(res["time"])}
    k = np.array([at[round(t, 6)] for t in run.t])
    for j, name in enumerate(("theta1", "theta2")):
        np.testing.assert_allclose(res[name][k], run.x[:, 2 * j], rtol=0, atol=1e-9)
        np.testing.assert_allclose(res[f"u{j + 1}"][k], run.u[:, j], rtol=0, atol=1e-9 * np.abs(run.u).max())


# --- the closed loops, python-control ------------------------------------------------------------
@pytest.mark.numerics
def test_the_compiled_and_the_python_loops_agree_at_AT(at_model):
    scenario = Scenario(reference=REF, duration=0.05, loop="sampled")
    run_py = run_case(at_model, "sdre", replace(scenario, solver="scipy"))
    run_c = run_case(at_model, "sdre", replace(scenario, solver="fast"))
    assert run_py.x.shape == run_c.x.shape and run_py.t[-1] == pytest.approx(0.05)
    # the same loop and law about the same equilibrium; they differ by the Riccati solvers' rounding
    np.testing.assert_allclose(run_c.x, run_py.x, rtol=0, atol=1e-6 * np.abs(run_py.x).max())
    np.testing.assert_allclose(run_c.u, run_py.u, rtol=0, atol=1e-6 * np.abs(run_py.u).max())
    assert np.all(run_py.u[0] > 1.0)  # both joints push towards the reference against gravity


@pytest.mark.numerics
def test_python_control_at_the_equilibrium_is_the_jacobian_of_f(at_model):
    pytest.importorskip("control", reason="python-control is not installed")
    x_eq, u_eq = at_model.equilibrium(np.array(REF))
    ss = statespace(at_model, x_eq, u_eq)
    A, B = np.asarray(ss.A), np.asarray(ss.B)
    z0 = np.concatenate([x_eq, u_eq])
    ns = at_model.n_states
    # steps ~ eps^(1/3) of each variable's scale (angles and torques ~1, deflections ~1e-2)
    scale = np.ones(len(z0))
    for states in at_model.layout.link_mode_states:
        scale[list(states)] = 1e-2
    h = 1e-5 * scale
    J = np.empty((ns, len(z0)))
    for j in range(len(z0)):
        e = np.zeros(len(z0))
        e[j] = h[j]
        J[:, j] = (at_model.f((z0 + e)[:ns], (z0 + e)[ns:]) - at_model.f((z0 - e)[:ns], (z0 - e)[ns:])) / (2 * h[j])
    # truncation ~ h^2 f''' and rounding ~ eps |f| / h, both ~1e-10 relative to the columns
    for got, want in ((A, J[:, :ns]), (B, J[:, ns:])):
        tol = 1e-7 * np.abs(want).max(axis=0)
        assert np.all(np.abs(got - want) <= tol + 1e-12), np.abs(got - want).max(axis=0) / np.abs(want).max(axis=0)


# --- the CLI: modes and animate ------------------------------------------------------------------
@pytest.fixture(scope="module")
def modes_run(folder, tmp_path_factory):
    out = tmp_path_factory.mktemp("modes") / "modes.png"
    return CliRunner().invoke(main, ["modes", "--model", str(folder), "--out", str(out)]), out


def test_modes_writes_the_figure(modes_run):
    res, out = modes_run
    assert res.exit_code == 0, res.output
    assert out.is_file() and out.stat().st_size > 0


def test_modes_prints_the_frequencies_of_the_arm_hanging_at_rest(modes_run, mod):
    res, _ = modes_run
    x_eq, u_eq = mod.equilibrium(np.zeros(mod.N_LINKS))
    A = np.array(mod.linearize(x_eq, u_eq).A)
    A[1::2, 1::2] = 0.0  # undamped (at rest the rate columns of the accelerations are -M^-1 D)
    lam = np.linalg.eigvals(A)
    assert np.abs(lam.real).max() <= 1e-9 * np.abs(lam).max()  # a centre: the arm hangs stably
    hz = np.sort(lam.imag[lam.imag > 0]) / (2 * np.pi)  # the two pendulum modes and the two flexible ones
    assert len(hz) == 4 and 0.1 < hz[0] < hz[1] < 5.0 < hz[2]
    # the "linearised Hz" column of the table rows (model, family, mode, linearised Hz, ...), 6 decimals
    rows = [line.split() for line in res.output.splitlines() if line.startswith("vert2p ")]
    assert [r[2] for r in rows] == ["pendulum", "pendulum", "1", "2"], res.output
    np.testing.assert_allclose([float(r[3]) for r in rows], hz, rtol=0, atol=1e-6)
    # the NATURAL_FREQUENCIES_HZ column: the derivation's 50-digit frequencies of the same linearisation
    np.testing.assert_allclose([float(r[4]) for r in rows[2:]], hz[2:], rtol=0, atol=1e-6)


def test_simulate_then_animate_writes_a_gif(folder, tmp_path):
    runner = CliRunner()
    results = tmp_path / "run"
    res = runner.invoke(main, ["simulate", "--model", str(folder), "--reference", "1.0,0.5", "--case", "sdre",
                               "--duration", "0.1", "--out", str(results), "--no-figures"])
    assert res.exit_code == 0, res.output
    gif = tmp_path / "arm.gif"
    res = runner.invoke(main, ["animate", str(results), "--case", "sdre", "--out", str(gif), "--fps", "20"])
    assert res.exit_code == 0, res.output
    assert gif.is_file() and gif.stat().st_size > 0 and gif.read_bytes()[:6] in (b"GIF89a", b"GIF87a")


# --- the embedded step ---------------------------------------------------------------------------
@pytest.mark.numerics
def test_the_embedded_step_at_AT_drives_the_arm_toward_the_reference(folder, at_model):
    emb = EmbeddedSDRE(folder)
    emb.set_params(AT)
    reg = SDRERegulator(at_model, solver="scipy")
    w = reg.weights
    cfg = emb.sdre_config(w.base, w.gain, w.r)
    x_ref = np.zeros(at_model.n_states)
    x_ref[list(at_model.layout.joint_states)] = REF
    x = np.zeros(at_model.n_states)
    dt, samples = 1e-4, 300  # the paper's 10 kHz control rate
    u_py = reg.control(x, x_ref)
    for k in range(samples):
        u, status = emb.control(cfg, x, x_ref)
        assert status == STATUS["OK"], (k, status)
        assert np.all(np.isfinite(u))
        if k == 0:
            np.testing.assert_allclose(u, u_py, rtol=1e-8, atol=0)
        for _ in range(2):  # RK4 on the NumPy module at AT, u held over the sample
            h = dt / 2
            k1 = at_model.f(x, u)
            k2 = at_model.f(x + h / 2 * k1, u)
            k3 = at_model.f(x + h / 2 * k2, u)
            k4 = at_model.f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # 30 ms: link 1 and link 2's absolute angle have started toward the reference, every state finite
    assert np.all(np.isfinite(x)) and 0.0 < x[0] < REF[0] and x[1] > 0.0
    assert 0.0 < x[0] + x[2] < sum(REF)
