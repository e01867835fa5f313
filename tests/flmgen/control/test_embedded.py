"""The generated embedded SDRE / Kalman steps (NAME_sdre.c) against scipy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import GENERATED

from flmgen import load_model
from flmgen.control.embedded import STATUS, EmbeddedSDRE
from flmgen.model.cbuild import STRICT_FLAGS, build_shared

BASE = np.ones(6)
GAIN = np.array([10.0, 10.0, 100.0, 10.0, 100.0, 10.0])


def test_embedded_sources_compile_strictly(tmp_path):
    folder = GENERATED / "flm2"
    build_shared([folder / "flm2.c", folder / "flm2_sdre.c"], "strict_sdre", flags=STRICT_FLAGS,
                 directory=tmp_path)


@pytest.fixture(scope="module")
def emb():
    return EmbeddedSDRE(GENERATED / "flm2")


def test_controller_step_matches_scipy(emb):
    model = load_model("flm2")
    x_ref = np.array([1.57, 0, 0, 0, 0, 0])
    cfg = emb.sdre_config(BASE, GAIN, r=2.0, alpha=1.0, on_error=True)
    rng = np.random.default_rng(4)
    emb.reset()
    x = np.zeros(6)
    for _ in range(30):                              # a slowly moving state: warm starts
        x = x + rng.normal(size=6) * np.array([0.05, 0.1, 1e-4, 1e-2, 1e-5, 1e-2])
        A, B = model.sdc(x, 1.0)
        e = x - x_ref
        Q = np.diag(BASE + GAIN * e * e)
        P = sl.solve_continuous_are(A, B, Q, np.array([[2.0]]))
        u_ref = -(B.T @ P @ e) / 2.0
        u, status = emb.control(cfg, x, x_ref)
        assert status == 0
        assert np.isclose(u, u_ref, rtol=1e-8, atol=1e-10)


def test_filter_step_matches_scipy(emb):
    model = load_model("flm2")
    H = np.zeros((3, 6))
    H[0, 0] = H[1, 2] = H[2, 4] = 1.0
    V = np.diag([0.1, 0.3, 1.5])
    cfg = emb.kf_config(H, V, alpha=1.0, w=0.5)
    emb.reset()
    xhat = np.array([0.3, 0.5, 0.002, 0.0, -0.001, 0.0])
    y = H @ xhat + np.array([1e-3, 1e-4, -1e-4])
    F, G = model.sdc(xhat, 1.0)
    Gam = sl.solve_continuous_are(F.T, H.T, 0.5 * G @ G.T, V)
    ref = F @ xhat + G @ [0.2] + Gam @ H.T @ np.linalg.solve(V, y - H @ xhat)
    out, status = emb.kf_derivative(cfg, xhat, 0.2, y)
    assert status == 0
    assert np.allclose(out, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())


def test_failure_holds_the_last_gain_and_never_nan(emb):
    x_ref = np.zeros(6)
    good = emb.sdre_config(BASE, GAIN, r=2.0)
    emb.reset()
    x = np.array([0.1, 0.0, 0.001, 0.0, 0.0, 0.0])
    u_good, status = emb.control(good, x, x_ref)
    assert status == STATUS["OK"]
    # Q = 0 is a valid config, but the rigid-body mode (eigenvalue 0) is then
    # unobservable on the imaginary axis: no stabilising solution exists.
    zero_q = emb.sdre_config(np.zeros(6), np.zeros(6), r=2.0)
    u_held, status = emb.control(zero_q, x, x_ref)
    assert status == STATUS["HELD"] and np.isclose(u_held, u_good, rtol=1e-14)
    emb.reset()
    u_none, status = emb.control(zero_q, x, x_ref)          # first step: the origin CARE fails too
    assert status == STATUS["NO_GAIN"] and u_none == 0.0
    st = emb.stats()
    assert (st["sdre_care_solves"], st["sdre_care_failures"], st["sdre_care_held"], st["sdre_care_initial"]) == \
        (1, 1, 0, 0)


def test_two_models_link_into_one_program_and_match_the_python_loop(tmp_path):
    """examples/two_models.c includes both models' headers in one translation unit,
    links both embedded steps (each with its private solver) and runs both loops;
    each final state is compared with flmgen's Python sampled loop (scipy CARE)."""
    import subprocess
    from pathlib import Path

    from flmgen.control.kalman import NO_NOISE, SDREKalmanFilter
    from flmgen.control.sdre import SDRERegulator
    from flmgen.model.cbuild import build_executable
    from flmgen.sim.loops import LoopOptions, run_sampled

    root = Path(__file__).resolve().parents[3]
    names = ("flm2", "flm2_hub")
    srcs = [root / "examples" / "two_models.c"]
    for n in names:
        srcs += [GENERATED / n / f"{n}.c", GENERATED / n / f"{n}_sdre.c"]
    exe = build_executable(srcs, "two_models", flags=STRICT_FLAGS, include_dirs=[GENERATED / n for n in names],
                           directory=tmp_path)
    duration = 0.02
    out = subprocess.run([str(exe), str(duration)], capture_output=True, text=True, timeout=120, check=True).stdout
    rows = {tuple(line.split()[:2]): line.split()[2:] for line in out.splitlines()}
    x_ref = np.array([1.57, 0, 0, 0, 0, 0])
    for n in names:
        model = load_model(n)
        py = run_sampled(model, SDRERegulator(model), x_ref, duration, estimator=SDREKalmanFilter(model, "kf-full"),
                         noise=NO_NOISE, options=LoopOptions(record_rate_hz=10000.0))
        # the C program records after its last RK4 step; the Python loop records sample k = n_steps
        assert float(rows[(n, "t")][0]) == pytest.approx(py.t[-1])
        x_c = np.array(rows[(n, "x")], dtype=float)
        xh_c = np.array(rows[(n, "xhat")], dtype=float)
        assert np.allclose(x_c, py.x[-1], rtol=0, atol=1e-9), (n, x_c - py.x[-1])
        assert np.allclose(xh_c, py.xhat[-1], rtol=0, atol=1e-9), (n, xh_c - py.xhat[-1])
        assert abs(x_c[0]) > 1e-3                                   # the hub moved
        assert f"{n} counters sdre 200/0 filter 200/0" in out
