"""Generated models with payload, damping, gravity and foreshortening against independent references.

The references (tests/physics_refs.py, checked on their own in
test_physics_refs.py) are the boundary-condition determinant, a finite-element
model of the hub-beam-payload system with centrifugal and gravitational axial
tension, the Southwell coefficients of a Rayleigh-Ritz computation and a
quadratic eigenvalue solver. The models are derived here from TOML files
written to a temporary folder.

The frequencies of a linearisation are taken from the second-order form: with
the state (theta, theta_dot, delta_1, delta_1_dot, ...), the Jacobian A of
``linearize(x0)`` has velocity rows -M^{-1} K_lin on the position columns, so
K_lin = -M(q0) A[1::2, 0::2] and omega^2 are the eigenvalues of (K_lin, M)
whether or not the model is damped.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from conftest import import_generated
from derive_cache import derived_text
from physics_refs import (
    CANTILEVER_ROOTS,
    TABLE1,
    determinant_roots,
    fe_eigenvalues,
    fe_frequencies_hz,
    fe_ritz_eigenvalues,
    fe_static,
    freq_scale,
    hub_exact_basis,
    payload_ratios,
    quadratic_eigenvalues,
    southwell,
)

pytestmark = pytest.mark.numerics  # run under other BLAS kernels by make test-kernels

PAYLOAD = dict(tip_mass=0.1, tip_inertia=1e-4)
N = 4
BASE = """[beam]
length = {length!r}
width = {width!r}
height = {height!r}
youngs_modulus = {youngs_modulus!r}
density = {density!r}
second_moment = {second_moment!r}
[hub]
inertia = {hub_inertia!r}
""".format(**TABLE1)
TABLES = {
    "payload": "[payload]\nmass = 0.1\ninertia = 1e-4\n",
    "kv": "[damping]\nkelvin_voigt = 1.5e-3\n",
    "modal": "[damping]\nmodal_ratios = [0.01, 0.02, 0.03, 0.05]\n",
    "gravity": "[gravity]\ng = 9.81\n",
    "fs": "[options]\nforeshortening = true\n",
}
KV = 1.5e-3
RATIOS = np.array([0.01, 0.02, 0.03, 0.05])
#: name -> (family, tables)
MODELS = {
    "pay_kv": ("hub-exact", ("payload", "kv")),
    "pay_fs": ("hub-exact", ("payload", "fs")),
    "pay_cf": ("clamped-free", ("payload",)),
    "cant_modal": ("clamped-free", ("modal",)),
    "cant_fs": ("clamped-free", ("fs",)),
    "hang_fs": ("hub-exact", ("payload", "gravity", "fs")),
    "hang": ("hub-exact", ("payload", "gravity")),
}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """model(name) -> the generated NumPy module of MODELS[name], derived once per module."""
    cache = {}

    def get(name):
        if name not in cache:
            family, tables = MODELS[name]
            cache[name] = import_generated(derived_text(BASE + "".join(TABLES[t] for t in tables), name, N,
                                                        family=family))
        return cache[name]
    return get


def jacobian(mod, x0):
    lin = mod.linearize(np.asarray(x0, dtype=float), 0.0)
    return np.asarray(lin[0] if isinstance(lin, tuple) else lin)


def second_order(mod, x0):
    """(M, K_lin) at x0 from the model's mass matrix and linearisation."""
    x0 = np.asarray(x0, dtype=float)
    M = np.asarray(mod.mass_matrix(x0[0::2]))
    return M, -M @ jacobian(mod, x0)[1::2, 0::2]


def omega2(mod, x0):
    M, K = second_order(mod, x0)
    return np.sort(sl.eigvals(K, M).real)


def flexible_hz(mod, x0, rigid=True):
    w2 = omega2(mod, x0)
    if rigid:
        w2 = np.delete(w2, np.argmin(abs(w2)))
    return np.sqrt(w2) / (2 * np.pi)


def spin_state(omega):
    x = np.zeros(2 * (N + 1))
    x[1] = omega
    return x


def coord_matrix(mat):
    """A (N, N) modal block or a (N+1, N+1) matrix, as (N+1, N+1)."""
    mat = np.asarray(mat, dtype=float)
    if mat.shape == (N, N):
        full = np.zeros((N + 1, N + 1))
        full[1:, 1:] = mat
        return full
    return mat


