"""The model side of "the state leaves the model's validity region": every factorisation of M(q) is checked.

The model: Table 1 with a payload (0.1 kg, 1e-4 kg m^2) and foreshortening. Its M(q) is a Gram matrix,
positive definite at every finite state where it can be evaluated (docs/theory/conventions.md); it leaves the region only
where it cannot be: at a deflection whose fourth power overflows (rho A int u_f^2 in M_theta_theta),
M(q) has an infinite entry. Those states, and hand-made matrices at the tolerance's threshold, exercise
the checks. Every check of positive definiteness here is independent of the code under test:
numpy.linalg.eigvalsh of the model's M(q) (M itself is not what is tested, its factorisation is).
What must hold: NumPy ``f`` raises ModelValidityError naming the state, C ``NAME_f`` returns
MODEL_MASS_NOT_PD with zero outputs, the embedded step its own status with the safe u, the FMU
fmi2Error; the generated C compiles with -Wshadow. The loops' stops are tests/flmgen/sim/test_validity_stops.py.
"""

from __future__ import annotations

import ctypes
import subprocess

import numpy as np
import pytest
from arms import TABLE1_BEAM
from conftest import GENERATED, import_generated

from flmgen import load_model
from flmgen.control.embedded import STATUS, EmbeddedSDRE
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import CompilerError, ModelValidityError, SimulationError
from flmgen.model.cbuild import STRICT_FLAGS, build_shared, find_compiler
from flmgen.model.contract import MASS_PIVOT_RTOL
from flmgen.sim.compiled_loop import run_sampled_fast
from flmgen.sim.loops import LoopOptions, Run

try:
    find_compiler()
except CompilerError as exc:  # pragma: no cover - environment without a C compiler
    pytest.skip(f"no C compiler: {exc}", allow_module_level=True)

#: Table 1 with a payload and foreshortening
PAYLOAD = TABLE1_BEAM + """[payload]
mass = 0.1
inertia = 1e-4
[options]
foreshortening = true
"""
DP = ctypes.POINTER(ctypes.c_double)
MODEL_OK, MASS_NOT_PD, NAN_INPUT = 0, 1, 2


@pytest.fixture(scope="module")
def folder(derived):
    """The payload + foreshortening model (derived once for the session)."""
    return derived("plf", PAYLOAD)


@pytest.fixture(scope="module")
def module(folder):
    """Its NumPy module imported straight from the file (outside flmgen: the module's own class)."""
    return import_generated(folder)


def _smallest_eigenvalue_ratio(module, x):
    ev = np.linalg.eigvalsh(module.mass_matrix(np.asarray(x)[0::2]))
    return ev[0] / ev[-1]


@pytest.fixture(scope="module")
def states(module):
    """(good, bad): a state where M(q) is clearly positive definite and one where it is not finite
    (delta2^4 overflows in M_theta_theta; every position finite)."""
    good = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02])
    bad = np.array([0.2, 0.4, 0.0, 0.1, 1e80, -0.3])
    assert _smallest_eigenvalue_ratio(module, good) > 1e-4
    with np.errstate(over="ignore", invalid="ignore"):
        assert not np.all(np.isfinite(module.mass_matrix(bad[0::2])))
    return good, bad


@pytest.fixture(autouse=True)
def _quiet_overflow():
    """The overflowing states overflow in NumPy by design (no warning is what is tested)."""
    with np.errstate(over="ignore", invalid="ignore"):
        yield


def _lib(folder):
    name = folder.name
    lib = ctypes.CDLL(str(build_shared([folder / f"{name}.c"], f"{name}_validity")))
    for fn in ("f", "sdc", "jacobian"):
        getattr(lib, f"{name}_{fn}").restype = ctypes.c_int
    return lib


def _p(a):
    return a.ctypes.data_as(DP)


