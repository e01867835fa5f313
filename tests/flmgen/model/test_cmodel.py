"""Generated C against the NumPy module, strict compilation, and the examples/ program."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from bounds import solve_agreement
from conftest import GENERATED, ROOT

from flmgen import load_model
from flmgen.model.cbuild import STRICT_FLAGS, build_executable, build_shared

pytestmark = [pytest.mark.filterwarnings("ignore::DeprecationWarning"),
              pytest.mark.numerics]  # run under other BLAS kernels by make test-kernels


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_generated_c_compiles_strictly(name, tmp_path):
    build_shared([GENERATED / name / f"{name}.c"], f"strict_{name}", flags=STRICT_FLAGS, directory=tmp_path)


def _rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("name", ["flm2", "flm2_hub"])
def test_c_matches_numpy(name):
    c, py = load_model(name, backend="c"), load_model(name)
    rng = np.random.default_rng(11)
    X = rng.normal(size=(6, 50)) * np.array([3, 5, 0.02, 2, 0.005, 3])[:, None]
    U = rng.normal(size=(1, 50))
    # f and sdc solve with M(q), NumPy through LAPACK, C through its own Cholesky: they agree to the
    # rounding of both; the mass matrix, output, tip and energy are formulas
    tols = [solve_agreement(py.mass_matrix(X[::2, k])) for k in range(X.shape[1])]
    for k in range(X.shape[1]):
        x, u = X[:, k], U[:, k]
        assert _rel(c.f(x, u), py.f(x, u)) <= tols[k]
        for alpha in (0.0, 0.5, 1.0):
            Ac, Bc = c.sdc(x, alpha)
            Ap, Bp = py.sdc(x, alpha)
            assert _rel(Ac, Ap) <= tols[k] and _rel(Bc, Bp) <= tols[k]
        assert _rel(c.mass_matrix(x[::2]), py.mass_matrix(x[::2])) < 1e-14
        for what in ("output", "tip_deflection", "energy"):
            assert np.all(np.abs(getattr(c, what)(x) - getattr(py, what)(x)) <= 1e-13 * np.abs(getattr(py, what)(x)))
    # batches follow the same contract
    assert np.allclose(c.f(X, U), py.f(X, U), rtol=max(tols), atol=1e-9)
    assert c.sdc(X)[0].shape == (6, 6, 50)


def test_example_program_runs_open_loop(tmp_path):
    exe = build_executable([ROOT / "examples" / "open_loop.c", GENERATED / "flm2" / "flm2.c"], "open_loop",
                           flags=STRICT_FLAGS, include_dirs=[GENERATED / "flm2"], directory=tmp_path)
    out = subprocess.run([str(exe), "0.3", "1e-4"], capture_output=True, text=True, check=True).stdout
    lines = out.strip().splitlines()
    state_c = np.array([float(v) for v in lines[-1].split()[1:]])

    py = load_model("flm2")
    h, x = 1e-4, np.zeros(6)

    def tq(t):
        return 0.05 if t < 0.1 else 0.0

    for k in range(3000):
        t = k * h
        k1 = py.f(x, tq(t))
        k2 = py.f(x + h / 2 * k1, tq(t + h / 2))
        k3 = py.f(x + h / 2 * k2, tq(t + h / 2))
        k4 = py.f(x + h * k3, tq(t + h))
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.allclose(state_c, x, rtol=1e-9, atol=1e-12)
    # after the pulse the arm coasts: its energy stays at the work done by the pulse
    energies = [float(line.split()[3]) for line in lines[:-1]]
    assert energies[-1] > 0 and abs(energies[-1] - energies[2]) < 1e-6 * energies[-1]
