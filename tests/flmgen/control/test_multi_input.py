"""Several inputs checked against an independent result: two single-link models.

The "pair" (tests/pair_model.py) is two copies of the committed generated/flm2 side by
side, presented in a 2-link chain's state ordering with two joint torques. The copies
do not interact, so with the paper's (diagonal) weights every NU = 2 computation must
decompose into two single-link ones: the SDRE gain into the two single-link gains in
blocks, the closed loop with references (r1, r2) into two single-link loops with r1
and r2 -- on the Python path and on the compiled path (the NU = 2 embedded step and
fast loop) -- and the compiled NU = 2 loop must agree with the Python loop.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
import step_harness
from conftest import GENERATED
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pair_model import PERM, make_module, write_c_folder

from flmgen.control.care_policy import care_residual
from flmgen.control.design import measured_indices, paper_design, paper_weights
from flmgen.control.embedded import RETRY_FN, STATUS, EmbeddedSDRE
from flmgen.control.kalman import NO_NOISE, SDREKalmanFilter, TrueNoise
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import ModelError, ParameterError
from flmgen.model.layout import layout_of
from flmgen.model.loader import Model, load_model
from flmgen.sim.loops import LoopOptions, run_continuous, run_sampled
from flmgen.sim.scenario import Scenario, run_case

REFS = (1.57, -0.785)


@pytest.fixture(scope="module")
def pair_module():
    return make_module()


@pytest.fixture(scope="module")
def pair_folder(pair_module, tmp_path_factory):
    return write_c_folder(tmp_path_factory.mktemp("pair"), pair_module)


@pytest.fixture(scope="module")
def pair(pair_module):
    return Model.from_module(pair_module, name="pair", folder=None, backend="numpy")


@pytest.fixture(scope="module")
def pair_c(pair_module, pair_folder):
    return Model.from_module(pair_module, name="pair", folder=pair_folder, backend="c")


@pytest.fixture(scope="module")
def single():
    return load_model("flm2")


def _x_ref(r1, r2):
    x = np.zeros(12)
    x[0], x[2] = r1, r2
    return x


def _state(rng):
    x = rng.normal(size=12) * np.array([0.5, 2.0] * 2 + [0.01, 0.5] * 4)
    return x


# --- layout, weights, design ------------------------------------------------------------
def test_the_layouts_of_a_single_link_and_of_the_pair(single, pair):
    lay = single.layout
    assert (lay.n_inputs, lay.joint_states, lay.link_mode_states, lay.link_lengths) == (1, (0,), ((2, 4),), (0.9,))
    lay = pair.layout
    assert (lay.n_inputs, lay.joint_states, lay.link_mode_states) == (2, (0, 2), ((4, 6), (8, 10)))
    assert lay.mode_states == (4, 6, 8, 10) and lay.torque_columns == ("u1", "u2")
    assert single.layout.torque_columns == ("u",)


def test_a_layout_that_does_not_fit_the_state_is_refused(pair_module):
    import types

    bad = types.SimpleNamespace(**{**vars(pair_module), "JOINT_STATES": (0, 4)})
    with pytest.raises(ModelError, match="layout"):
        layout_of(bad)
    bad = types.SimpleNamespace(**{**vars(pair_module), "N_INPUTS": 3})
    with pytest.raises(ModelError, match="layout"):
        layout_of(bad)


def test_paper_weights_and_filter_design_per_joint_and_link(pair, single):
    lay = pair.layout
    w2, w1 = paper_weights(lay), paper_weights(single.layout)
    for p in PERM:  # every state of the pair weighted as its single-link counterpart
        assert np.array_equal(w2.base[p], w1.base) and np.array_equal(w2.gain[p], w1.gain)
    assert np.array_equal(w2.r_vector(2), [2.0, 2.0])
    for case in ("kf-hub", "kf-full"):
        idx2 = measured_indices(lay, case)
        v2 = dict(zip(idx2, paper_design(lay, case).v))
        idx1 = measured_indices(single.layout, case)
        v1 = dict(zip(idx1, paper_design(single.layout, case).v))
        for p in PERM:
            assert {int(p[i]): v for i, v in v1.items()} == {i: v2[i] for i in map(int, p[list(idx1)])}
        assert len(idx2) == 2 * len(idx1)
    assert TrueNoise().sensor_std((0, 2, 4), (0, 2)).tolist() == [TrueNoise().hub_angle_std] * 2 + [5e-5]


def test_per_input_r_must_fit_the_inputs(pair):
    from flmgen.control.design import Weights

    w = paper_weights(pair.layout)
    with pytest.raises(ParameterError, match="R has 3 entries"):
        SDRERegulator(pair, Weights(w.base, w.gain, r=(1.0, 2.0, 3.0)))
    with pytest.raises(ParameterError, match="R must be positive"):
        Weights(w.base, w.gain, r=(1.0, -2.0))


# --- the SDRE gain ------------------------------------------------------------------------
@pytest.mark.parametrize("solver", ["scipy", "fast"])
def test_the_two_input_gain_is_the_two_single_link_gains_in_blocks(pair, single, solver):
    rng = np.random.default_rng(3)
    reg2, reg1 = SDRERegulator(pair, solver=solver), SDRERegulator(single, solver=solver)
    for _ in range(5):
        x, xr = _state(rng), _x_ref(*rng.uniform(-2, 2, 2))
        data = reg2.new_data(warm_start=False)
        k = reg2.gain(x, xr, data)
        assert k.shape == (2, 12)
        for j, p in enumerate(PERM):
            kj = reg1.gain(x[p], xr[p])
            assert np.abs(k[j, p] - kj).max() <= 1e-9 * np.abs(kj).max()
            other = np.setdiff1d(np.arange(12), p)
            assert np.abs(k[j, other]).max() <= 1e-9 * np.abs(kj).max()
        a, b = pair.sdc(x)
        q = np.diag(reg2.weights.q_diag(x, xr))
        res, kt, _ = care_residual(a, b, q, np.diag([0.5, 0.5]), data.care.last_p)
        assert res < 1e-10 and np.allclose(kt, k, rtol=0, atol=1e-12 * np.abs(k).max())
        u = reg2.torque(k, x, xr)
        assert u.shape == (2,)
        for j, p in enumerate(PERM):
            assert u[j] == pytest.approx(reg1.control(x[p], xr[p])[0], rel=1e-9)


def test_a_diagonal_r_per_joint_scales_each_joint_as_a_single_link_r(pair, single):
    from flmgen.control.design import Weights

    w2 = paper_weights(pair.layout)
    reg2 = SDRERegulator(pair, Weights(w2.base, w2.gain, r=(0.5, 8.0)))
    x, xr = _state(np.random.default_rng(5)), _x_ref(*REFS)
    k = reg2.gain(x, xr)
    for j, (p, r) in enumerate(zip(PERM, (0.5, 8.0))):
        kj = SDRERegulator(single, paper_weights(single.layout, r=r)).gain(x[p], xr[p])
        assert np.abs(k[j, p] - kj).max() <= 1e-9 * np.abs(kj).max()


# --- closed loops: the pair equals two single-link loops ----------------------------------
OPTS = LoopOptions(control_rate_hz=10000.0, record_rate_hz=1000.0)


def _pair_vs_singles(run2, runs1, rtol=1e-8):
    for j, (p, r1) in enumerate(zip(PERM, runs1)):
        scale = np.abs(r1.x).max(axis=0) + 1e-12
        assert np.all(np.abs(run2.x[:, p] - r1.x) <= rtol * scale + 1e-15)
        assert np.abs(run2.u[:, j] - r1.u[:, 0]).max() <= rtol * np.abs(r1.u).max()
        if r1.xhat is not None:
            assert np.all(np.abs(run2.xhat[:, p] - r1.xhat) <= rtol * (np.abs(r1.xhat).max(axis=0) + 1e-12) + 1e-15)


@pytest.mark.parametrize("case", ["sdre", "kf-hub"])
def test_python_sampled_loop_of_the_pair_equals_two_single_link_loops(pair, single, case):
    reg2, reg1 = SDRERegulator(pair, solver="fast"), SDRERegulator(single, solver="fast")
    est2 = SDREKalmanFilter(pair, case, solver="fast") if case != "sdre" else None
    est1 = SDREKalmanFilter(single, case, solver="fast") if case != "sdre" else None
    xhat0 = np.zeros(12)
    xhat0[[1, 3]] = 0.05, -0.02  # a wrong initial estimate, so the filter works
    run2 = run_sampled(pair, reg2, _x_ref(*REFS), 0.03, estimator=est2, xhat0=xhat0, options=OPTS, case=case)
    runs1 = [run_sampled(single, reg1, _x_ref(*REFS)[p], 0.03, estimator=est1, xhat0=xhat0[p], options=OPTS,
                         case=case) for p in PERM]
    assert run2.u.shape == (len(run2.t), 2)
    _pair_vs_singles(run2, runs1)


@pytest.mark.parametrize("case", ["sdre", "kf-hub", "kf-full"])
def test_compiled_loop_of_the_pair_equals_two_single_link_compiled_loops(pair_c, case):
    single_c = load_model(GENERATED / "flm2", backend="c")
    sc2 = Scenario(reference=REFS, duration=0.5, solver="fast", noise=NO_NOISE)
    run2 = run_case(pair_c, case, sc2)
    assert run2.loop == "sampled-c" and run2.u.shape == (len(run2.t), 2)
    runs1 = [run_case(single_c, case, Scenario(reference=r, duration=0.5, solver="fast", noise=NO_NOISE))
             for r in REFS]
    _pair_vs_singles(run2, runs1)
    assert run2.stats["sdre_care_failures"] == 0


@pytest.mark.parametrize("case", ["sdre", "kf-full"])
def test_compiled_two_input_loop_agrees_with_the_python_loop_with_the_same_noise(pair, pair_c, case):
    sc = Scenario(reference=REFS, duration=0.02, solver="fast", loop="sampled",
                  noise=TrueNoise(torque_psd=1e-6))  # torque noise on both joints, sensor noise
    run_py, run_c = run_case(pair, case, sc), run_case(pair_c, case, sc)
    assert run_py.loop == "sampled" and run_c.loop == "sampled-c"
    assert np.abs(run_py.x - run_c.x).max() <= 1e-8 * np.abs(run_py.x).max()
    assert np.abs(run_py.u - run_c.u).max() <= 1e-8 * np.abs(run_py.u).max()
    if case != "sdre":
        assert np.abs(run_py.xhat - run_c.xhat).max() <= 1e-8 * np.abs(run_py.xhat).max()
        assert np.abs(run_py.y - run_c.y).max() <= 1e-12


@pytest.mark.parametrize("case", ["sdre", "kf-hub"])
def test_continuous_loop_of_the_pair_runs_with_two_torques(pair, single, case):
    reg2 = SDRERegulator(pair, solver="fast")
    est2 = SDREKalmanFilter(pair, case, solver="fast") if case != "sdre" else None
    est1 = SDREKalmanFilter(single, case, solver="fast") if case != "sdre" else None
    opts = LoopOptions(record_rate_hz=1000.0)
    xhat0 = np.zeros(12)
    xhat0[3] = 0.02
    run2 = run_continuous(pair, reg2, _x_ref(*REFS), 0.02, estimator=est2, xhat0=xhat0, options=opts)
    run1 = run_continuous(single, SDRERegulator(single, solver="fast"), _x_ref(*REFS)[PERM[1]], 0.02,
                          estimator=est1, xhat0=xhat0[PERM[1]], options=opts)
    assert run2.u.shape == (len(run2.t), 2)
    # different adaptive steps for the 12- and 6-state systems: equal to the integrator's tolerance only
    assert np.abs(run2.x[:, PERM[1]] - run1.x).max() <= 1e-4 * np.abs(run1.x).max()
    assert np.abs(run2.u[:, 1] - run1.u[:, 0]).max() <= 1e-4 * np.abs(run1.u).max()


# --- the embedded NU = 2 step -------------------------------------------------------------
@pytest.fixture(scope="module")
def emb(pair_folder):
    return EmbeddedSDRE(pair_folder)


def test_embedded_two_input_step_matches_the_python_gain_and_paper_configs(emb, pair, single):
    reg = SDRERegulator(pair, solver="scipy")
    w = reg.weights
    cfg = emb.sdre_config(w.base, w.gain, w.r)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x, xr = _state(rng), _x_ref(*REFS)
        emb.reset()
        u, status = emb.control(cfg, x, xr)
        k = reg.gain(x, xr)
        assert status == STATUS["OK"] and u.shape == (2,)
        assert np.abs(emb.gain() - k).max() <= 1e-9 * np.abs(k).max()
        assert np.allclose(u, reg.torque(k, x, xr), rtol=1e-9, atol=0)
        u_held, status = emb.control_held(cfg, x + 0.01, xr)
        assert status == STATUS["OK"] and np.allclose(u_held, -emb.gain() @ (x + 0.01 - xr), rtol=1e-12)
    pc = emb.paper_sdre_config()
    assert list(pc.r) == [2.0, 2.0] and list(pc.q2) == list(w.gain) and list(pc.q0) == list(w.base)
    lay = pair.layout
    for full, case in ((0, "kf-hub"), (1, "kf-full")):
        kc = emb.paper_kf_config(full)
        idx = measured_indices(lay, case)
        assert kc.p == len(idx)
        h = np.array(kc.H[: kc.p * 12]).reshape(kc.p, 12)
        assert [int(np.argmax(r)) for r in h] == list(idx)
        v = np.array(kc.V[: kc.p * kc.p]).reshape(kc.p, kc.p)
        assert np.array_equal(np.diag(v), paper_design(lay, case).v)


def test_embedded_filter_step_matches_the_python_filter(emb, pair):
    est = SDREKalmanFilter(pair, "kf-full", solver="scipy")
    cfg = emb.kf_config(est.h, est.v, w=est.design.w)
    rng = np.random.default_rng(11)
    xh, u = _state(rng), np.array([0.7, -0.3])
    y = xh[list(est.indices)] + 1e-3
    emb.reset()
    xdot, status = emb.kf_derivative(cfg, xh, u, y)
    kf = est.gain(xh)
    assert status == STATUS["OK"]
    ref = est.derivative(xh, u, y, kf)
    assert np.abs(xdot - ref).max() <= 1e-9 * np.abs(ref).max()
    with pytest.raises(ParameterError, match="u must have shape"):
        emb.kf_step(cfg, xh, 0.5, y, 1e-4)


def test_embedded_two_input_step_keeps_its_contract_on_bad_input(emb, pair):
    w = paper_weights(pair.layout)
    good = emb.sdre_config(w.base, w.gain, w.r)
    x, xr = _state(np.random.default_rng(2)), _x_ref(*REFS)
    emb.reset()
    assert emb.control(good, x, xr)[1] == STATUS["OK"]
    for bad_x in (np.nan, np.inf, -np.inf):
        xb = x.copy()
        xb[3] = bad_x
        u, status = emb.control(good, xb, xr)
        assert status == STATUS["NAN_INPUT"] and np.array_equal(u, [0.0, 0.0])
    for r in ((2.0, 0.0), (np.nan, 2.0), (2.0, -1.0), (np.inf, 2.0)):
        u, status = emb.control(emb.sdre_config(w.base, w.gain, r), x, xr)
        assert status == STATUS["BAD_CONFIG"] and np.array_equal(u, [0.0, 0.0])
    xb = x.copy()
    k = emb.gain()
    i = int(np.argmax(np.abs(k[1])))
    assert abs(k[1, i]) > 1.0
    xb[i] = 1.7e308  # finite input, overflowing torque of joint 2: never a non-finite output
    u, status = emb.control_held(good, xb, xr)
    assert status == STATUS["NONFINITE_RESULT"] and np.array_equal(u, [0.0, 0.0])
    est = SDREKalmanFilter(pair, "kf-hub")
    kc = emb.kf_config(est.h, est.v, w=0.5)
    y = x[[0, 2]]
    assert emb.kf_step(kc, x, np.zeros(2), y, 1e-4)[1] == STATUS["OK"]
    out, status = emb.kf_step(kc, x, np.array([0.0, np.nan]), y, 1e-4)
    assert status == STATUS["NAN_INPUT"] and np.array_equal(out, x)
    out, status = emb.kf_derivative(kc, x, np.array([np.inf, 0.0]), y)
    assert status == STATUS["NAN_INPUT"] and np.array_equal(out, np.zeros(12))


def test_the_retry_hook_is_offered_the_two_input_problem(emb, pair):
    seen = []

    def hook(ctx, n, m, a, b, q, r, p):
        seen.append((n, m, np.ctypeslib.as_array(r, (m * m,)).copy()))
        return 1  # decline: the step falls back

    fn = RETRY_FN(hook)
    w = paper_weights(pair.layout)
    cfg = emb.sdre_config(np.zeros(12), np.zeros(12), (0.5, 3.0))  # Q = 0: no stabilising solution
    emb.reset()
    emb.lib.pair_sdre_set_care_hook(emb.sdre_ws, fn, None)
    u, status = emb.control(cfg, _state(np.random.default_rng(1)), _x_ref(*REFS))
    assert seen and seen[0][0] == 12 and seen[0][1] == 2
    assert np.array_equal(seen[0][2], [0.5, 0.0, 0.0, 3.0])
    assert status in (STATUS["NO_GAIN"], STATUS["INITIAL"]) and np.all(np.isfinite(u))
    emb.set_scipy_retry(False)
    del w


# --- the NU = 2 step under the sanitizers, and a property test ------------------------------
SPECIALS = (0.0, 0.1, -1.0, 1e100, 1e200, 1.7976931348623157e308, np.nan, np.inf, -np.inf, 5e-324)


@pytest.fixture(scope="module", params=["pair", "arm2"])
def harness(request, pair_folder, tmp_path_factory):
    """The step harness on the pair's step and on the derived two-link chain's (generated/arm2: also 12
    states, 2 torques, the same layout), under ASan + UBSan."""
    tmp = tmp_path_factory.mktemp("san_pair")
    name = request.param
    folder = pair_folder if name == "pair" else GENERATED / name
    return step_harness.build(folder, name, tmp)


X0 = np.array([0.3, 0.5, -0.2, 0.1, 0.002, 0.01, -0.001, 0.02, 0.001, -0.01, 0.0005, 0.01])
GAIN = tuple(100.0 if i in (4, 6, 8, 10) else 10.0 for i in range(12))  # Section 6.1's q2 on the pair


def sdre_rec(op=0, r=(2.0, 2.0), alpha=1.0, woe=1, fallback=0, q0=(1.0,) * 12, q2=GAIN, x=X0, x_ref=None):
    x_ref = _x_ref(*REFS) if x_ref is None else x_ref
    vals = [*r, alpha, woe, fallback, 1e-8, 1e-6, 1e-4, *q0, *q2, *x, *x_ref]
    return " ".join([str(op)] + [step_harness.fmt(v) for v in vals])


def kf_rec(op=3, p=2, u=(0.2, -0.1), xhat=X0, y=None, dt=1e-4, noi=1):
    h = np.zeros((12, 12))
    for i, j in enumerate([0, 2, 4, 6, 8, 10][:max(0, min(p, 6))]):
        h[i, j] = 1.0
    pp = max(1, min(p, 12))
    v = np.zeros(144)
    v[: pp * pp] = np.diag(np.linspace(0.1, 1.5, pp)).ravel()
    y = X0[[0, 2, 4, 6, 8, 10, 1, 3, 5, 7, 9, 11]] if y is None else y
    vals = [p, 1.0, noi, 0.5, 0, 1e-8, 1e-6, 1e-4, *h.ravel(), *v, *(0.5 * np.eye(12)).ravel(), *xhat, *u, *y, dt]
    return " ".join([str(op)] + [step_harness.fmt(v) for v in vals])


def test_two_input_step_sweep_under_the_sanitizers(harness):
    recs = []
    for v in SPECIALS:
        for i in range(12):
            x = X0.copy()
            x[i] = v
            for op in (0, 1):
                recs += ["5", sdre_rec(op, x=x), sdre_rec(0), sdre_rec(op, x=x, fallback=2)]
            for op in (2, 3, 4):
                recs += ["5", kf_rec(op, xhat=x), kf_rec(3), kf_rec(op, xhat=x, p=6, noi=0)]
        for op in (0, 1):
            recs += [sdre_rec(op, r=(v, 2.0)), sdre_rec(op, r=(2.0, v)), sdre_rec(op, alpha=v)]
        for op in (2, 3, 4):
            recs += [kf_rec(op, u=(v, 0.0)), kf_rec(op, u=(0.0, v)), kf_rec(op, dt=v)]
    for p in (0, -1, 13, 100):
        recs.append(kf_rec(3, p=p))
    out = step_harness.run(harness, recs)
    assert out.strip() == f"ok {sum(1 for r in recs if r != '5')}"


anyfloat = st.one_of(st.sampled_from(SPECIALS), st.floats(width=64),
                     st.floats(allow_nan=False, allow_infinity=False, width=64).map(lambda v: v * 1e-3))
vec = st.lists(anyfloat, min_size=12, max_size=12)


@st.composite
def records(draw):
    out = []
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.integers(0, 5))
        if kind <= 1:
            out.append(sdre_rec(kind, r=(draw(anyfloat), draw(anyfloat)), fallback=draw(st.integers(-1, 3)),
                                x=np.array(draw(vec)), x_ref=np.array(draw(vec))))
        elif kind <= 4:
            out.append(kf_rec(kind, p=draw(st.integers(-1, 7)), u=(draw(anyfloat), draw(anyfloat)),
                              xhat=np.array(draw(vec)), dt=draw(st.one_of(st.just(1e-4), anyfloat))))
        else:
            out.append("5")
        if draw(st.booleans()):
            out += [sdre_rec(0), kf_rec(3)]
    return out


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(recs=records())
def test_two_input_step_random_calls_under_the_sanitizers(harness, recs):
    assert step_harness.run(harness, recs).startswith("ok ")


def test_the_two_input_step_compiles_cleanly_with_warnings_as_errors(pair_folder, tmp_path):
    from flmgen.model.cbuild import build_shared

    build_shared([pair_folder / "pair.c", pair_folder / "pair_sdre.c"], "pair_strict",
                 flags=("-std=c99", "-O2", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic"), include_dirs=[pair_folder],
                 symbols=("pair_sdre_control",))
    assert ctypes.sizeof(ctypes.c_double) == 8


# --- scenario, metrics, figures and the CLI -----------------------------------------------
@pytest.fixture(scope="module")
def compiled_runs(pair_c):
    """The sdre case on the compiled path, 5 s: the pair with (r1, r2) and flm2 with r1 and with r2."""
    single_c = load_model(GENERATED / "flm2", backend="c")
    run2 = run_case(pair_c, "sdre", Scenario(reference=REFS, duration=5.0, solver="fast"))
    runs1 = [run_case(single_c, "sdre", Scenario(reference=r, duration=5.0, solver="fast")) for r in REFS]
    return single_c, run2, runs1


def test_per_joint_and_per_link_metrics_equal_the_single_link_metrics(pair_c, compiled_runs):
    from flmgen.sim.metrics import run_metrics

    single_c, run2, runs1 = compiled_runs
    m2 = run_metrics(run2, pair_c)
    assert list(m2["joints"]) == ["theta1", "theta2"] and list(m2["links"]) == ["1", "2"]
    for j, (name, r1) in enumerate(zip(("theta1", "theta2"), runs1)):
        m1 = run_metrics(r1, single_c)
        joint, link = m2["joints"][name], m2["links"][str(j + 1)]
        assert joint["reference_rad"] == REFS[j]
        assert np.isfinite(m1["settling_time_s"])  # 5 s is enough for the paper's weights
        assert m1["joints"]["theta"]["final_theta_rad"] == pytest.approx(joint["final_theta_rad"], rel=1e-7)
        for key in ("settling_time_s", "overshoot_pct", "peak_torque_Nm"):
            assert joint[key] == pytest.approx(m1[key], rel=1e-7, abs=1e-12), key
        for k, mode in enumerate(("delta1", "delta2")):
            pair_mode = f"delta{j + 1}_{k + 1}"
            assert link["peak_delta_m"][pair_mode] == pytest.approx(m1["peak_delta_m"][mode], rel=1e-7)
            assert link["vibration_decay_s"][pair_mode] == pytest.approx(m1["vibration_decay_s"][mode], rel=1e-7)
        assert link["peak_tip_deflection_m"] == pytest.approx(m1["peak_tip_deflection_m"], rel=1e-7)
    assert m2["settling_time_s"] == max(v["settling_time_s"] for v in m2["joints"].values())
    assert m2["peak_torque_Nm"] == max(v["peak_torque_Nm"] for v in m2["joints"].values())
    assert set(m2["vibration_decay_s"]) == {"delta1_1", "delta1_2", "delta2_1", "delta2_2"}


def test_chain_figures_per_joint_and_per_link(pair_c, compiled_runs, tmp_path):
    from flmgen.plots.figures import write_figures

    _, run2, _ = compiled_runs
    kf = run_case(pair_c, "kf-hub", Scenario(reference=REFS, duration=0.1, solver="fast"))
    paths = write_figures({"sdre": run2, "kf-hub": kf}, tmp_path, pair_c)
    names = [p.name for p in paths]
    assert names[:4] == ["sdre_torque_joint1.png", "sdre_angle_joint1.png", "sdre_torque_joint2.png",
                         "sdre_angle_joint2.png"]
    assert "sdre_link2_mode2.png" in names and "kf_angle_joint2.png" in names and "kf_link1_mode1.png" in names
    assert len(names) == 4 + 4 + 2 + 4 and all(p.stat().st_size > 1000 for p in paths)


def test_a_reference_count_that_does_not_fit_the_joints_is_refused(pair, single):
    with pytest.raises(ParameterError, match=r"--reference.*2 angle"):
        run_case(pair, "sdre", Scenario(reference=1.57, duration=0.01))
    with pytest.raises(ParameterError, match=r"--reference.*1 angle"):
        run_case(single, "sdre", Scenario(reference=(1.0, 2.0), duration=0.01))
    with pytest.raises(ParameterError, match="--reference"):
        Scenario(reference=(1.0, float("nan")))
    assert np.array_equal(Scenario(reference=REFS).x_ref_for(pair), _x_ref(*REFS))


def _pair_numpy_folder(pair_folder):
    """The pair folder with a pair.py that builds the module (so load_model can import it by path)."""
    from pathlib import Path

    tests = Path(__file__).resolve().parents[2]
    (pair_folder / "pair.py").write_text(
        f"import sys\nsys.path.insert(0, {str(tests)!r})\nfrom pair_model import make_module as _make\n"
        "globals().update(vars(_make()))\n")
    return pair_folder


def test_simulate_cli_runs_a_two_joint_model_with_one_reference_per_joint(pair_folder, tmp_path):
    import json

    from click.testing import CliRunner

    from flmgen.cli.main import main

    folder = _pair_numpy_folder(pair_folder)
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--reference", "1.57,-0.785", "--case",
                                    "all", "--duration", "0.01", "--loop", "sampled", "--solver", "fast",
                                    "--record-rate", "1000", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"]["reference"] == [1.57, -0.785] and doc["model"]["n_inputs"] == 2
    assert doc["cases"]["kf-full"]["joints"]["theta2"]["reference_rad"] == -0.785
    assert (out / "sdre.csv").read_text().splitlines()[0].startswith("t,u1,u2,theta1,theta1_dot,theta2")
    assert (out / "kf_link2_mode2.png").is_file() and not (out / "fig2_control_input.png").exists()
    for ref, n in (("1.57", 2), ("1,2,3", 2)):
        res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--reference", ref, "--duration", "0.01",
                                        "--out", str(tmp_path / "bad"), "-q"])
        assert res.exit_code == 2 and "error:" in res.output and "--reference" in res.output, res.output
        assert f"needs {n} angle" in res.output and not (tmp_path / "bad").exists()


def test_simulate_cli_refuses_two_references_for_a_single_link_and_a_non_number(tmp_path):
    from click.testing import CliRunner

    from flmgen.cli.main import main

    for ref in ("1.57,-0.785", "abc", "1.57,"):
        res = CliRunner().invoke(main, ["simulate", "--reference", ref, "--duration", "0.01", "--out",
                                        str(tmp_path / "o"), "-q"])
        assert res.exit_code == 2 and res.output.startswith("error:") and "--reference" in res.output, res.output
        assert "Traceback" not in res.output and not (tmp_path / "o").exists()


def test_pointwise_checks_of_the_pair(pair, single):
    from flmgen.control.checks import check_model, measurement_matrix, sample_states

    X = sample_states(pair, 4, seed=1)
    assert X.shape == (12, 4) and np.abs(X[[0, 2]]).max() <= np.pi and np.abs(X[[4, 6, 8, 10]]).max() <= 0.02
    h = measurement_matrix(pair, "hub-modes")
    assert [int(np.argmax(r)) for r in h] == [0, 2, 4, 6, 8, 10]
    assert measurement_matrix(pair, "tip").shape == (2, 12)
    rep2, rep1 = check_model(pair, samples=4), check_model(single, samples=4)
    assert rep2.controllable_everywhere and rep1.controllable_everywhere
    # the hub-frame tip sensors of both links cannot observe the joint angles (nothing depends on them)
    assert rep2.observable_everywhere["hub"] and not rep2.observable_everywhere["tip"]
    assert rep1.observable_everywhere == rep2.observable_everywhere


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_one_input_step_renders_exactly_the_committed_files(name):
    """The NU > 1 branches of the step templates leave a single-link model's step byte for byte as committed."""
    import json

    from flmgen.derive.emit.step import render_embedded_step, step_context

    folder = GENERATED / name
    desc = json.loads((folder / "model.json").read_text())
    assert step_context(desc)["nu"] == 1
    files = render_embedded_step(desc)
    for fname in (f"{name}_sdre.c", f"{name}_sdre.h", f"{name}_care.c", f"{name}_care.h"):
        assert files[fname] == (folder / fname).read_text(), fname