# --- NumPy ---------------------------------------------------------------------------------
def test_numpy_f_raises_naming_the_state_and_the_pivot(module, states):
    good, bad = states
    assert np.all(np.isfinite(module.f(good, 0.1)))
    with pytest.raises(module.ModelValidityError) as err:
        module.f(bad, 0.1)
    exc = err.value
    text = str(exc)
    assert text.startswith("the mass matrix M(q) is not positive definite at ")
    for name, v in zip(module.STATE_NAMES, bad):
        assert f"{name}={v:.6g}" in text
    assert np.array_equal(exc.state, bad) and exc.column is None
    assert exc.pivot <= MASS_PIVOT_RTOL * exc.diagonal and f"pivot {exc.pivot_index} " in text
    assert module.MASS_PIVOT_RTOL == MASS_PIVOT_RTOL
    assert isinstance(exc, ArithmeticError) and not isinstance(exc, SimulationError)  # numpy only, outside flmgen


def test_every_numpy_function_that_solves_with_m_raises(module, states):
    _, bad = states
    calls = {"f": lambda: module.f(bad, 0.0), "g": lambda: module.g(bad), "sdc": lambda: module.sdc(bad),
             "sdc_about": lambda: module.sdc_about(bad, np.zeros(6)), "jacobian": lambda: module.jacobian(bad),
             "linearize": lambda: module.linearize(bad)}
    for name, call in calls.items():
        with pytest.raises(module.ModelValidityError):
            call()
        assert name


def test_a_batch_names_its_first_bad_column(module, states):
    good, bad = states
    X = np.stack([good, good * 0.5, bad, good, bad], axis=1)
    with pytest.raises(module.ModelValidityError) as err:
        module.f(X, 0.0)
    assert err.value.column == 2 and "(column 2 of the batch)" in str(err.value)
    assert np.array_equal(err.value.state, bad)
    with pytest.raises(module.ModelValidityError) as err:
        module.sdc(X)
    assert err.value.column == 2
    # a batch of valid states: the same numbers as one state at a time
    G = np.stack([good, good * 0.5, -good], axis=1)
    assert np.array_equal(module.f(G, 0.2), np.stack([module.f(G[:, k], 0.2) for k in range(3)], axis=1))


def test_a_non_finite_state_is_not_tested(module, states):
    good, _ = states
    x = good.copy()
    x[2] = np.nan
    assert not np.all(np.isfinite(module.f(x, 0.0)))           # NaN in, NaN out, no validity verdict


def test_inside_flmgen_the_error_is_flmgens(folder, module, states):
    good, bad = states
    for backend in ("numpy", "c"):
        model = load_model(folder, backend=backend)
        with pytest.raises(ModelValidityError) as err:
            model.f(bad, 0.1)
        assert np.array_equal(err.value.state, bad)
        assert str(err.value).startswith("the mass matrix M(q) is not positive definite at theta=0.2, ")
        with pytest.raises(ModelValidityError) as err:
            model.sdc(np.stack([good, bad], axis=1))
        assert "(column 1 of the batch)" in str(err.value)
    cls = load_model(folder).module.ModelValidityError  # flmgen's subclass of the module's own class
    assert issubclass(cls, ModelValidityError)
    assert any(c is not cls and c.__name__ == "ModelValidityError" and issubclass(c, ArithmeticError)
               and not issubclass(c, SimulationError) for c in cls.__mro__)


def test_numpy_and_c_agree_with_the_eigenvalues(folder, module):
    """At random states with tip deflections up to the link's length M(q) is clearly positive definite
    (eigvalsh: diagonally scaled condition number below 1e9, ten times inside the tolerance) and both
    backends pass; at random overflowing deflections both raise."""
    cmodel = load_model(folder, backend="c")
    nmodel = load_model(folder)
    rng = np.random.default_rng(5)
    tip = 2.0   # phi_k(L) of the clamped-free shapes: |delta_k| <= 0.45 m gives |v(L)| <= 0.9 m
    for _ in range(60):
        x = rng.uniform(-1.0, 1.0, 6) * np.array([3.0, 5.0, 0.9 / (2 * tip), 1.0, 0.9 / (2 * tip), 1.0])
        M = module.mass_matrix(x[0::2])
        d = 1.0 / np.sqrt(np.diag(M))
        ev = np.linalg.eigvalsh(M * np.outer(d, d))
        assert ev[0] > 0 and ev[-1] / ev[0] < 1e9
        for model in (nmodel, cmodel):
            assert np.all(np.isfinite(model.f(x, 0.3)))
    for _ in range(20):
        x = rng.uniform(-1.0, 1.0, 6)
        x[2 + 2 * rng.integers(2)] = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(78, 150)
        assert not np.all(np.isfinite(module.mass_matrix(x[0::2])))
        for model in (nmodel, cmodel):
            with pytest.raises(ModelValidityError):
                model.f(x, 0.3)