def exact_payload_hz(n):
    return determinant_roots(*payload_ratios(**PAYLOAD), n) ** 2 * freq_scale() / (2 * np.pi)


# ------------------------------------------------------------------ payload


def test_hub_exact_payload_model_has_the_exact_frequencies(model):
    assert np.allclose(flexible_hz(model("pay_kv"), np.zeros(2 * N + 2)), exact_payload_hz(N), rtol=1e-8)
    # foreshortening adds nothing at rest
    mod = model("pay_fs")
    assert np.allclose(flexible_hz(mod, np.zeros(2 * N + 2)), exact_payload_hz(N), rtol=1e-8)
    # undamped: the state-space eigenvalues are +-i omega
    lam = np.linalg.eigvals(jacobian(mod, np.zeros(2 * N + 2)))
    assert np.max(abs(lam.real)) < 1e-6 * np.max(abs(lam))
    up = np.sort(lam.imag[lam.imag > 1e-3])
    assert np.allclose(up / (2 * np.pi), exact_payload_hz(N), rtol=1e-8)


def test_clamped_free_payload_model_is_the_ritz_model_of_cantilever_shapes(model):
    got = flexible_hz(model("pay_cf"), np.zeros(2 * N + 2))
    ritz = np.sqrt(fe_ritz_eigenvalues(N, "clamped-free", n_el=24, **PAYLOAD)[1:]) / (2 * np.pi)
    assert np.allclose(got, ritz, rtol=1e-4)
    # Rayleigh-Ritz bounds the exact frequencies from above (slow convergence with a tip inertia)
    assert np.all(got > exact_payload_hz(N))


# ------------------------------------------------------------------ stiffening


@pytest.mark.parametrize("spin", [5.0, 10.0])
def test_steady_spin_hub_free(model, spin):
    x0 = spin_state(spin)
    for name, fs in (("pay_fs", True), ("pay_kv", False)):
        mod = model(name)
        xdot = np.asarray(mod.f(x0, 0.0))
        assert xdot[0] == pytest.approx(spin) and np.max(abs(xdot[1:])) < 1e-9  # a steady spin is an equilibrium
        got = flexible_hz(mod, x0)
        w2 = fe_ritz_eigenvalues(N, "hub-exact", n_el=24, spin=spin, foreshortening=fs, **PAYLOAD)
        ritz = np.sqrt(np.delete(w2, np.argmin(abs(w2)))) / (2 * np.pi)
        assert np.allclose(got, ritz, rtol=1e-4), name
        exact = fe_frequencies_hz(2, n_el=24, spin=spin, foreshortening=fs, **PAYLOAD)
        assert np.allclose(got[:2], exact, rtol=1e-3 if fs else 1e-2), name


def test_without_foreshortening_the_cantilever_coordinate_loses_its_stiffness(model):
    mod = model("cant_modal")
    omega1 = CANTILEVER_ROOTS[0] ** 2 * freq_scale()  # 20.652 rad/s on Table 1
    K0 = coord_matrix(mod.stiffness())
    _, K = second_order(mod, spin_state(omega1))
    assert abs(K[1, 1]) < 1e-8 * K0[1, 1]
    _, K = second_order(mod, spin_state(0.5 * omega1))
    assert K[1, 1] == pytest.approx(0.75 * K0[1, 1], rel=1e-9)


def test_hub_locked_in_plane_southwell_shift(model):
    _, kappa = southwell(n_terms=12, n_modes=2)
    mod = model("cant_fs")
    spin = 1.0
    M, K = second_order(mod, spin_state(spin))
    M0, K0 = second_order(mod, spin_state(0.0))
    K, K0 = (K + K.T) / 2, (K0 + K0.T) / 2
    w2 = np.sort(sl.eigvalsh(K[1:, 1:], M[1:, 1:]))[:2]  # hub locked: the delta block
    w0 = np.sort(sl.eigvalsh(K0[1:, 1:], M0[1:, 1:]))[:2]
    assert np.allclose((w2 - w0) / spin**2, kappa - 1, rtol=2e-3)


# ------------------------------------------------------------------ gravity


