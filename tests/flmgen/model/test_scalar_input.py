"""The temporary adapter of single-link models generated with a scalar torque (flmgen/model/scalar_input.py).

generated/flm2 still has the scalar API (u a number, g and B (NS,), output a number, three rows of C);
generated/arm2 has the unified one. Delete this file with the adapter.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from conftest import GENERATED, import_generated

from flmgen.model.loader import load_model
from flmgen.model.scalar_input import adapt_module, c_build, c_is_scalar_input, is_scalar_input


@pytest.fixture(scope="module")
def legacy():
    return import_generated(GENERATED / "flm2")


def test_only_the_scalar_models_are_adapted(legacy):
    arm2 = import_generated(GENERATED / "arm2")
    assert is_scalar_input(legacy) and not is_scalar_input(arm2)
    assert adapt_module(arm2) is arm2
    assert c_is_scalar_input(GENERATED / "flm2") and not c_is_scalar_input(GENERATED / "arm2")
    sources, flags, include = c_build(GENERATED / "arm2", "arm2", ["arm2.c"], ("-O2",), [])
    assert (sources, flags, include) == (["arm2.c"], ("-O2",), [])


def test_the_adapted_module_computes_what_the_legacy_one_does(legacy):
    mod = adapt_module(legacy)
    rng = np.random.default_rng(5)
    x, X = rng.normal(size=6) * 1e-2, rng.normal(size=(6, 3)) * 1e-2
    np.testing.assert_array_equal(mod.f(x, np.array([0.4])), legacy.f(x, 0.4))
    np.testing.assert_array_equal(mod.f(X, np.array([[0.1, 0.2, 0.3]])), legacy.f(X, np.array([0.1, 0.2, 0.3])))
    np.testing.assert_array_equal(mod.f(x), legacy.f(x, 0.0))
    np.testing.assert_array_equal(mod.g(x)[:, 0], legacy.g(x))
    a, b = mod.sdc(x, 0.5)
    a0, b0 = legacy.sdc(x, 0.5)
    np.testing.assert_array_equal(a, a0)
    assert b.shape == (6, 1) and np.array_equal(b[:, 0], b0)
    assert mod.output(x).shape == (1,) and mod.output(x)[0] == legacy.output(x)
    assert mod.tip_deflection(X).shape == (1, 3)
    x_eq, u_eq = mod.equilibrium(np.array([0.7]))
    assert x_eq[0] == 0.7 and u_eq.shape == (1,)
    assert mod.PARAMS["links"][0]["length"] == legacy.PARAMS["length"] and mod.MODES_PER_LINK == (2,)
    np.testing.assert_array_equal(mod.mode_shapes(np.linspace(0, 0.9, 5), 1, link=1),
                                  legacy.mode_shapes(np.linspace(0, 0.9, 5), 1))


def test_the_tip_rows_of_c_are_the_derivative_of_tip_position(legacy):
    mod = adapt_module(legacy)
    x0 = np.array([0.6, 0.3, 0.004, -0.1, -0.002, 0.05])
    A, B, C, D = mod.linearize(x0, np.array([0.2]))
    a0, b0 = legacy.jacobian(x0, 0.2)
    np.testing.assert_array_equal(A, a0)
    np.testing.assert_array_equal(B[:, 0], b0)
    assert C.shape == (5, 6) and D.shape == (5, 1) and mod.OUTPUT_NAMES[3:] == ("tip_x", "tip_y")
    np.testing.assert_array_equal(C[:3], legacy.output_matrix(x0))
    for i in range(6):  # tip_position is a trigonometric polynomial in theta, linear in delta: central differences
        h = 1e-6
        e = np.zeros(6)
        e[i] = h
        slope = (legacy.tip_position(x0 + e) - legacy.tip_position(x0 - e)) / (2 * h)
        np.testing.assert_allclose(C[3:, i], slope, rtol=1e-8, atol=1e-10)


def test_the_c_shim_gives_the_unified_signatures(legacy):
    """The compiled flm2 (its C through scalar_input.[ch]) takes u[1] and writes y[1]: equal to the NumPy
    module to the C-vs-NumPy rounding."""
    m = load_model("flm2", backend="c")
    lib = m.module.lib
    d = ctypes.POINTER(ctypes.c_double)
    f = lib["flm2_f"]
    f.argtypes, f.restype = [d, d, d], ctypes.c_int
    x = np.array([0.3, -1.0, 0.01, 0.2, -0.002, 0.1])
    u = np.array([0.4])
    out = np.empty(6)
    assert f(x.ctypes.data_as(d), u.ctypes.data_as(d), out.ctypes.data_as(d)) == 0
    np.testing.assert_allclose(out, legacy.f(x, 0.4), rtol=1e-12, atol=1e-12)
    y = np.empty(1)
    lib["flm2_output"].argtypes = [d, d]
    lib["flm2_output"].restype = None
    lib["flm2_output"](x.ctypes.data_as(d), y.ctypes.data_as(d))
    assert y[0] == pytest.approx(legacy.output(x), rel=1e-14)
    np.testing.assert_allclose(m.g(x)[:, 0], legacy.g(x), rtol=1e-12, atol=1e-14)