def _pivot_lib(folder, work):
    """The generated C file's own pivot kernel (static) behind an exported wrapper: a harness in *work*
    includes the file."""
    name = folder.name
    harness = work / f"{name}_pivot_harness.c"
    harness.write_text(f'#include "{name}.c"\n'
                       f"int {name}_pivot_test(int n, const double *A)\n"
                       f"{{ double L[{6 * 6}]; return {name}_chol_pivot(n, A, L, {name.upper()}_MASS_PIVOT_RTOL); }}\n")
    lib = ctypes.CDLL(str(build_shared([harness], f"{name}_pivot", include_dirs=[folder])))
    getattr(lib, f"{name}_pivot_test").restype = ctypes.c_int
    return getattr(lib, f"{name}_pivot_test")


def test_numpy_and_c_share_the_tolerance_at_the_threshold(folder, module, states, tmp_path):
    """Hand-made matrices from M(q) at a valid state towards an indefinite one, M(s) = M - 1.5 s lambda_min v
    v^T ((lambda_min, v) the smallest eigenpair): bisect to the NumPy verdict's boundary; there M(s) is
    still positive definite (eigvalsh), rejected by the relative tolerance alone, and the model's C kernel
    draws the boundary between the very same two matrices (a different tolerance in either would not)."""
    good, _ = states
    pivot_test = _pivot_lib(folder, tmp_path)
    M0 = module.mass_matrix(good[0::2])
    ev, vec = np.linalg.eigh(M0)
    v = vec[:, 0]

    def at(s):
        return M0 - 1.5 * s * ev[0] * np.outer(v, v)

    def numpy_ok(s):
        return module._first_bad_pivot(at(s)) is None

    assert numpy_ok(0.0) and not numpy_ok(1.0) and np.linalg.eigvalsh(at(1.0))[0] < 0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        lo, hi = (mid, hi) if numpy_ok(mid) else (lo, mid)
    assert numpy_ok(lo) and not numpy_ok(hi)
    assert np.linalg.eigvalsh(at(hi))[0] > 0                      # rejected while still PD
    n = M0.shape[0]
    assert pivot_test(n, _p(np.ascontiguousarray(at(lo)))) < 0     # C: every pivot passes
    assert pivot_test(n, _p(np.ascontiguousarray(at(hi)))) >= 0    # C: rejected too


# --- C ------------------------------------------------------------------------------------
def test_c_functions_return_mass_not_pd_and_zeros(folder, states):
    good, bad = states
    lib = _lib(folder)
    out, A, B = np.full(6, 7.0), np.full(36, 7.0), np.full(6, 7.0)
    assert lib.plf_f(_p(good), _p(np.array([0.1])), _p(out)) == MODEL_OK and np.all(np.isfinite(out))
    assert lib.plf_f(_p(bad), _p(np.array([0.1])), _p(out)) == MASS_NOT_PD
    assert np.array_equal(out, np.zeros(6))
    for fn, arg in (("sdc", ctypes.c_double(1.0)), ("jacobian", _p(np.zeros(1)))):
        A[:], B[:] = 7.0, 7.0
        assert getattr(lib, f"plf_{fn}")(_p(bad), arg, _p(A), _p(B)) == MASS_NOT_PD
        assert np.array_equal(A, np.zeros(36)) and np.array_equal(B, np.zeros(6))
    nan = good.copy()
    nan[1] = np.nan
    assert lib.plf_f(_p(nan), _p(np.array([0.1])), _p(out)) == NAN_INPUT and np.array_equal(out, np.zeros(6))
    lib.plf_model_status_name.restype = ctypes.c_char_p
    assert lib.plf_model_status_name(MASS_NOT_PD) == b"MASS_NOT_PD"
    header = (folder / "plf.h").read_text()
    assert "int plf_f(const double x[6], const double u[1], double xdot[6]);" in header
    assert f"#define PLF_MASS_PIVOT_RTOL {MASS_PIVOT_RTOL!r}" in header
    assert "PLF_MODEL_MASS_NOT_PD = 1" in header and "every output is 0.0" in header