@pytest.mark.parametrize("name,fs", [("hang_fs", True), ("hang", False)])
def test_hanging_and_inverted(model, name, fs):
    mod = model(name)
    down = np.zeros(2 * N + 2)
    assert np.max(abs(np.asarray(mod.f(down, 0.0)))) < 1e-12
    got = flexible_hz(mod, down, rigid=False)
    ritz = np.sqrt(fe_ritz_eigenvalues(N, "hub-exact", n_el=24, gravity=9.81, foreshortening=fs, **PAYLOAD))
    assert np.allclose(got, ritz / (2 * np.pi), rtol=1e-4)
    exact = fe_frequencies_hz(3, n_el=24, gravity=9.81, foreshortening=fs, **PAYLOAD)
    assert np.allclose(got[:3], exact, rtol=1e-3 if fs else 1e-2)
    up = down.copy()
    up[0] = np.pi
    assert np.max(abs(np.asarray(mod.f(up, 0.0)))) < 1e-9
    lam = np.linalg.eigvals(jacobian(mod, up))
    unstable = lam[lam.real > 1e-6]
    assert len(unstable) == 1
    fe = fe_eigenvalues(n_el=24, gravity=-9.81, foreshortening=fs, **PAYLOAD)[0]
    assert unstable[0].real == pytest.approx(np.sqrt(-fe), rel=1e-3)


# ------------------------------------------------------------------ damping


def test_modal_damping_matrix_and_eigenvalues(model):
    mod = model("cant_modal")
    M = np.asarray(mod.mass_matrix(np.zeros(N + 1)))
    K = coord_matrix(mod.stiffness())
    D = coord_matrix(mod.damping())
    want = np.zeros((N + 1, N + 1))
    want[1:, 1:] = np.diag(2 * RATIOS * np.sqrt(np.diag(K)[1:] * np.diag(M)[1:]))
    assert np.allclose(D, want, rtol=1e-12, atol=0)
    lam = np.linalg.eigvals(jacobian(mod, np.zeros(2 * N + 2)))
    ref = quadratic_eigenvalues(M, D, K)
    lam, ref = lam[abs(lam) > 1e-6], ref[abs(ref) > 1e-6]  # the rigid rotation: a double zero
    key = lambda z: (round(z.imag, 3), z.real)  # noqa: E731
    assert np.allclose(sorted(lam, key=key), sorted(ref, key=key), rtol=1e-9)


def test_kelvin_voigt_is_proportional(model):
    mod = model("pay_kv")
    K = coord_matrix(mod.stiffness())
    assert np.allclose(coord_matrix(mod.damping()), KV * K, rtol=1e-12, atol=0)
    lam = np.linalg.eigvals(jacobian(mod, np.zeros(2 * N + 2)))
    up = lam[lam.imag > 1e-3]
    w = abs(up)
    assert np.allclose(-up.real / w, KV * w / 2, rtol=1e-8)
    assert np.allclose(np.sort(w) / (2 * np.pi), exact_payload_hz(N), rtol=1e-8)


@pytest.mark.parametrize("name,fs", [("hang_fs", True), ("hang", False)])
@pytest.mark.parametrize("theta_ref", [np.pi / 3, np.pi / 2])
def test_gravity_equilibrium_sag_and_holding_torque(model, name, fs, theta_ref):
    """equilibrium(theta_ref) against the finite-element statics at the same hub angle.

    The reference takes the model's hub angle x_eq[0] (theta_ref itself when
    theta_ref is the hub angle); the sag is compared with the FE solution in
    the span of the same 4 hub-exact shapes (tight) and with the full FE
    solution (the 4-mode static truncation is about 0.15 % at the tip).
    """
    mod = model(name)
    x_eq, u_eq = mod.equilibrium(theta_ref)
    x_eq = np.asarray(x_eq, dtype=float)
    assert u_eq.shape == (1,)
    assert np.max(abs(np.asarray(mod.f(x_eq, u_eq)))) < 1e-9
    assert np.max(abs(x_eq[1::2])) < 1e-12  # at rest
    theta = x_eq[0]
    tip = float(mod.tip_deflection(x_eq)[0])
    ritz = fe_static(theta, foreshortening=fs, tip_mass=0.1, basis=hub_exact_basis(N, **PAYLOAD))
    assert tip == pytest.approx(ritz[0], rel=1e-4)
    assert float(u_eq[0]) == pytest.approx(ritz[1], rel=1e-5)
    full = fe_static(theta, foreshortening=fs, tip_mass=0.1)
    assert tip == pytest.approx(full[0], rel=3e-3) and float(u_eq[0]) == pytest.approx(full[1], rel=5e-4)
