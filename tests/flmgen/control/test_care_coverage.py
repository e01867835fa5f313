"""Coverage of the fast CARE solver: every derivable model, stiff to soft.

The SDRE controller and SDRE Kalman filter Riccati equations of a family of
beams (paper's Table 1, a stiff steel beam with modes up to 3.9 kHz at N = 6,
a soft beam, a light and a heavy hub), N = 1 ... 12 assumed modes (n = 4 ... 26
states), are solved by the fast solver and by scipy at the first step of the
paper's scenario and along a short seeded trajectory; the fast solver must
solve every problem scipy solves. The SDC matrices are assembled here from the
modal integrals (flmgen.derive.modes.shapes.modal_data, clamped-free shapes do not
depend on N, so one N = 12 evaluation per beam serves every N) instead of a
symbolic derivation per model; the assembly is checked against the generated
model generated/flm2.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from bounds import care_agreement, care_relative_floor

from flmgen.control.riccati import (
    NMAX,
    CareSolver,
    CareStatus,
    relative_residual,
    solve_care,
    solve_care_sequence,
    solve_filter_are,
)
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.limits import MAX_LINK_MODES as MAX_MODES
from flmgen.derive.spec.limits import ParameterWarning
from flmgen.derive.spec.parse import arm_from_mapping, load_arm
from flmgen.errors import ParameterError

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

ROOT = Path(__file__).resolve().parents[3]

_TABLE1 = {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9, "density": 2710.0}
BEAMS = {
    "paper": None,  # Table 1 (default parameters)
    "stiff": ({"length": 0.6, "width": 0.02, "height": 0.002, "youngs_modulus": 200e9, "density": 7850.0},
              5.8598e-4),
    "soft": ({"length": 1.5, "width": 0.002, "height": 0.01, "youngs_modulus": 71e9, "density": 2710.0},
             5.8598e-4),
    "light-hub": (_TABLE1, 1e-6),
    "heavy-hub": (_TABLE1, 0.5),
}
# every N for the stiff beam (the issue's case), a spread of N for the others (test time)
CASES = [(beam, n) for beam in BEAMS
         for n in (range(1, MAX_MODES + 1) if beam == "stiff" else (1, 3, 8, MAX_MODES))]


def beam_params(beam):
    spec = BEAMS[beam]
    if spec is None:
        return load_arm(None).links[0]
    geometry, hub = spec
    with warnings.catch_warnings():  # the issue's stiff beam is wide in the plane of motion on purpose
        warnings.simplefilter("ignore", ParameterWarning)
        return arm_from_mapping({"beam": dict(geometry), "hub": {"inertia": hub}}, beam).links[0]


_MODAL: dict = {}


def modal(beam):
    if beam not in _MODAL:
        _MODAL[beam] = modal_data(beam_params(beam), "clamped-free", MAX_MODES)
    return _MODAL[beam]


def sdc_of(md, N):
    """Christoffel SDC (alpha = 1) of the hub-beam model with the first N modes: x -> (A, B).

    M(q) = [[J + d^T M d, S^T], [S, M]], C with C[0,0] = (M d).d', C[0,k] = (M d)_k theta',
    C[k,0] = -(M d)_k theta'; M(q) q'' = -C q' - K q + e_1 u.
    """
    S = np.array(md.s[:N])
    Mm = np.array(md.m)[:N, :N]
    Kk = np.array(md.k)[:N, :N]
    J = md.j_rigid
    ns = 2 * N + 2

    def sdc(x):
        thd, d, dd = x[1], x[2::2], x[3::2]
        Md = Mm @ d
        M = np.zeros((N + 1, N + 1))
        M[0, 0] = J + d @ Md
        M[0, 1:] = M[1:, 0] = S
        M[1:, 1:] = Mm
        rhs = np.zeros((N + 1, ns + 1))
        rhs[0, 1] = -Md @ dd
        rhs[0, 3::2] = -Md * thd
        rhs[1:, 1] = Md * thd
        rhs[1:, 2:ns:2] = -Kk
        rhs[0, ns] = 1.0
        z = np.linalg.solve(M, rhs)
        A = np.zeros((ns, ns))
        A[0::2, 1::2] = np.eye(N + 1)
        A[1::2] = z[:, :ns]
        B = np.zeros(ns)
        B[1::2] = z[:, ns]
        return A, B

    return sdc


def test_sdc_assembly_matches_generated_flm2():
    spec = importlib.util.spec_from_file_location("flm2_cov", ROOT / "generated" / "flm2" / "flm2.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sdc = sdc_of(modal("paper"), 2)
    rng = np.random.default_rng(5)
    for _ in range(3):
        x = rng.standard_normal(6) * np.array([1.0, 2.0, 1e-2, 1.0, 1e-3, 1.0])
        A, B = sdc(x)
        A2, B2 = mod.sdc(x, 1.0)
        assert np.allclose(A, A2, rtol=1e-9, atol=1e-9 * np.abs(A2).max())
        assert B2.shape == (6, 1)
        assert np.allclose(np.reshape(B, (6, 1)), B2, rtol=1e-9, atol=1e-9 * np.abs(B2).max())
        assert np.allclose(A @ x, mod.f(x, 0.0), rtol=1e-9, atol=1e-9 * np.abs(mod.f(x, 0.0)).max())


def trajectory(md, N, K=4, seed=0):
    """K seeded states along a plausible hub step: theta 0 -> 1.2 rad, small modal motion."""
    rng = np.random.default_rng(seed)
    ns = 2 * N + 2
    w = np.sqrt(np.diag(np.array(md.k)[:N, :N]) / np.diag(np.array(md.m)[:N, :N]))
    amp = 2e-3 / np.arange(1, N + 1) ** 2  # m
    xs = []
    for k in range(K):
        s = k / (K - 1)
        x = np.zeros(ns)
        x[0] = 1.2 * s + 0.01 * rng.standard_normal()
        x[1] = 3.0 * np.sin(np.pi * s) + 0.1 * rng.standard_normal()
        ph = rng.uniform(0, 2 * np.pi, N)
        x[2::2] = amp * np.sin(ph) * np.sin(np.pi * s)
        x[3::2] = amp * w * np.cos(ph) * np.sin(np.pi * s)
        xs.append(x)
    return xs


def problems(sdc, x, N):
    """(name, A, B, Q, R) of the controller and both filters at state x (paper weights)."""
    ns = 2 * N + 2
    A, B = sdc(x)
    x_ref = np.zeros(ns)
    x_ref[0] = 1.57
    gain = np.full(ns, 10.0)
    gain[2::2] = 100.0
    e = x - x_ref
    out = [("sdre", A, B[:, None], np.diag(1.0 + gain * e * e), np.array([[2.0]]))]
    Qf = 0.5 * np.outer(B, B)
    for case, idx in (("kf-hub", [0]), ("kf-full", [0] + [2 + 2 * i for i in range(N)])):
        H = np.zeros((len(idx), ns))
        H[np.arange(len(idx)), idx] = 1.0
        v = np.array([0.1] + [0.3 if i == 0 else 1.5 for i in range(len(idx) - 1)])
        out.append((case, A.T.copy(), H.T.copy(), Qf, np.diag(v)))
    return out


def closed_loop_max_re(A, B, R, P):
    return np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ P)).real.max()


def scipy_solution(A, B, Q, R):
    """scipy's P if it is a valid stabilising solution (residual <= 1e-6, Hurwitz), else None."""
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (ValueError, np.linalg.LinAlgError):
        return None, np.inf
    res = relative_residual(A, B, Q, R, P)
    if not (np.all(np.isfinite(P)) and res <= 1e-6 and closed_loop_max_re(A, B, R, P) < 0):
        return None, res
    return P, res