def test_the_step_tracks_a_gravity_equilibrium_per_joint(pair_module):
    from pair_model import description

    from flmgen.derive.emit.step import step_context

    desc = {**description(pair_module), "features": {"gravity": True}}
    ctx = step_context(desc)
    assert ctx["has_gravity"] and ctx["joint_states"] == [0, 2]  # the equilibrium of every joint's reference
    ctx = step_context(description(pair_module))
    assert ctx["nu"] == 2 and ctx["paper"]["kf_full_idx"] == [0, 2, 4, 6, 8, 10] and ctx["paper"]["kf_hub_p"] == 2


def test_saturation_and_held_gains_agree_between_the_compiled_and_python_two_input_loops(pair, pair_c):
    opts = LoopOptions(control_rate_hz=10000.0, record_rate_hz=1000.0, u_max=1.0, gain_every=3)
    sc = Scenario(reference=REFS, duration=0.02, solver="fast", loop="sampled", options=opts)
    run_py, run_c = run_case(pair, "kf-hub", sc), run_case(pair_c, "kf-hub", sc)
    assert np.abs(run_py.u).max() == 1.0 and np.any(np.abs(run_py.u[:, 1]) < 1.0)  # both joints saturate at times
    assert np.abs(run_py.x - run_c.x).max() <= 1e-8 * np.abs(run_py.x).max()
    assert np.abs(run_py.u - run_c.u).max() <= 1e-8


def test_a_weights_file_may_give_one_r_per_joint(pair, tmp_path):
    from flmgen.control.weights_file import load_weights

    path = tmp_path / "w.toml"
    path.write_text("[weights]\nr = [0.5, 8.0]\n")
    base = paper_weights(pair.layout)
    w = load_weights(path, pair.state_names, base)
    assert np.array_equal(w.r_vector(2), [0.5, 8.0])
    path.write_text("[weights]\nr = [0.5, -8.0]\n")
    with pytest.raises(ParameterError, match=r"r\[1\]"):
        load_weights(path, pair.state_names, base)
