"""The written contract of the embedded steps (NAME_sdre.h): statuses, safe values,
first-step policy, fallbacks, retry hook, counters, filter integration, and the
Python wrapper's input checks. References are computed here with scipy / NumPy."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import GENERATED, one_link

from flmgen import load_model
from flmgen.control.design import paper_design, paper_weights
from flmgen.control.embedded import RETRY_FN, STATUS, EmbeddedSDRE, load_library
from flmgen.errors import ParameterError

NS = 6
X = np.array([0.3, 0.5, 0.002, 0.01, -0.001, 0.02])
X_REF = np.array([1.57, 0, 0, 0, 0, 0])
H3 = np.zeros((3, NS))
H3[0, 0] = H3[1, 2] = H3[2, 4] = 1.0
V3 = np.diag([0.1, 0.3, 1.5])


@pytest.fixture(scope="module")
def model():
    return load_model("flm2")


@pytest.fixture()
def emb():
    e = EmbeddedSDRE(GENERATED / "flm2")
    e.reset()
    return e


def _good(e):
    return e.sdre_config(np.ones(NS), paper_weights(one_link(2)).gain, 2.0)


def _kf(e, **kw):
    return e.kf_config(H3, V3, w=0.5, **kw)


# --- wrapper input checks ---------------------------------------------------------------
@pytest.mark.parametrize("bad", [
    lambda e, c, kc: e.control(c, np.array([0.1]), X_REF),
    lambda e, c, kc: e.control(c, X, np.array([])),
    lambda e, c, kc: e.control(c, X.astype(complex), X_REF),
    lambda e, c, kc: e.control(c, np.array(["a"] * NS), X_REF),
    lambda e, c, kc: e.control(c, X.reshape(2, 3), X_REF),
    lambda e, c, kc: e.control(kc, X, X_REF),
    lambda e, c, kc: e.kf_derivative(kc, X, 0.0, np.array([0.1, 0.2])),
    lambda e, c, kc: e.kf_derivative(kc, X, 0.0, np.zeros(4)),
    lambda e, c, kc: e.kf_derivative(kc, X[:5], 0.0, np.zeros(3)),
    lambda e, c, kc: e.kf_derivative(kc, X, "1", np.zeros(3)),
    lambda e, c, kc: e.kf_step(c, X, 0.0, np.zeros(3), 1e-4),
    lambda e, c, kc: e.kf_config(H3, np.eye(2), w=0.5),
    lambda e, c, kc: e.kf_config(np.zeros((7, NS)), np.eye(7), w=0.5),
    lambda e, c, kc: e.sdre_config(np.ones(5), np.ones(NS), 2.0),
    lambda e, c, kc: e.sdre_config(np.ones(NS), np.ones(NS), 2.0, fallback="pray"),
])
def test_wrapper_rejects_wrong_shapes_and_dtypes(emb, bad):
    with pytest.raises(ParameterError):
        bad(emb, _good(emb), _kf(emb))


# --- statuses and safe values -----------------------------------------------------------
def test_nonfinite_inputs_give_nan_input_and_zero_outputs(emb):
    cfg, kc = _good(emb), _kf(emb)
    state_cfg = emb.sdre_config(np.ones(NS), np.ones(NS), 2.0, on_error=False)
    for fresh in (True, False):
        if not fresh:
            assert emb.control(cfg, X, X_REF)[1] == STATUS["OK"]
            assert emb.kf_derivative(kc, X, 0.1, H3 @ X)[1] == STATUS["OK"]
        for bad in (np.nan, np.inf, -np.inf):
            xb = X.copy()
            xb[0] = bad
            assert emb.control(cfg, xb, X_REF) == (0.0, STATUS["NAN_INPUT"])
            rb = X_REF.copy()
            rb[3] = bad
            assert emb.control(state_cfg, X, rb) == (0.0, STATUS["NAN_INPUT"])
            for args in ((xb, 0.1, H3 @ X), (X, bad, H3 @ X), (X, 0.1, np.array([0.3, bad, 0.0]))):
                out, st = emb.kf_derivative(kc, *args)
                assert st == STATUS["NAN_INPUT"] and np.array_equal(out, np.zeros(NS))
                nxt, st = emb.kf_step(kc, *args, 1e-4)
                assert st == STATUS["NAN_INPUT"] and np.all(np.isfinite(nxt))
                if np.all(np.isfinite(args[0])):
                    assert np.array_equal(nxt, args[0])          # estimate frozen


@pytest.mark.parametrize("field, value", [("r", 0.0), ("r", -1.0), ("r", np.nan), ("r", np.inf),
                                          ("alpha", np.nan), ("weights_on_error", 2), ("fallback", 3),
                                          ("fallback", -1)])
def test_bad_controller_config_is_rejected_also_when_a_gain_is_held(emb, field, value):
    cfg = _good(emb)
    u_good, st = emb.control(cfg, X, X_REF)
    assert st == STATUS["OK"]
    bad = _good(emb)
    if field == "r":  # R = diag(r), one weight per input
        bad.r[0] = value
    else:
        setattr(bad, field, value)
    assert emb.control(bad, X, X_REF) == (0.0, STATUS["BAD_CONFIG"])
    assert emb.control_held(bad, X, X_REF) == (0.0, STATUS["BAD_CONFIG"])
    assert emb.control(cfg, X, X_REF)[1] == STATUS["OK"]


@pytest.mark.parametrize("field, index, value", [("q0", 2, -1.0), ("q2", 1, -1e-3), ("q0", 0, np.nan),
                                                 ("q2", 5, np.inf), ("regularize_eps", 0, -1e-8),
                                                 ("regularize_eps", 2, np.nan)])
def test_bad_weight_arrays_are_rejected(emb, field, index, value):
    bad = _good(emb)
    getattr(bad, field)[index] = value
    assert emb.control(bad, X, X_REF) == (0.0, STATUS["BAD_CONFIG"])


@pytest.mark.parametrize("mutate", [
    lambda c: setattr(c, "p", 7), lambda c: setattr(c, "p", 0), lambda c: setattr(c, "p", -1),
    lambda c: setattr(c, "p", 100), lambda c: c.V.__setitem__(0, -0.1),
    lambda c: c.V.__setitem__(1, 0.05),                                    # not symmetric
    lambda c: [c.V.__setitem__(i, v) for i, v in ((0, 1.0), (1, 2.0), (3, 2.0), (4, 1.0))],  # indefinite
    lambda c: c.H.__setitem__(3, np.nan), lambda c: setattr(c, "w", -0.5), lambda c: setattr(c, "w", np.inf),
    lambda c: setattr(c, "alpha", np.nan), lambda c: setattr(c, "noise_on_input", 5),
    lambda c: (setattr(c, "noise_on_input", 0), c.KWKt.__setitem__(0, -1.0)),
    lambda c: (setattr(c, "noise_on_input", 0), c.KWKt.__setitem__(1, 1.0)),
])
def test_bad_filter_config_after_a_good_step(emb, mutate):
    kc = _kf(emb)
    assert emb.kf_derivative(kc, X, 0.1, H3 @ X)[1] == STATUS["OK"]
    bad = _kf(emb)
    mutate(bad)
    y = np.zeros(int(bad.p)) if 1 <= bad.p <= NS else np.zeros(1)
    out, st = emb.kf_derivative(bad, X, 0.1, y)
    assert st == STATUS["BAD_CONFIG"] and np.array_equal(out, np.zeros(NS))
    nxt, st = emb.kf_step(bad, X, 0.1, y, 1e-4, held=True)
    assert st == STATUS["BAD_CONFIG"] and np.array_equal(nxt, X)


def test_bad_dt_and_uninitialised_workspace(emb):
    kc = _kf(emb)
    for dt in (0.0, -1e-4, np.nan, np.inf):
        nxt, st = emb.kf_step(kc, X, 0.1, H3 @ X, dt)
        assert st == STATUS["BAD_ARGUMENT"] and np.array_equal(nxt, X)
    lib = emb.lib
    raw = ctypes.create_string_buffer(len(emb.sdre_ws))            # zeros: never initialised
    u = ctypes.c_double(5.0)
    dp = ctypes.POINTER(ctypes.c_double)
    st = lib.flm2_sdre_control(ctypes.byref(_good(emb)), X.ctypes.data_as(dp), X_REF.ctypes.data_as(dp), raw,
                               ctypes.byref(u))
    assert st == STATUS["UNINITIALISED"] and u.value == 0.0
    st = lib.flm2_sdre_control(None, X.ctypes.data_as(dp), X_REF.ctypes.data_as(dp), emb.sdre_ws, ctypes.byref(u))
    assert st == STATUS["NULL_ARGUMENT"] and u.value == 0.0
    assert lib.flm2_sdre_control(ctypes.byref(_good(emb)), X.ctypes.data_as(dp), X_REF.ctypes.data_as(dp),
                                 emb.sdre_ws, None) == STATUS["NULL_ARGUMENT"]


def test_overflowing_torque_is_replaced_by_zero(emb):
    cfg = emb.sdre_config(np.ones(NS), np.zeros(NS), 2.0)
    assert emb.control(cfg, X, X_REF)[1] == STATUS["OK"]
    big = np.array([1.7e308, 0, 0, 0, 0, 0])
    u, st = emb.control_held(cfg, big, -big)                      # K e overflows
    assert (u, st) == (0.0, STATUS["NONFINITE_RESULT"])


# --- first-step policy, fallbacks, hook ---------------------------------------------------
def _origin_gain(model, q, r=2.0):
    a0, b0 = model.sdc(np.zeros(NS), 1.0)
    p0 = sl.solve_continuous_are(a0, b0, q, np.array([[r]]))
    return (b0.T @ p0) / r


def test_first_step_failure_uses_the_origin_linearisation(emb, model):
    cfg = emb.sdre_config(np.ones(NS), np.zeros(NS), 2.0)          # Q = I
    x_bad = np.array([0, 0, 1e100, 0, 0, 0.0])                     # A(x) ~ 1e100: the CARE fails there
    u, st = emb.control(cfg, x_bad, x_bad)
    assert st == STATUS["INITIAL"] and u == 0.0
    u, st = emb.control_held(cfg, X, X_REF)
    assert st == STATUS["OK"]
    assert np.isclose(u, -_origin_gain(model, np.eye(NS)) @ (X - X_REF), rtol=1e-9)
    _, st = emb.control(cfg, x_bad, x_bad)                          # later failures hold
    assert st == STATUS["HELD"]
    s = emb.stats()
    assert (s["sdre_care_solves"], s["sdre_care_failures"], s["sdre_care_initial"], s["sdre_care_held"]) == \
        (2, 2, 1, 1)


def test_filter_first_step_failure_uses_the_origin_linearisation(emb, model):
    kc = _kf(emb)
    x_bad = np.array([0, 0, 1e100, 0, 0, 0.0])
    _, st = emb.kf_derivative(kc, x_bad, 0.0, H3 @ x_bad)
    assert st in (STATUS["INITIAL"], STATUS["NONFINITE_RESULT"])
    assert emb.stats()["filter_care_initial"] == 1
    # the held Gamma is the origin's: compare one held RK4 step with NumPy
    f0, g0 = model.sdc(np.zeros(NS), 1.0)
    gam0 = sl.solve_continuous_are(f0.T, H3.T, 0.5 * g0 @ g0.T, V3)
    kf0 = gam0 @ H3.T @ np.linalg.inv(V3)
    y = H3 @ X + 1e-3
    nxt, st = emb.kf_step(kc, X, 0.2, y, 1e-4, held=True)
    assert st == STATUS["OK"]
    assert np.allclose(nxt, _rk4(model, X, 0.2, y, kf0, 1e-4), rtol=1e-9, atol=1e-13)


def test_no_stabilising_solution_and_fallback_none(emb):
    zero_q = emb.sdre_config(np.zeros(NS), np.zeros(NS), 2.0)      # rigid mode unobservable
    assert emb.control(zero_q, X, X_REF) == (0.0, STATUS["NO_GAIN"])
    emb.reset()
    none = emb.sdre_config(np.zeros(NS), np.zeros(NS), 2.0, fallback="raise")
    assert emb.control(_good(emb), X, X_REF)[1] == STATUS["OK"]
    assert emb.control(none, X, X_REF) == (0.0, STATUS["FAILED"])
    assert emb.stats()["sdre_care_held"] == 0


def test_regularize_fallback_solves_with_the_regularised_q(emb, model):
    base = np.ones(NS)
    base[0] = 0.0                                                  # theta unweighted: no stabilising P
    cfg = emb.sdre_config(base, np.zeros(NS), 2.0, on_error=False, fallback="regularize")
    u, st = emb.control(cfg, X, X_REF)
    assert st == STATUS["OK"] and emb.stats()["sdre_care_regularized"] == 1
    a, b = model.sdc(X, 1.0)
    p = sl.solve_continuous_are(a, b, np.diag(base) + 1e-8 * np.eye(NS), np.array([[2.0]]))
    assert np.isclose(u, -(b.T @ p) @ (X - X_REF) / 2.0, rtol=1e-5)
    s = emb.stats()
    assert (s["sdre_care_solves"], s["sdre_care_failures"], s["sdre_care_held"]) == (1, 1, 0)


@pytest.fixture(scope="module")
def crippled():
    """The steps with the cold start capped at 2 sign iterations: every cold
    start fails, a warm start from the exact P still certifies."""
    lib = load_library(GENERATED / "flm2", extra_flags=("-DFLM2_CARE_SIGN_MAXIT=2",), stem="sdre_nocold")
    return EmbeddedSDRE(GENERATED / "flm2", library=lib)


def test_retry_hook_is_certified_and_counted(crippled, model):
    e = crippled
    e.set_scipy_retry(False)
    e.reset()
    cfg = _good(e)
    assert e.control(cfg, X, X_REF) == (0.0, STATUS["NO_GAIN"])
    e.set_scipy_retry(True)
    e.reset()
    u, st = e.control(cfg, X, X_REF)
    a, b = model.sdc(X, 1.0)
    q = np.diag(np.ones(NS) + paper_weights(one_link(2)).gain * (X - X_REF) ** 2)
    p = sl.solve_continuous_are(a, b, q, np.array([[2.0]]))
    assert st == STATUS["OK"] and np.isclose(u, -(b.T @ p) @ (X - X_REF) / 2.0, rtol=1e-8)
    s = e.stats()
    assert (s["sdre_care_failures"], s["sdre_care_retried"]) == (1, 1)
    calls = []

    def liar(ctx, n, m, A, B, Q, R, P):                            # proposes P = I: never certified
        calls.append((n, m))
        np.ctypeslib.as_array(P, (n * n,))[:] = np.eye(n).ravel()
        return 0

    hook = RETRY_FN(liar)
    e.reset()
    e.lib.flm2_sdre_set_care_hook(e.sdre_ws, hook, None)
    u2, st = e.control(cfg, X, X_REF)
    assert calls and calls[0] == (NS, 1)
    assert e.stats()["sdre_care_retried"] == 0
    e.set_scipy_retry(False)


# --- filter integration -----------------------------------------------------------------
def _rk4(model, xhat, u, y, kf, dt):
    def d(z):
        return model.f(z, u) + kf @ (y - H3 @ z)
    k1 = d(xhat)
    k2 = d(xhat + 0.5 * dt * k1)
    k3 = d(xhat + 0.5 * dt * k2)
    k4 = d(xhat + dt * k3)
    return xhat + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_kf_step_is_one_rk4_step_with_the_gain_solved_once(emb, model):
    kc = _kf(emb)
    y = H3 @ X + np.array([1e-3, -2e-4, 1e-4])
    nxt, st = emb.kf_step(kc, X, 0.3, y, 1e-3)
    f, g = model.sdc(X, 1.0)
    gam = sl.solve_continuous_are(f.T, H3.T, 0.5 * g @ g.T, V3)
    kf = gam @ H3.T @ np.linalg.inv(V3)
    assert st == STATUS["OK"]
    assert np.allclose(nxt, _rk4(model, X, 0.3, y, kf, 1e-3), rtol=1e-9, atol=1e-12)
    assert emb.stats()["filter_care_solves"] == 1                  # one filter CARE for four stages
    nxt2, st = emb.kf_step(kc, nxt, 0.3, y, 1e-3, held=True)
    assert st == STATUS["OK"] and emb.stats()["filter_care_solves"] == 1
    assert np.allclose(nxt2, _rk4(model, nxt, 0.3, y, kf, 1e-3), rtol=1e-9, atol=1e-12)


def test_held_filter_gain_follows_the_current_measurement_count(emb):
    assert emb.kf_derivative(_kf(emb), X, 0.1, H3 @ X)[1] == STATUS["OK"]
    hub = emb.kf_config(H3[:1], V3[:1, :1], w=0.5)
    out, st = emb.kf_step(hub, X, 0.1, X[:1], 1e-4, held=True)    # p changed: gain re-formed from Gamma
    assert st == STATUS["OK"] and np.all(np.isfinite(out))


# --- paper initialisers -----------------------------------------------------------------
def test_paper_initialisers_match_the_python_defaults(emb):
    c = emb.paper_sdre_config()
    w = paper_weights(one_link(2))
    assert list(c.r) == [w.r] and list(c.q0) == list(w.base) and list(c.q2) == list(w.gain)
    assert (c.weights_on_error, c.alpha, c.fallback, list(c.regularize_eps)) == (1, 1.0, 0, [1e-8, 1e-6, 1e-4])
    for full, case in ((True, "kf-full"), (False, "kf-hub")):
        k = emb.paper_kf_config(full)
        d = paper_design(one_link(2), case)
        p = len(d.v)
        assert k.p == p and k.noise_on_input == 1 and k.w == d.w
        assert np.array_equal(np.array(k.V[: p * p]).reshape(p, p), np.diag(d.v))
        h = np.array(k.H[: p * NS]).reshape(p, NS)
        assert np.array_equal(h, H3[:p] if full else H3[:1])


def test_kf_step_in_place(emb):
    """xhat_next may alias xhat: same result as out of place; a NaN estimate is not laundered."""
    kc = _kf(emb)
    y = H3 @ X
    ref, st = emb.kf_step(kc, X, 0.2, y, 1e-4)
    assert st == STATUS["OK"]
    emb.reset()
    dp = ctypes.POINTER(ctypes.c_double)
    buf = X.copy()
    u = np.array([0.2])
    st = emb.lib.flm2_kf_step(ctypes.byref(kc), buf.ctypes.data_as(dp), u.ctypes.data_as(dp), y.ctypes.data_as(dp), 1e-4,
                              emb.kf_ws, buf.ctypes.data_as(dp))
    assert st == STATUS["OK"] and np.array_equal(buf, ref)
    buf[1] = np.nan
    u = np.array([0.2])
    st = emb.lib.flm2_kf_step(ctypes.byref(kc), buf.ctypes.data_as(dp), u.ctypes.data_as(dp), y.ctypes.data_as(dp), 1e-4,
                              emb.kf_ws, buf.ctypes.data_as(dp))
    assert st == STATUS["NAN_INPUT"] and np.array_equal(buf, np.zeros(NS))


def test_held_gain_is_readable(emb, model):
    assert emb.gain() is None
    cfg = _good(emb)
    u, st = emb.control(cfg, X, X_REF)
    a, b = model.sdc(X, 1.0)
    q = np.diag(np.ones(NS) + paper_weights(one_link(2)).gain * (X - X_REF) ** 2)
    k = b.T @ sl.solve_continuous_are(a, b, q, np.array([[2.0]])) / 2.0
    assert st == STATUS["OK"] and np.allclose(emb.gain(), k, rtol=1e-8)
    assert u == pytest.approx(-emb.gain() @ (X - X_REF), rel=1e-14)
