"""The paper's printed model in C (flmgen/paper/compiled.py) against its NumPy module."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from bounds import solve_agreement

import flmgen.paper.model as pm
from flmgen.errors import ModelError
from flmgen.model.loader import load_model
from flmgen.paper.compiled import compiled_paper_model, source_folder

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

cbuild = pytest.importorskip("flmgen.model.cbuild")


@pytest.fixture(scope="module")
def lib():
    try:
        cbuild.find_compiler()
    except cbuild.CompilerError as exc:  # pragma: no cover - no compiler on this machine
        pytest.skip(str(exc))
    path = cbuild.build_shared([source_folder() / "paper.c"], "paper", flags=cbuild.STRICT_FLAGS)  # must compile
    return ctypes.CDLL(str(path))


def _p(a):
    return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


def test_c_f_and_sdc_match_the_numpy_module(lib):
    rng = np.random.default_rng(7)
    scale = np.array([3.0, 20.0, 0.05, 3.0, 0.01, 2.0])
    for _ in range(200):
        x = rng.uniform(-1, 1, 6) * scale
        u, alpha = rng.uniform(-10, 10), rng.choice([0.0, 1.0, rng.uniform()])
        xdot = np.zeros(6)
        lib.paper_f(_p(x), _p(np.array([u])), _p(xdot))
        ref = pm.f(x, u)
        tol = solve_agreement(pm.mass_matrix(x[0::2]))  # NumPy solves through LAPACK, the C by its own formulas
        np.testing.assert_allclose(xdot, ref, rtol=tol, atol=tol * np.abs(ref).max())
        a, b = np.zeros(36), np.zeros(6)
        lib.paper_sdc(_p(x), ctypes.c_double(alpha), _p(a), _p(b))
        a_ref, b_ref = pm.sdc(x, alpha)
        np.testing.assert_allclose(a.reshape(6, 6), a_ref, rtol=tol, atol=tol * np.abs(a_ref).max())
        np.testing.assert_allclose(b, b_ref[:, 0], rtol=tol, atol=1e-16)
        # the SDC identity holds on the C side too
        np.testing.assert_allclose(a.reshape(6, 6) @ x + b * u, xdot, rtol=1e-10, atol=1e-10 * np.abs(xdot).max())


def test_compiled_closed_loop_matches_the_python_sampled_loop():
    from flmgen.sim.scenario import Scenario, run_case

    paper = load_model("paper")
    fast = compiled_paper_model(paper)
    assert fast.backend == "c" and (fast.folder / "paper.c").is_file()
    scen = Scenario(duration=0.05, solver="fast", loop="sampled")
    ref = run_case(paper, "kf-full", scen)
    run = run_case(fast, "kf-full", scen)
    assert run.loop == "sampled-c" and ref.loop != "sampled-c"
    np.testing.assert_allclose(run.x, ref.x, rtol=0, atol=1e-9 * np.abs(ref.x).max(axis=0).max())
    np.testing.assert_allclose(run.u, ref.u, rtol=0, atol=1e-8 * np.abs(ref.u).max())


def test_only_the_paper_preset_is_accepted():
    with pytest.raises(ModelError):
        compiled_paper_model(load_model("flm2"))