def test_an_overflowing_mass_matrix_is_not_positive_definite():
    """A committed model whose M(q) is positive definite for every finite moderate q: at a deflection whose
    square overflows, M(q) has an infinite entry; C reports MASS_NOT_PD, NumPy raises."""
    x = np.array([0.0, 0.0, 1e200, 0.0, 0.0, 0.0])
    lib = _lib(GENERATED / "flm2")
    lib.flm2_f.restype = ctypes.c_int
    out = np.full(6, 7.0)
    assert lib.flm2_f(_p(x), _p(np.zeros(1)), _p(out)) == MASS_NOT_PD and np.array_equal(out, np.zeros(6))
    with pytest.raises(ModelValidityError), np.errstate(over="ignore"):
        load_model("flm2").f(x, 0.0)


def test_the_generated_c_compiles_with_wshadow(tmp_path):
    """The file-scope constants are prefixed (NAME_k_L): no parameter or local shadows them."""
    assert "-Wshadow" in STRICT_FLAGS
    cc = find_compiler()
    for name in ("flm2", "flm2_hub", "arm2"):
        src = GENERATED / name
        for f in (f"{name}.c", f"{name}_sdre.c"):
            proc = subprocess.run([*cc, "-std=c99", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic", "-c",
                                   f"-I{src}", str(src / f), "-o", str(tmp_path / "o.o")],
                                  capture_output=True, text=True, timeout=300)
            assert proc.returncode == 0, proc.stderr[-3000:]
        assert "static const double L =" not in (src / f"{name}.c").read_text()


# --- the embedded step --------------------------------------------------------------------
def test_embedded_steps_return_mass_not_pd_with_the_safe_outputs(folder, states):
    good, bad = states
    emb = EmbeddedSDRE(folder)
    cfg = emb.paper_sdre_config()
    x_ref = np.array([3.0, 0, 0, 0, 0, 0])
    assert emb.control(cfg, good, x_ref)[1] == STATUS["OK"]
    assert emb.control(cfg, bad, x_ref) == (0.0, STATUS["MASS_NOT_PD"])
    assert emb.control_held(cfg, good, x_ref)[1] == STATUS["OK"]      # the held gain is untouched
    kc = emb.paper_kf_config(True)
    H = np.zeros((3, 6))
    H[[0, 1, 2], [0, 2, 4]] = 1.0
    out, st = emb.kf_derivative(kc, bad, 0.1, H @ bad)
    assert st == STATUS["MASS_NOT_PD"] and np.array_equal(out, np.zeros(6))
    nxt, st = emb.kf_step(kc, bad, 0.1, H @ bad, 1e-4)
    assert st == STATUS["MASS_NOT_PD"] and np.array_equal(nxt, bad)    # the estimate frozen


def test_a_filter_rk4_stage_outside_the_region_is_mass_not_pd(folder, module, states):
    """xhat valid, but its rates carry the second RK4 stage (xhat + dt/2 k1) to the indefinite M: NAME_f in
    the stage reports it."""
    good, bad = states
    emb = EmbeddedSDRE(folder)
    kc = emb.paper_kf_config(True)
    H = np.zeros((3, 6))
    H[[0, 1, 2], [0, 2, 4]] = 1.0
    dt = 1e-3
    xhat = good.copy()
    xhat[1::2] = (bad[0::2] - good[0::2]) / (0.5 * dt)            # positions of stage 2 = those of bad
    assert _smallest_eigenvalue_ratio(module, xhat) > 1e-4
    nxt, st = emb.kf_step(kc, xhat, 0.0, H @ xhat, dt)
    assert st == STATUS["MASS_NOT_PD"] and np.array_equal(nxt, xhat)


# --- the compiled closed loop ---------------------------------------------------------------
def test_the_3_rad_step_stays_inside_the_region(folder, module):
    """The step that took the truncated model out of its region (M(q) indefinite at tip deflections of a
    few cm) now runs through: every recorded state has a positive definite M(q), at tip deflections far
    beyond those (the large-deflection regime, above 10 % of the length)."""
    model = load_model(folder, backend="c")
    x_ref = np.array([3.0, 0, 0, 0, 0, 0])
    run = run_sampled_fast(model, SDRERegulator(model), x_ref, 1.5)
    assert run.loop == "sampled-c" and len(run.t) == 751 and np.all(np.isfinite(run.x))
    ev = np.linalg.eigvalsh(np.moveaxis(np.asarray(module.mass_matrix(run.x[:, 0::2].T)), -1, 0))
    assert np.all(ev[:, 0] > 1e-4 * ev[:, -1])
    assert np.abs(model.tip_deflection(run.x.T)).max() > 0.09