def check(label, A, B, Q, R, P, status, Ps, res_s):
    """The fast result must be as good as scipy's wherever scipy's is valid."""
    if Ps is None:  # scipy does not solve it: the fast solver may fail, but never lie
        if P is not None:
            assert closed_loop_max_re(A, B, R, P) < 0, label
        return
    assert status == CareStatus.OK, f"{label}: {status!r}"
    # OK: care.c's relative residual <= 1e-10; NumPy's evaluation differs by the rounding floor of both
    res_f = relative_residual(A, B, Q, R, P)
    bound = 1e-10 + 2 * care_relative_floor(A, B, Q, R, P)
    assert res_f <= bound, f"{label}: residual {res_f:.1e} > {bound:.1e} (scipy {res_s:.1e})"
    assert closed_loop_max_re(A, B, R, P) < 0, label
    # P agrees with scipy's to within what the conditioning allows: residuals over sep(Acl)
    assert np.linalg.norm(P - Ps) <= care_agreement(A, B, Q, R, P, Ps), label


@pytest.mark.parametrize("beam,N", CASES, ids=[f"{b}-N{n}" for b, n in CASES])
def test_fast_solves_what_scipy_solves(beam, N):
    md = modal(beam)
    sdc = sdc_of(md, N)
    ns = 2 * N + 2
    assert ns <= NMAX
    # first step of the scenario: at rest, cold start
    solved = 0
    for name, A, B, Q, R in problems(sdc, np.zeros(ns), N):
        Ps, res_s = scipy_solution(A, B, Q, R)
        P, status = solve_care(A, B, Q, R)
        check(f"{beam} N={N} {name} t=0", A, B, Q, R, P, status, Ps, res_s)
        solved += Ps is not None
    # along a short trajectory, warm-started from the previous solution as the SDRE loops do
    solvers = {}
    last = {}
    for k, x in enumerate(trajectory(md, N, seed=N)):
        for name, A, B, Q, R in problems(sdc, x, N):
            Ps, res_s = scipy_solution(A, B, Q, R)
            s = solvers.setdefault(name, CareSolver())
            P, status = s.solve(A, B, Q, R, last.get(name))
            if P is not None:
                last[name] = P
            check(f"{beam} N={N} {name} step {k}", A, B, Q, R, P, status, Ps, res_s)
            solved += Ps is not None
    assert solved > 0  # the family is meaningful: scipy solves (nearly) all of it


