"""The SDRE Kalman filter (flmgen/control/kalman.py) and the noisy sampled loop."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from conftest import one_link

from flmgen.control.kalman import SDREKalmanFilter, TrueNoise, measured_indices, paper_design
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import ParameterError
from flmgen.model.loader import load_model
from flmgen.sim.loops import LoopOptions, run_sampled
from flmgen.sim.metrics import run_metrics

# 5 kHz is the lowest rate validated stable for the paper's weights; short runs keep tests fast.
FAST_OPTS = LoopOptions(control_rate_hz=5000.0, record_rate_hz=1000.0)


@pytest.fixture(scope="module")
def model():
    return load_model("flm2")


def x_ref():
    r = np.zeros(6)
    r[0] = 1.57
    return r


def test_measurement_cases():
    assert measured_indices(one_link(2), "kf-hub") == (0,)
    assert measured_indices(one_link(2), "kf-full") == (0, 2, 4)
    assert measured_indices(one_link(3), "kf-full") == (0, 2, 4, 6)
    np.testing.assert_array_equal(paper_design(one_link(2), "kf-full").v, [0.1, 0.3, 1.5])
    np.testing.assert_array_equal(paper_design(one_link(3), "kf-full").v, [0.1, 0.3, 1.5, 1.5])
    np.testing.assert_array_equal(paper_design(one_link(2), "kf-hub").v, [0.1])
    assert paper_design(one_link(2), "kf-hub").w == 0.5
    with pytest.raises(ParameterError):
        measured_indices(one_link(2), "kf-everything")


@pytest.mark.parametrize("case", ["kf-hub", "kf-full"])
def test_filter_riccati_residual_and_stable_error_dynamics(model, case):
    kf = SDREKalmanFilter(model, case)
    rng = np.random.default_rng(4)
    for _ in range(4):
        xh = rng.uniform(-1, 1, 6) * np.array([1.5, 3.0, 0.03, 1.0, 0.002, 0.2])
        data = kf.new_data()
        k = kf.gain(xh, data)
        gamma = data.care.last_p
        f, _ = model.sdc(xh)
        g = model.g(xh)
        h, v = kf.h, kf.v
        res = f @ gamma + gamma @ f.T - gamma @ h.T @ np.linalg.inv(v) @ h @ gamma + 0.5 * g @ g.T  # eq. 21
        assert np.abs(res).max() <= 1e-8 * np.abs(f @ gamma).max()
        np.testing.assert_allclose(k, gamma @ h.T @ np.linalg.inv(v), rtol=1e-12)
        assert np.linalg.eigvals(f - k @ h).real.max() < 0
        assert np.all(np.linalg.eigvalsh(gamma) > -1e-12 * np.abs(gamma).max())


@pytest.fixture(scope="module")
def noisy_runs(model):
    from flmgen.control.care_policy import resolve_solver

    solver = resolve_solver("auto")  # the C solver (scipy retry) if it builds, else scipy
    runs = {}
    for case in ("kf-hub", "kf-full"):
        reg = SDRERegulator(model, solver=solver)
        est = SDREKalmanFilter(model, case, solver=solver)
        runs[case] = run_sampled(model, reg, x_ref(), 0.6, estimator=est, noise=TrueNoise(),
                                 rng=np.random.default_rng(11), options=FAST_OPTS, case=case)
    return runs


@pytest.mark.parametrize("case", ["kf-hub", "kf-full"])
def test_estimation_error_bounded_and_below_measurement_error(noisy_runs, model, case):
    run = noisy_runs[case]
    m = run_metrics(run, model)
    noise = TrueNoise()
    for name, raw in m["measurement_rms"].items():
        assert m["estimation_rms"][name] < raw, (name, m["estimation_rms"][name], raw)
    # raw sensor error matches the configured sensor noise (independent check of the injection)
    assert m["measurement_rms"]["theta"] == pytest.approx(noise.hub_angle_std, rel=0.15)
    err = np.abs(run.xhat - run.x)
    assert err[:, 0].max() < 5 * noise.hub_angle_std
    assert err[:, 2].max() < 0.05 * np.abs(run.x[:, 2]).max()
    assert m["care_failures"] == 0


def test_same_seed_same_numbers(model):
    def once(seed):
        reg = SDRERegulator(model)
        est = SDREKalmanFilter(model, "kf-full")
        return run_sampled(model, reg, x_ref(), 0.02, estimator=est, noise=TrueNoise(),
                           rng=np.random.default_rng(seed), options=FAST_OPTS, case="kf-full")

    a, b, c = once(5), once(5), once(6)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.xhat, b.xhat)
    np.testing.assert_array_equal(a.y, b.y)
    assert not np.array_equal(a.y, c.y)


def test_filter_care_failure_is_counted_and_held(model, monkeypatch):
    calls = {"n": 0}

    def flaky(a, b, q, r, p0=None):
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            raise np.linalg.LinAlgError("simulated Hamiltonian eigenvalue on the imaginary axis")
        return scipy.linalg.solve_continuous_are(a, b, q, r)

    est = SDREKalmanFilter(model, "kf-hub", fallback="hold", solver=flaky)
    run = run_sampled(model, SDRERegulator(model), x_ref(), 0.01, estimator=est, noise=TrueNoise(),
                      options=FAST_OPTS, case="kf-hub")
    st = run.stats
    assert st["filter_care_failures"] == st["filter_care_held"] > 0
    assert st["care_failures"] == st["filter_care_failures"] + st["sdre_care_failures"]
    held = st["filter_care_held"] + st["sdre_care_held"] + st["sdre_care_initial"] + st["filter_care_initial"]
    assert st["care_fallbacks"] == held
    assert np.all(np.isfinite(run.xhat))
