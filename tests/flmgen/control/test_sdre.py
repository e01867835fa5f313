"""The SDRE regulator (flmgen/control/sdre.py) and the CARE policy (flmgen/control/care_policy.py): validation, weights,
failure handling, per-run data."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import one_link

from flmgen.control.care_policy import CarePolicy, check_care, resolve_solver
from flmgen.control.checks import pbh_margin
from flmgen.control.design import Weights, paper_weights
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import ParameterError, RiccatiError
from flmgen.model.loader import load_model

SOLVERS = ["scipy", "fast"]


@pytest.fixture(scope="module")
def model():
    return load_model("flm2")


def sample_states(n=6, seed=1):
    rng = np.random.default_rng(seed)
    scale = np.array([1.5, 3.0, 0.03, 1.0, 0.002, 0.2])
    return [rng.uniform(-1, 1, 6) * scale for _ in range(n)]


def _solver_or_skip(name):
    if name == "fast":
        pytest.importorskip("flmgen.control.riccati")
        if resolve_solver("auto") != "auto":
            pytest.skip("the C CARE solver is not available here")


@pytest.mark.parametrize("solver", SOLVERS)
def test_care_residual_and_hurwitz_at_sample_states(model, solver):
    _solver_or_skip(solver)
    reg = SDRERegulator(model, solver=solver)
    data = reg.new_data()
    x_ref = np.zeros(6)
    x_ref[0] = 1.57
    for x in sample_states():
        k = reg.gain(x, x_ref, data)
        a, b = model.sdc(x)
        q = np.diag(reg.weights.q_diag(x, x_ref))
        p = data.care.last_p
        # independent residual of eq. 16 and closed-loop spectrum
        res = p @ a + a.T @ p - (p @ b) @ (b.T @ p) / 2.0 + q
        assert np.abs(res).max() <= 1e-8 * np.abs(p @ a).max()
        np.testing.assert_allclose(k, b.T @ p / 2.0, rtol=1e-12)
        assert np.linalg.eigvals(a - b @ k).real.max() < 0
    assert data.stats.failures == 0 and data.stats.solves == 6


def test_paper_weights_pattern_for_n_modes():
    w = paper_weights(one_link(3))
    np.testing.assert_array_equal(w.gain, [10, 10, 100, 10, 100, 10, 100, 10])
    np.testing.assert_array_equal(w.base, np.ones(8))
    assert w.r == 2.0
    x = np.arange(8.0)
    ref = np.zeros(8)
    ref[0] = 1.0
    err = paper_weights(one_link(3), on="error").q_diag(x, ref)
    st = paper_weights(one_link(3), on="state").q_diag(x, ref)
    assert err[0] == 1.0 + 10 * (0 - 1.0) ** 2 and st[0] == 1.0
    np.testing.assert_array_equal(err[1:], st[1:])
    with pytest.raises(ParameterError):
        Weights(np.ones(2), np.ones(2), on="bogus")


def test_check_care_rejects_wrong_solutions():
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [1.0]])
    q, r = np.eye(2), np.eye(1)
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    assert check_care(a, b, q, r, p).ok
    assert check_care(a, b, q, r, p, q_min=1.0).ok
    assert not check_care(a, b, q, r, p * 1.01).ok  # residual
    assert not check_care(a, b, q, r, np.full((2, 2), np.nan)).ok
    # the anti-stabilising solution has a tiny residual but a non-Hurwitz closed loop
    h = np.block([[a, -b @ b.T], [-q, -a.T]])
    w, v = np.linalg.eig(h)
    sel = v[:, w.real > 0]
    p_anti = np.real(sel[2:] @ np.linalg.inv(sel[:2]))
    chk = check_care(a, b, q, r, p_anti)
    assert not chk.ok and "Hurwitz" in chk.reason


def _failing(after):
    """A solver that works *after* calls, then fails forever."""
    calls = {"n": 0}

    def solve(a, b, q, r, p0=None):
        calls["n"] += 1
        if calls["n"] > after:
            raise np.linalg.LinAlgError("simulated failure")
        return scipy.linalg.solve_continuous_are(a, b, q, r)

    return solve


def test_hold_fallback_keeps_last_gain_and_counts(model):
    reg = SDRERegulator(model, fallback="hold", solver=_failing(after=1))
    data = reg.new_data()
    x_ref = np.zeros(6)
    x_ref[0] = 1.57
    xs = sample_states(3)
    k0 = reg.gain(xs[0], x_ref, data)
    k1 = reg.gain(xs[1], x_ref, data)
    k2 = reg.gain(xs[2], x_ref, data)
    np.testing.assert_array_equal(k0, k1)
    np.testing.assert_array_equal(k0, k2)
    st = data.stats
    assert st.solves == 3 and st.failures == 2 and st.held == 2 and st.fallbacks == 2
    assert "simulated failure" in st.last_failure


def test_hold_at_first_step_uses_the_linearisation(model):
    fails_once = {"n": 0}

    def solve(a, b, q, r, p0=None):
        fails_once["n"] += 1
        if fails_once["n"] == 1:
            return np.full_like(q, np.nan)  # a silent-NaN solver must not leak
        return scipy.linalg.solve_continuous_are(a, b, q, r)

    reg = SDRERegulator(model, fallback="hold", solver=solve)
    data = reg.new_data()
    x = sample_states(1)[0]
    k = reg.gain(x, np.zeros(6), data)
    assert np.all(np.isfinite(k)) and data.stats.failures == 1 and data.stats.initial == 1
    assert data.last_how == "initial"
    # the gain is the origin linearisation's: R^-1 B(0)^T P0 with P0 from (A(0), B(0), Q(x), R)
    a0, b0 = model.linearize()[:2]  # Linearization(A, B (NS, NU), C, D)
    q = np.diag(reg.weights.q_diag(x, np.zeros(6)))
    p0 = scipy.linalg.solve_continuous_are(a0, b0, q, np.array([[2.0]]))
    np.testing.assert_allclose(k, b0.T @ p0 / 2.0, rtol=1e-10)


def test_no_gain_at_all_raises(model):
    reg = SDRERegulator(model, fallback="hold", solver=_failing(after=0))
    with pytest.raises(RiccatiError, match="no gain to hold"):
        reg.gain(np.zeros(6), np.zeros(6), reg.new_data())


def test_non_finite_state_or_reference_is_an_error_not_a_nan_torque(model):
    for fallback in ("hold", "regularize"):
        reg = SDRERegulator(model, fallback=fallback)
        data = reg.new_data()
        good = np.zeros(6)
        reg.control(sample_states(1)[0], good, data)  # a gain is held from here on
        for bad in (np.nan, np.inf, -np.inf):
            x = good.copy()
            x[2] = bad
            with pytest.raises(ParameterError, match="finite"):
                reg.control(x, good, data)
            with pytest.raises(ParameterError, match="finite"):
                reg.control(good, x, data)
        with pytest.raises(ParameterError, match="shape"):
            reg.control(np.zeros(5), good, data)


def test_designs_are_immutable_and_runs_own_their_data(model):
    reg = SDRERegulator(model)
    with pytest.raises(AttributeError):
        reg.alpha = 0.0
    with pytest.raises(ValueError):
        reg.weights.base[0] = 5.0
    d1, d2 = reg.new_data(), reg.new_data()
    reg.gain(sample_states(1)[0], np.zeros(6), d1)
    assert d1.stats.solves == 1 and d2.stats.solves == 0 and d2.care.last_p is None


def test_regularize_fallback_retries_with_bigger_q(model):
    seen = []

    def solve(a, b, q, r, p0=None):
        seen.append(q.copy())
        if len(seen) == 1:
            raise ValueError("simulated failure")
        return scipy.linalg.solve_continuous_are(a, b, q, r)

    reg = SDRERegulator(model, fallback="regularize", solver=solve)
    data = reg.new_data()
    k = reg.gain(sample_states(1)[0], np.zeros(6), data)
    assert np.all(np.isfinite(k))
    assert data.stats.failures == 1 and data.stats.regularized == 1 and data.stats.held == 0
    assert np.all(np.diag(seen[1]) > np.diag(seen[0]))


def test_raise_fallback(model):
    reg = SDRERegulator(model, fallback="raise", solver=_failing(after=0))
    with pytest.raises(RiccatiError, match="CARE failed"):
        reg.gain(np.zeros(6), np.zeros(6))
    with pytest.raises(ParameterError):
        CarePolicy(fallback="pray")
    with pytest.raises(ParameterError):
        CarePolicy(solver="magic")


def test_auto_retries_a_failed_fast_solve_with_scipy(model, monkeypatch):
    _solver_or_skip("fast")
    from flmgen.control import riccati

    real = riccati.CareSolver.solve

    def broken(self, *a, **k):
        p, status, info = real(self, *a, return_info=True)
        return None, riccati.CareStatus.SINGULAR, info

    reg = SDRERegulator(model, solver="auto")
    data = reg.new_data()
    monkeypatch.setattr(riccati.CareSolver, "solve", broken)
    k = reg.gain(sample_states(1)[0], np.zeros(6), data)
    assert np.all(np.isfinite(k))
    assert data.stats.failures == 1 and data.stats.retried == 1 and data.last_how == "retried"


def test_pbh_margin_detects_uncontrollable_pair():
    a = np.diag([-1.0, -2.0])
    assert pbh_margin(a, np.array([1.0, 0.0])) < 1e-12
    assert pbh_margin(a, np.array([1.0, 1.0])) > 1e-3
    assert pbh_margin(a, np.array([[0.0, 1.0]]), dual=True) < 1e-12


def test_auto_without_a_compiler_is_scipy_and_says_so_once(model, monkeypatch, capsys, tmp_path):
    from flmgen.control import care_policy, riccati

    monkeypatch.setattr(care_policy, "_FAST_OK", [])
    monkeypatch.setattr(care_policy, "_NOTICE_SAID", set())
    monkeypatch.setattr(riccati, "_LIB", None)
    monkeypatch.setattr(riccati, "_DEFAULT", None)
    monkeypatch.setattr(riccati, "_EXT", None, raising=False)
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setenv("FLMGEN_CACHE", str(tmp_path / "empty-cache"))  # nothing cached to reuse
    assert resolve_solver("auto") == "scipy"
    assert resolve_solver("auto") == "scipy"
    err = capsys.readouterr().err
    assert err.count("notice:") == 1 and "using scipy" in err
    reg = SDRERegulator(model, solver="auto")
    assert np.all(np.isfinite(reg.gain(np.zeros(6), np.zeros(6), reg.new_data())))
