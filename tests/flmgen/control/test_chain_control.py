"""The derived two-link chain (generated/arm2) in closed loop: the compiled path (its generated NU = 2
embedded step, fastloop) against the Python reference path (SDRERegulator / SDREKalmanFilter, scipy's
CARE) with the same noise, and the step references reached per joint."""

from __future__ import annotations

import numpy as np
import pytest

from flmgen.control.kalman import TrueNoise
from flmgen.model.loader import load_model
from flmgen.sim.scenario import Scenario, run_case

REFS = (1.57, -0.785)


@pytest.fixture(scope="module")
def arm2():
    return load_model("arm2")


@pytest.fixture(scope="module")
def arm2_c():
    return load_model("arm2", backend="c")


@pytest.mark.parametrize("case", ["sdre", "kf-full"])
def test_compiled_chain_loop_agrees_with_the_python_loop_with_the_same_noise(arm2, arm2_c, case):
    sc_py = Scenario(reference=REFS, duration=0.02, solver="scipy", loop="sampled", noise=TrueNoise(torque_psd=1e-6))
    sc_c = Scenario(reference=REFS, duration=0.02, solver="fast", loop="sampled", noise=TrueNoise(torque_psd=1e-6))
    run_py, run_c = run_case(arm2, case, sc_py), run_case(arm2_c, case, sc_c)
    assert run_py.loop == "sampled" and run_c.loop == "sampled-c"
    assert run_py.u.shape[1] == 2
    assert np.abs(run_py.x - run_c.x).max() <= 1e-8 * np.abs(run_py.x).max()
    assert np.abs(run_py.u - run_c.u).max() <= 1e-8 * np.abs(run_py.u).max()
    if case != "sdre":
        assert np.abs(run_py.xhat - run_c.xhat).max() <= 1e-8 * np.abs(run_py.xhat).max()


def test_both_joints_reach_their_references_on_the_compiled_path(arm2_c):
    run = run_case(arm2_c, "sdre", Scenario(reference=REFS, duration=8.0, solver="fast"))
    theta = run.x[:, list(arm2_c.module.JOINT_STATES)]
    np.testing.assert_allclose(theta[-1], REFS, atol=0.02 * np.abs(REFS).max())
    assert run.stats["sdre_care_failures"] == 0
    assert np.all(np.isfinite(run.u))