# --- input checks of the per-call path -------------------------------------------


def _small():
    A = np.array([[0.0, 1.0], [-2.0, -0.1]])
    B = np.array([[0.0], [1.0]])
    return A, B, np.eye(2), np.array([[2.0]])


@pytest.mark.parametrize("which", ["A", "B", "Q", "R", "P0"])
def test_complex_input_is_a_parameter_error(which):
    A, B, Q, R = _small()
    args = {"A": A, "B": B, "Q": Q, "R": R, "P0": np.eye(2)}
    args[which] = args[which] + 0j  # complex dtype, even with zero imaginary part
    with pytest.raises(ParameterError, match=f"must be real: {which} is complex"):
        solve_care(args["A"], args["B"], args["Q"], args["R"], P0=args["P0"])
    with pytest.raises(ParameterError, match="complex"):
        solve_care(A, B, Q, 2.0 + 1e-3j)
    with pytest.raises(ParameterError, match="complex"):
        solve_filter_are(A + 0j, B.T, Q, R)
    with pytest.raises(ParameterError, match="complex"):
        solve_care_sequence(np.array([A]) * (1 + 0j), B, Q, R)


def test_every_input_form_gives_the_same_solution():
    # exact float64 arrays (the extension's zero-copy path) and converted forms agree bit for bit
    A, B, Q, R = _small()
    P, status = solve_care(A, B, Q, R)
    assert status == CareStatus.OK
    Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
    assert np.linalg.norm(P - Ps) <= care_agreement(A, B, Q, R, P, Ps)
    forms = [
        (A.tolist(), B.ravel().tolist(), Q.tolist(), 2),  # lists and an int R
        (np.asfortranarray(A), B[:, 0], np.asfortranarray(Q), 2.0),  # non-C-contiguous
        (A, B.astype(np.float32), Q.astype(int), R.ravel()),  # other dtypes, R as (1,)
        (A, B, Q, np.float64(2.0)),  # numpy scalar
        (np.asarray(A, dtype=">f8"), B, Q, R),  # non-native byte order
    ]
    for a, b, q, r in forms:
        P2, status2 = solve_care(a, b, q, r)
        assert status2 == CareStatus.OK
        assert np.array_equal(P2, P)


def test_extension_and_ctypes_paths_agree():
    from flmgen.control.riccati import _extension

    if _extension() is None:
        pytest.skip("the CPython extension is not available here (no Python headers)")
    A, B, Q, R = _small()
    fast = CareSolver()
    slow = CareSolver()
    slow._ext = None  # force the ctypes path
    P0 = None
    for k in range(5):
        Ak = A + 0.01 * k * np.eye(2)
        P1, s1, i1 = fast.solve(Ak, B, Q, R, P0, return_info=True)
        P2, s2, i2 = slow.solve(Ak, B, Q, R, P0, return_info=True)
        assert s1 == s2 == CareStatus.OK and np.array_equal(P1, P2) and i1 == i2
        P0 = P1
    # invalid values are caught by the C checks on both paths, with the same message
    for s in (fast, slow):
        with pytest.raises(ParameterError, match="finite"):
            s.solve(np.full((2, 2), np.nan), B, Q, R)
        with pytest.raises(ParameterError, match="R must be symmetric positive definite"):
            s.solve(A, B, Q, -R)
        with pytest.raises(ParameterError, match="shape"):
            s.solve(A, B, np.eye(3), R)


