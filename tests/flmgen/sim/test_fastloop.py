"""The compiled closed loop against the Python loop (same noise, same algorithm)."""

from __future__ import annotations

import numpy as np
import pytest

from flmgen import load_model
from flmgen.control.kalman import SDREKalmanFilter, TrueNoise
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import SimulationError
from flmgen.sim.compiled_loop import draw_noise, run_sampled_fast
from flmgen.sim.loops import LoopOptions, run_sampled

X_REF = np.array([1.57, 0, 0, 0, 0, 0])


@pytest.fixture(scope="module")
def model():
    return load_model("flm2")


def test_noise_order_matches_sequential_draws():
    a = draw_noise(np.random.default_rng(3), 5, np.array([0.1, 0.2]), 0.5, 1)
    rng = np.random.default_rng(3)
    ref = []
    for k in range(6):
        ref += list(rng.standard_normal(2) * [0.1, 0.2])
        if k < 5:
            ref.append(rng.standard_normal() * 0.5)
    assert np.array_equal(a, np.array(ref))


@pytest.mark.parametrize("case", ["sdre", "kf-hub", "kf-full"])
def test_fast_loop_agrees_with_python_loop(model, case):
    runs = []
    for runner in (run_sampled, run_sampled_fast):
        reg = SDRERegulator(model)
        est = None if case == "sdre" else SDREKalmanFilter(model, case)
        runs.append(runner(model, reg, X_REF, 0.08, estimator=est, noise=TrueNoise(),
                           rng=np.random.default_rng(9), case=case))
    py, c = runs
    assert np.allclose(c.t, py.t)
    assert np.allclose(c.x, py.x, rtol=0, atol=1e-8)
    assert np.allclose(c.u, py.u, rtol=0, atol=1e-7 * np.abs(py.u).max())
    if case != "sdre":
        assert np.allclose(c.xhat, py.xhat, rtol=0, atol=1e-8)
        idx = list(py.measured)
        noise_c, noise_py = c.y - c.x[:, idx], py.y - py.x[:, idx]
        assert np.allclose(noise_c, noise_py, rtol=0, atol=1e-12)   # the very same noise
        assert np.std(noise_py) > 1e-5
    eqs = ("sdre",) if case == "sdre" else ("sdre", "filter")
    assert c.stats["care_failures"] == 0 and max(c.stats[f"{e}_care_worst_residual"] for e in eqs) < 1e-9
    # the Python loop computes both gains at every sample k = 0..n_steps; so does the compiled one
    for e in eqs:
        assert c.stats[f"{e}_care_solves"] == py.stats[f"{e}_care_solves"] == len(np.arange(0, 0.08, 1e-4)) + 1
    assert c.stats["care_solves"] == py.stats["care_solves"]
    print(case, "max |x_c - x_py| =", np.abs(c.x - py.x).max(),
          "max |xhat_c - xhat_py| =", np.abs(c.xhat - py.xhat).max() if case != "sdre" else 0.0)


def test_fast_loop_divergence_is_reported(model):
    with pytest.raises(SimulationError, match="use --control-rate [0-9]+"):
        run_sampled_fast(model, SDRERegulator(model), X_REF, 0.2, options=LoopOptions(control_rate_hz=1000.0))


def test_fast_loop_regularize_fallback_runs_and_matches_hold_when_nothing_fails(model):
    runs = [run_sampled_fast(model, SDRERegulator(model, fallback=fb), X_REF, 0.01) for fb in ("hold", "regularize")]
    assert np.array_equal(runs[0].x, runs[1].x)
    assert runs[1].stats["sdre_care_regularized"] == 0 and runs[1].stats["care_fallbacks"] == 0


def test_fast_loop_has_one_metrics_schema(model):
    run = run_sampled_fast(model, SDRERegulator(model), X_REF, 0.005,
                           estimator=SDREKalmanFilter(model, "kf-hub"))
    keys = {f"{e}_care_{k}" for e in ("sdre", "filter") for k in
            ("solves", "failures", "held", "initial", "regularized", "retried", "cold_restarts", "worst_residual")}
    keys |= {"care_solves", "care_failures", "care_fallbacks"}
    assert keys <= set(run.stats)
    assert run.stats["care_fallbacks"] == sum(run.stats[f"{e}_care_{k}"] for e in ("sdre", "filter")
                                              for k in ("held", "initial", "regularized", "retried"))


