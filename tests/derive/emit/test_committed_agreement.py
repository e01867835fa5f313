"""The one pipeline reproduces the committed models of before it (NumPy and C), within 1e-12.

For every committed model without foreshortening (flm2, flm2_hub, arm2), the modules generated
before the single-link and chain pipelines became one (commit :data:`BEFORE`, read with
``git show`` into a temporary folder) and today's ``generated/`` ones agree at seeded random
states: f, g, sdc, mass_matrix, output, tip_deflection and energy. The old single-link API took a
scalar u and returned scalar outputs and a B of shape (NS,); the new one takes u (NU,) and returns
(NL,) outputs and B (NS, NU). Where a solve with M(q) is involved the tolerance adds the bound of
two evaluations of M^-1 Z (:func:`bounds.solve_agreement`).
"""

from __future__ import annotations

import ctypes
import importlib.util
import subprocess

import numpy as np
import pytest
from bounds import solve_agreement
from conftest import GENERATED, ROOT, import_generated

from flmgen.model.cbuild import build_shared

#: the last commit with the two pipelines (single link and chain)
BEFORE = "a3d1842"
MODELS = ("flm2", "flm2_hub", "arm2")
RTOL = 1e-12
_DP = ctypes.POINTER(ctypes.c_double)


def _git_show(path: str) -> str:
    r = subprocess.run(["git", "show", f"{BEFORE}:{path}"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        pytest.skip(f"this checkout lacks commit {BEFORE} (shallow clone?): {r.stderr.strip()[:200]}")
    return r.stdout


@pytest.fixture(scope="module")
def before(tmp_path_factory):
    """name -> folder holding the model files of commit BEFORE."""
    out = {}
    for name in MODELS:
        folder = tmp_path_factory.mktemp(f"before-{name}") / name
        folder.mkdir()
        for suffix in (".py", ".c", ".h"):
            (folder / f"{name}{suffix}").write_text(_git_show(f"generated/{name}/{name}{suffix}"))
        out[name] = folder
    return out


def _import(folder, name):
    spec = importlib.util.spec_from_file_location(f"_before_{name}_{id(folder)}", folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _states(mod, count: int, seed: int) -> np.ndarray:
    """Seeded states: joint angles ~ 2 rad, rates ~ 2 rad/s, deltas ~ 1 cm, their rates ~ 10 cm/s."""
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(count, mod.N_STATES))
    names = mod.STATE_NAMES
    for k, nm in enumerate(names):
        x[:, k] *= (2.0 if nm.startswith("theta") else 0.01) * (5.0 if nm.endswith("_dot") and nm[0] == "d" else 1.0)
    return x


def _close(new, old, what: str, rtol: float = RTOL) -> None:
    new, old = np.asarray(new, dtype=float), np.asarray(old, dtype=float)
    assert new.shape == old.shape, (what, new.shape, old.shape)
    err = np.max(np.abs(new - old)) / max(np.max(np.abs(old)), 1e-300)
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:.3g}"


def _old_u(old, u: np.ndarray):
    """The torque as the old module took it: a scalar for one input."""
    return float(u[0]) if not hasattr(old, "MODES_PER_LINK") else u


def _old_vector(old, v) -> np.ndarray:
    """An old output as (NL,) (a single-link module returned a scalar)."""
    return np.atleast_1d(np.asarray(v, dtype=float))


def _old_b(old, b) -> np.ndarray:
    """An old B or g as (NS, NU) (a single-link module returned (NS,))."""
    b = np.asarray(b, dtype=float)
    return b[:, None] if b.ndim == 1 else b


@pytest.mark.numerics
@pytest.mark.parametrize("name", MODELS)
def test_numpy_modules_agree_with_the_committed_ones(before, name):
    old, new = _import(before[name], name), import_generated(GENERATED / name)
    assert (new.N_STATES, new.N_COORDS, new.N_INPUTS) == (old.N_STATES, old.N_COORDS, getattr(old, "N_INPUTS", 1))
    assert new.STATE_NAMES == old.STATE_NAMES
    rng = np.random.default_rng(7)
    for x in _states(new, 16, seed=5):
        u = rng.normal(size=new.N_INPUTS)
        M = old.mass_matrix(x[::2])
        tol = RTOL + solve_agreement(M)
        _close(new.mass_matrix(x[::2]), M, "mass_matrix")
        _close(new.f(x, u), old.f(x, _old_u(old, u)), "f", tol)
        _close(new.g(x), _old_b(old, old.g(x)), "g", tol)
        for alpha in (1.0, 0.0, 0.4):
            (A, B), (A0, B0) = new.sdc(x, alpha), old.sdc(x, alpha)
            _close(A, A0, f"sdc A (alpha {alpha})", tol)
            _close(B, _old_b(old, B0), f"sdc B (alpha {alpha})", tol)
        _close(new.output(x), _old_vector(old, old.output(x)), "output")
        _close(new.tip_deflection(x), _old_vector(old, old.tip_deflection(x)), "tip_deflection")
        _close(new.energy(x), old.energy(x), "energy")
    # a Python number is still accepted where NU = 1
    if new.N_INPUTS == 1:
        x = _states(new, 1, seed=9)[0]
        np.testing.assert_array_equal(new.f(x, 0.3), new.f(x, np.array([0.3])))


class _C:
    """ctypes calls of one compiled model (the old single-link signatures take a double u and return doubles)."""

    def __init__(self, folder, name, tag: str):
        path = build_shared([folder / f"{name}.c"], f"{name}_{tag}", flags=("-std=c99", "-O2"),
                            symbols=(f"{name}_f", f"{name}_sdc"))
        self.lib, self.name = ctypes.CDLL(str(path)), name

    def fn(self, what, restype=ctypes.c_int):
        f = getattr(self.lib, f"{self.name}_{what}")
        f.restype = restype
        return f


def _p(a: np.ndarray):
    return a.ctypes.data_as(_DP)


@pytest.mark.numerics
@pytest.mark.parametrize("name", MODELS)
def test_c_modules_agree_with_the_committed_ones(before, name):
    new_np = import_generated(GENERATED / name)
    old_scalar = not hasattr(_import(before[name], name), "MODES_PER_LINK")
    old, new = _C(before[name], name, "before"), _C(GENERATED / name, name, "after")
    ns, nq, nu, nl = new_np.N_STATES, new_np.N_COORDS, new_np.N_INPUTS, new_np.N_LINKS
    rng = np.random.default_rng(17)
    for x in _states(new_np, 8, seed=15):
        x = np.ascontiguousarray(x)
        u = np.ascontiguousarray(rng.normal(size=nu))
        q = np.ascontiguousarray(x[::2])
        M_old, M_new = np.zeros(nq * nq), np.zeros(nq * nq)
        old.fn("mass_matrix", None)(_p(q), _p(M_old))
        new.fn("mass_matrix", None)(_p(q), _p(M_new))
        _close(M_new, M_old, "C mass_matrix")
        tol = RTOL + solve_agreement(M_old.reshape(nq, nq))
        xd_old, xd_new = np.zeros(ns), np.zeros(ns)
        if old_scalar:
            assert old.fn("f")(_p(x), ctypes.c_double(u[0]), _p(xd_old)) == 0
        else:
            assert old.fn("f")(_p(x), _p(u), _p(xd_old)) == 0
        assert new.fn("f")(_p(x), _p(u), _p(xd_new)) == 0
        _close(xd_new, xd_old, "C f", tol)
        for alpha in (1.0, 0.0):
            A_old, B_old, A_new, B_new = np.zeros(ns * ns), np.zeros(ns * nu), np.zeros(ns * ns), np.zeros(ns * nu)
            assert old.fn("sdc")(_p(x), ctypes.c_double(alpha), _p(A_old), _p(B_old)) == 0
            assert new.fn("sdc")(_p(x), ctypes.c_double(alpha), _p(A_new), _p(B_new)) == 0
            _close(A_new, A_old, "C sdc A", tol)
            _close(B_new, B_old, "C sdc B", tol)
        for what in ("output", "tip_deflection"):
            v_new = np.zeros(nl)
            new.fn(what, None)(_p(x), _p(v_new))
            if old_scalar:
                v_old = np.array([old.fn(what, ctypes.c_double)(_p(x))])
            else:
                v_old = np.zeros(nl)
                old.fn(what, None)(_p(x), _p(v_old))
            _close(v_new, v_old, f"C {what}")
        _close(new.fn("energy", ctypes.c_double)(_p(x)), old.fn("energy", ctypes.c_double)(_p(x)), "C energy")
        # the C model agrees with its own NumPy module too
        _close(xd_new, new_np.f(x, u), "C f against NumPy", tol)