def test_every_derivable_model_fits_the_compiled_solver():
    # `flmgen derive` allows N <= MAX_MODES; the solver must take n = 2N + 2 (so that
    # --solver auto/fast never refuses a model that scipy can run)
    assert 2 * MAX_MODES + 2 <= NMAX
    from flmgen.control.riccati import _library

    assert _library().lib.care_nmax() == NMAX


def test_threads_sharing_a_solver_get_correct_results():
    # the extension releases the GIL for n > 8; the solver's lock keeps its workspace private
    import threading

    rng = np.random.default_rng(3)
    n = 12
    A = rng.standard_normal((n, n)) / np.sqrt(n) - 0.5 * np.eye(n)
    B = rng.standard_normal((n, 2))
    Q, R = np.eye(n), np.eye(2)
    problems = [(A + 0.05 * k * np.eye(n), B, Q, R) for k in range(6)]
    expected = [scipy.linalg.solve_continuous_are(*p) for p in problems]
    # each thread's P is the single-threaded one (the same C code on the same input), and that
    # agrees with scipy's to within the conditioning
    single = [solve_care(*p)[0] for p in problems]
    tols = [care_agreement(*p, Pk, Ps) for p, Pk, Ps in zip(problems, single, expected)]
    solver = CareSolver()
    errors = []

    def work(seed):
        order = np.random.default_rng(seed).permutation(60) % 6
        for k in order:
            P, status = solver.solve(*problems[k])
            if status != CareStatus.OK or not np.linalg.norm(P - expected[k]) <= tols[k]:
                errors.append((seed, int(k), status))

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors


def test_reported_residual_is_relative_residual(tmp_path):
    # info.residual (computed in C from the balanced quantities) is the same measure as
    # flmgen.control.riccati.relative_residual, checked away from the rounding floor: a build that
    # stops at once accepts a perturbed warm start, whose residual is ~1e-5.
    import ctypes

    from flmgen.control.riccati import CSRC, _InfoC
    from flmgen.model.cbuild import build_shared

    path = build_shared([CSRC / "care.c"], "care_loose", directory=tmp_path,
                        flags=("-std=c99", "-O2", "-DCARE_NMAX=26", "-DCARE_TOL=1e-2",
                               "-DCARE_ACCEPT_TOL=1"))
    lib = ctypes.CDLL(str(path))
    ws = ctypes.create_string_buffer(lib.care_workspace_bytes())
    vp = ctypes.c_void_p
    sdc = sdc_of(modal("stiff"), 4)  # badly scaled: the balancing is far from the identity
    rng = np.random.default_rng(2)
    for name, A, B, Q, R in problems(sdc, trajectory(modal("stiff"), 4)[2], 4):
        Ps = scipy.linalg.solve_continuous_are(A, B, Q, R)
        E = rng.standard_normal(Ps.shape)
        P0 = Ps * (1 + 1e-5 * (E + E.T))
        A, B, Q, R, P0 = (np.ascontiguousarray(X, dtype=float) for X in (A, B, Q, R, P0))
        P = np.full_like(P0, np.nan)
        info = _InfoC()
        n, m = B.shape
        st = lib.care_solve(n, m, vp(A.ctypes.data), vp(B.ctypes.data), vp(Q.ctypes.data),
                            vp(R.ctypes.data), vp(P0.ctypes.data), vp(P.ctypes.data), ws,
                            ctypes.byref(info))
        assert st == CareStatus.OK and info.iterations == 0, name
        rr = relative_residual(A, B, Q, R, P)
        assert 1e-8 < rr < 1e-2, name
        # two evaluations of the same quantity: they differ by at most both rounding floors
        assert info.residual == pytest.approx(rr, rel=0, abs=2 * care_relative_floor(A, B, Q, R, P)), name