def test_simulate_cli_compiled_path(tmp_path):
    import json

    from click.testing import CliRunner

    from flmgen.cli.main import main

    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["simulate", "--backend", "c", "--solver", "fast", "--case", "kf-full",
                                    "--duration", "0.05", "--no-figures", "-q", "--out", str(out)])
    assert res.exit_code == 0, res.output
    metrics = json.loads((out / "metrics.json").read_text())
    case = metrics["cases"]["kf-full"]
    assert case["loop"] == "sampled-c" and case["care_failures"] == 0 and case["care_solves"] == 2 * 501


@pytest.mark.parametrize("opts", [LoopOptions(gain_every=3), LoopOptions(substeps=2, control_rate_hz=5000.0),
                                  LoopOptions(gain_every=2, substeps=3, u_max=2.0)])
def test_fast_loop_agrees_with_python_loop_with_held_gains_and_substeps(model, opts):
    runs = []
    for runner in (run_sampled, run_sampled_fast):
        runs.append(runner(model, SDRERegulator(model), X_REF, 0.02, estimator=SDREKalmanFilter(model, "kf-hub"),
                           noise=TrueNoise(), rng=np.random.default_rng(2), options=opts))
    py, c = runs
    assert np.allclose(c.x, py.x, rtol=0, atol=1e-8) and np.allclose(c.xhat, py.xhat, rtol=0, atol=1e-8)
    assert np.allclose(c.u, py.u, rtol=0, atol=1e-7 * np.abs(py.u).max())
    assert c.stats["care_solves"] == py.stats["care_solves"]


def _zero_q_regulator(fallback):
    """Q = 0: the rigid-body mode is unobservable, no stabilising CARE solution anywhere."""
    from types import SimpleNamespace

    w = SimpleNamespace(base=np.zeros(6), gain=np.zeros(6), r=2.0, on="error", r_vector=lambda n: np.full(n, 2.0))
    return SimpleNamespace(weights=w, alpha=1.0, fallback=fallback)


def test_fast_loop_stops_when_there_is_no_gain_to_hold(model):
    with pytest.raises(SimulationError, match=r"failed at t = 0 s and there is no gain to hold"):
        run_sampled_fast(model, _zero_q_regulator("hold"), X_REF, 0.01)


def test_fast_loop_raise_fallback_stops_at_the_first_failure(model):
    with pytest.raises(SimulationError, match=r"failed at t = 0 s \(fallback 'raise'"):
        run_sampled_fast(model, _zero_q_regulator("raise"), X_REF, 0.01)


def test_fast_loop_scipy_retry_changes_nothing_when_the_c_solver_succeeds(model):
    a = run_sampled_fast(model, SDRERegulator(model), X_REF, 0.01)
    b = run_sampled_fast(model, SDRERegulator(model), X_REF, 0.01, scipy_retry=True)
    assert np.array_equal(a.x, b.x) and b.stats["sdre_care_retried"] == 0


def test_fast_loop_reports_a_rejected_config_as_parameter_error(model):
    from types import SimpleNamespace

    from flmgen.errors import ParameterError

    w = SimpleNamespace(base=np.ones(6), gain=np.ones(6), r=-2.0, on="error", r_vector=lambda n: np.full(n, -2.0))  # R < 0
    with pytest.raises(ParameterError, match="R > 0"):
        run_sampled_fast(model, SimpleNamespace(weights=w, alpha=1.0, fallback="hold"), X_REF, 0.01)


SCHEMA = {f"{e}_care_{k}" for e in ("sdre", "filter") for k in
          ("solves", "failures", "held", "initial", "regularized", "retried", "cold_restarts", "worst_residual")}
SCHEMA |= {"care_solves", "care_failures", "care_fallbacks"}


def test_python_and_compiled_loops_report_the_same_care_keys(model):
    runs = [runner(model, SDRERegulator(model), X_REF, 0.002, estimator=SDREKalmanFilter(model, "kf-hub"))
            for runner in (run_sampled, run_sampled_fast)]
    py, c = ({k for k in r.stats if k.startswith(("sdre_care", "filter_care", "care_"))} for r in runs)
    assert SCHEMA <= c
    assert py == c