def test_a_filter_run_completes_the_same_way(folder):
    from flmgen.control.kalman import SDREKalmanFilter

    model = load_model(folder, backend="c")
    run = run_sampled_fast(model, SDRERegulator(model), np.array([3.0, 0, 0, 0, 0, 0]), 1.5,
                           estimator=SDREKalmanFilter(model, "kf-full"), case="kf-full")
    assert run.xhat.shape == run.x.shape and run.y.shape == (len(run.t), 3) and len(run.t) == 751


def test_other_stops_carry_the_rows_so_far_too():
    model = load_model("flm2", backend="c")
    opts = LoopOptions(control_rate_hz=2000.0, record_rate_hz=500.0)
    with pytest.raises(SimulationError) as err:
        run_sampled_fast(model, SDRERegulator(model), np.array([1.57, 0, 0, 0, 0, 0]), 2.0, options=opts)
    assert not isinstance(err.value, ModelValidityError) and "diverged" in str(err.value)
    part = err.value.partial
    assert isinstance(part, Run) and len(part.t) >= 1 and part.x.shape == (len(part.t), 6)
    assert part.t[-1] <= part.stats["stopped_at_s"]


def test_a_model_that_stays_valid_runs_unchanged():
    model = load_model("flm2", backend="c")
    run = run_sampled_fast(model, SDRERegulator(model), np.array([1.57, 0, 0, 0, 0, 0]), 0.05)
    assert len(run.t) == 26 and np.all(np.isfinite(run.x))


# --- the FMU ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(folder, tmp_path_factory):
    pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
    from flmgen.export.fmu import export_fmu

    out = tmp_path_factory.mktemp("fmu")
    return export_fmu(folder, out), export_fmu(folder, out, controller=True)


@pytest.mark.parametrize("kind", ["ModelExchange", "CoSimulation"])
def test_the_fmu_returns_fmi2error_outside_the_region(fmus, module, states, kind, fmu_messages):
    from fmpy import simulate_fmu

    _, bad = states
    messages, logger = fmu_messages
    with pytest.raises(Exception, match="fmi2GetDerivatives|fmi2DoStep|fmi2GetReal"):
        simulate_fmu(str(fmus[0]), fmi_type=kind, stop_time=0.01, output_interval=1e-3, solver="Euler",
                     start_values=dict(zip(module.STATE_NAMES, bad.tolist())), logger=logger)
    assert any("the state left the model's validity region" in m and "mass matrix M(q) is not positive definite"
               in m and f"delta2={bad[4]:.9g}" in m for m in messages), messages


def test_the_closed_loop_fmu_runs_the_3_rad_step(fmus, fmu_messages):
    from fmpy import simulate_fmu

    messages, logger = fmu_messages
    res = simulate_fmu(str(fmus[1]), stop_time=1.5, output_interval=1e-3, start_values={"theta_ref": 3.0},
                       logger=logger)
    assert res["time"][-1] == pytest.approx(1.5) and np.all(np.isfinite(res["theta"]))
    assert not any("validity region" in m for m in messages), messages


# --- the parametric loop (flmgen sweep) -----------------------------------------------------
def test_the_parametric_loop_runs_the_3_rad_step(derived):
    from flmgen.sim.parametric_loop import STATUSES, load
    from flmgen.sweep.table import STATUSES as TABLE_STATUSES

    folder = derived("plfp", PAYLOAD, parametric=True)
    res = load(folder).run({}, case="sdre", duration=1.5, reference=3.0, keep_trajectory=True)
    assert "left_validity" in STATUSES and "left_validity" in TABLE_STATUSES
    assert res["status"] == "ok", res.get("message")
    traj = res["trajectory"]
    assert traj["x"].shape == (len(traj["t"]), 6) and np.all(np.isfinite(traj["x"]))
