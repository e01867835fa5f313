"""Hub radius and payload offset against a finite-element model written here.

The reference (:func:`fe_hub_beam`) is a Hermite-cubic model (the element matrices of
tests/physics_refs.py) of a rigid hub of inertia J_h turning about its axis, the beam clamped to it at
r0 from the axis (Y(0) = r0 theta, Y'(0) = theta, Y the absolute transverse displacement of the beam
point at distance r0 + s from the axis) and a rigid payload whose centre of mass sits at [a, b] in the
tip frame: linearised at rest its centre of mass moves by Y(L) + a psi across and -b psi along the beam
(psi = Y'(L) the tip rotation), so it adds m_p [[1, a], [a, a^2 + b^2]] + J_p on (Y(L), Y'(L)). Spinning at
Omega (the classical rotating beam with hub offset, in the frame turning with the spin), the centrifugal
tension is T(s) = rho A Omega^2 int_s^L (r0 + xi) dxi + m_p Omega^2 (r0 + L) and the centrifugal potential
Omega^2 [1/2 int T/Omega^2 v'^2 - 1/2 int rho A v^2 - 1/2 m_p v(L)^2] with v = Y - (r0 + s) theta.

The derived N-mode models (clamped-free shapes) are held to the Rayleigh-Ritz projection of that model onto
the rigid rotation and N cantilever eigenvectors (the same trial space up to the FE discretisation of the
shapes: rtol 1e-4), and their first frequencies to the converged FE model (the modal truncation: rtol 2e-3).
The linearisation about a steady spin is read from the second-order form, K_lin = -M A[1::2, 0::2], as in
test_physics_models.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
from click.testing import CliRunner
from conftest import import_generated
from derive_cache import derived_text
from physics_refs import EI, RHO_A, TABLE1, determinant_roots, fe_matrices
from step_harness import first_step

from flmgen.cli.main import main

pytestmark = pytest.mark.numerics

N = 4
R0 = 0.12                 # m, Table 1's link is 0.9 m
PAYLOAD = dict(tip_mass=0.1, tip_inertia=1e-4)
OFFSET = (0.04, 0.03)     # m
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
MODELS = {
    "r0_fs": f"radius = {R0!r}\n[options]\nforeshortening = true\n",
    "r0_hang": f"radius = {R0!r}\n[payload]\nmass = 0.1\n[gravity]\ng = 9.81\n[options]\nforeshortening = true\n",
    "r0_off": f"radius = {R0!r}\n[payload]\nmass = 0.1\ninertia = 1e-4\noffset = [{OFFSET[0]!r}, {OFFSET[1]!r}]\n",
}


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """model(name) -> the generated NumPy module of MODELS[name], derived once per module."""
    cache = {}

    def get(name, folder=False):
        if name not in cache:
            where = derived_text(BASE + MODELS[name], name, N)
            cache[name] = (import_generated(where), where)
        return cache[name][1] if folder else cache[name][0]
    return get


# ------------------------------------------------------------------ the reference


def fe_hub_beam(n_el=48, r0=R0, tip_mass=0.0, tip_inertia=0.0, offset=(0.0, 0.0), spin=0.0, gravity=0.0,
                length=TABLE1["length"], rho_a=RHO_A, ei=EI, hub_inertia=TABLE1["hub_inertia"]):
    """(M, K) of the module docstring's FE model, dofs z = (theta, Y_1, Y_1', ..., Y_n, Y_n').

    *gravity* g along the link hanging at rest (theta from the downward vertical, the beam inextensible):
    the height of a beam point is r0 cos theta + int_0^s cos Y', so the potential's quadratic part is
    g/2 [(rho A L + m_p) r0 theta^2 + int (rho A (L - s) + m_p) Y'^2 ds]."""
    L = length
    M, K, _ = fe_matrices(n_el, L, rho_a, ei)
    size = M.shape[0]
    B = np.zeros((size, size - 1))      # beam dofs from z: Y_0 = r0 theta, Y_0' = theta
    B[0, 0], B[1, 0] = r0, 1.0
    B[2:, 1:] = np.eye(size - 2)
    a, b = offset
    Mp = np.zeros((size, size))
    Mp[-2:, -2:] = tip_mass * np.array([[1.0, a], [a, a * a + b * b]])
    Mp[-1, -1] += tip_inertia
    Mz = B.T @ (M + Mp) @ B
    Mz[0, 0] += hub_inertia
    Kz = B.T @ K @ B
    if spin:
        nodes = np.linspace(0.0, L, n_el + 1)
        C = B.copy()                    # v = Y - (r0 + s) theta, v' = Y' - theta
        C[0::2, 0] -= r0 + nodes
        C[1::2, 0] -= 1.0

        def tension(s):
            return rho_a * (r0 * (L - s) + (L * L - s * s) / 2) + tip_mass * (r0 + L)

        _, _, G = fe_matrices(n_el, L, rho_a, ei, tension)
        soft = M.copy()
        soft[-2, -2] += tip_mass
        Kz = Kz + spin**2 * (C.T @ (G - soft) @ C)
    if gravity:
        _, _, Gg = fe_matrices(n_el, L, rho_a, ei, lambda s: gravity * (rho_a * (L - s) + tip_mass))
        Kz = Kz + B.T @ Gg @ B
        Kz[0, 0] += gravity * (rho_a * L + tip_mass) * r0
    return Mz, Kz


def rigid_dropped_hz(w2):
    """Frequencies (Hz) of omega^2 values with the rigid rotation (the one nearest zero) left out."""
    w2 = np.sort(np.delete(w2, np.argmin(abs(w2))))
    return np.sqrt(w2) / (2 * np.pi)


def fe_hz(n, **kw):
    Mz, Kz = fe_hub_beam(**kw)
    return rigid_dropped_hz(sl.eigh(Kz, Mz, eigvals_only=True))[:n]


def ritz_hz(n_modes, n_el=48, rigid_mode=True, **kw):
    """The FE model projected onto the rigid rotation and the first *n_modes* eigenvectors of the bare
    cantilever (hub locked, no payload): the trial space of an N-mode clamped-free model."""
    Mz, Kz = fe_hub_beam(n_el=n_el, **kw)
    Mc, Kc = fe_hub_beam(n_el=n_el, r0=kw.get("r0", R0))
    _, V = sl.eigh(Kc[1:, 1:], Mc[1:, 1:])
    L = TABLE1["length"]
    nodes = np.linspace(0.0, L, n_el + 1)[1:]
    rigid = np.empty(Mz.shape[0])
    rigid[0] = 1.0
    rigid[1::2], rigid[2::2] = kw.get("r0", R0) + nodes, 1.0
    B = np.column_stack([rigid, np.vstack([np.zeros((1, n_modes)), V[:, :n_modes]])])
    w2 = sl.eigh(B.T @ Kz @ B, B.T @ Mz @ B, eigvals_only=True)
    return rigid_dropped_hz(w2) if rigid_mode else np.sqrt(np.sort(w2)) / (2 * np.pi)


def test_reference_converges_and_reduces_to_the_point_hub():
    """The FE reference on its own: r0 = 0 is the classical hub-beam, r0 moves the first frequency by more
    than a percent, and 48 elements agree with 96 to 1e-6 on the first three frequencies."""
    fine, coarse = fe_hz(3, n_el=96), fe_hz(3, n_el=48)
    assert np.allclose(coarse, fine, rtol=1e-6)
    # r0 = 0: the roots of the hub-beam boundary-condition determinant
    eta = TABLE1["hub_inertia"] / (RHO_A * TABLE1["length"] ** 3)
    u1 = determinant_roots(eta, n=1)[0]
    scale = math.sqrt(EI / RHO_A) / TABLE1["length"] ** 2 / (2 * math.pi)
    assert fe_hz(1, r0=0.0)[0] == pytest.approx(u1**2 * scale, rel=1e-7)
    assert fe_hz(1)[0] != pytest.approx(u1**2 * scale, rel=1e-2)


# ------------------------------------------------------------------ hub radius


def second_order(mod, x0):
    x0 = np.asarray(x0, dtype=float)
    M = np.asarray(mod.mass_matrix(x0[0::2]))
    lin = mod.linearize(x0, 0.0)
    A = np.asarray(lin[0] if isinstance(lin, tuple) else lin)
    return M, -M @ A[1::2, 0::2]


def model_hz(mod, x0):
    M, K = second_order(mod, x0)
    return rigid_dropped_hz(np.sort(sl.eigvals(K, M).real))


def test_hub_radius_at_rest(model):
    got = model_hz(model("r0_fs"), np.zeros(2 * N + 2))
    assert np.allclose(got, ritz_hz(N), rtol=1e-4)
    assert np.allclose(got[:2], fe_hz(2), rtol=2e-3)


@pytest.mark.parametrize("spin", [10.0, 25.0])
def test_hub_radius_steady_spin(model, spin):
    mod = model("r0_fs")
    x0 = np.zeros(2 * N + 2)
    x0[1] = spin
    xdot = np.asarray(mod.f(x0, 0.0))
    assert xdot[0] == pytest.approx(spin) and np.max(abs(xdot[1:])) < 1e-9   # a steady spin is an equilibrium
    got = model_hz(mod, x0)
    assert np.allclose(got, ritz_hz(N, spin=spin), rtol=1e-4)
    assert np.allclose(got[:2], fe_hz(2, spin=spin), rtol=2e-3)
    # the offset's part of the tension is seen: the model's spin coefficient (omega^2 - omega_0^2) / Omega^2
    # is the FE one with r0 and more than 5 % above the one at r0 = 0
    rest = model_hz(mod, np.zeros(2 * N + 2))

    def coefficient(f, f0):
        return ((2 * np.pi * f[0]) ** 2 - (2 * np.pi * f0[0]) ** 2) / spin**2

    assert coefficient(got, rest) == pytest.approx(coefficient(fe_hz(1, spin=spin), fe_hz(1)), rel=1e-2)
    assert coefficient(got, rest) > 1.05 * coefficient(fe_hz(1, spin=spin, r0=0.0), fe_hz(1, r0=0.0))


def test_hub_radius_hanging(model):
    """Hanging under gravity (with foreshortening: the tension stiffening), the pendulum mode included."""
    mod = model("r0_hang")
    x0 = np.zeros(2 * N + 2)
    assert np.max(abs(np.asarray(mod.f(x0, 0.0)))) < 1e-12
    M, K = second_order(mod, x0)
    got = np.sqrt(np.sort(sl.eigvals(K, M).real)) / (2 * np.pi)
    kw = dict(gravity=9.81, tip_mass=0.1)
    assert np.allclose(got, ritz_hz(N, rigid_mode=False, **kw), rtol=1e-4)
    Mz, Kz = fe_hub_beam(**kw)
    fe = np.sqrt(np.sort(sl.eigh(Kz, Mz, eigvals_only=True))[:3]) / (2 * np.pi)
    assert got[0] == pytest.approx(fe[0], rel=1e-6)     # the pendulum: a rigid-body mode, in the trial space
    assert np.allclose(got[1:3], fe[1:3], rtol=1e-2)
    # the hub radius's pendulum term g (rho A L + m_p) r0 theta^2 / 2 is seen
    Mz, Kz = fe_hub_beam(**kw)
    Kz[0, 0] -= 9.81 * (RHO_A * TABLE1["length"] + 0.1) * R0
    assert abs(np.sqrt(sl.eigh(Kz, Mz, eigvals_only=True)[0]) / (2 * np.pi) / got[0] - 1) > 1e-2


# ------------------------------------------------------------------ payload offset


def test_payload_offset_at_rest(model):
    got = model_hz(model("r0_off"), np.zeros(2 * N + 2))
    kw = dict(offset=OFFSET, **PAYLOAD)
    assert np.allclose(got, ritz_hz(N, **kw), rtol=1e-4)
    # a tip load converges slowly in cantilever shapes (their tip shear and moment vanish, the payload's
    # do not; test_physics_models.py): four modes hold the first frequency to 0.4 %, from above (Ritz bound)
    exact = fe_hz(2, **kw)
    assert got[0] == pytest.approx(exact[0], rel=1e-2)
    assert np.all(got[:2] > exact)
    # the offset matters: without it the FE frequencies differ by more than the tolerance
    assert not np.allclose(fe_hz(2, **kw), fe_hz(2, **PAYLOAD), rtol=1e-2)


# ------------------------------------------------------------------ exact kinematics at large deflection


def shapes(folder):
    """phi_k and phi_k' (callables of s) from model.json's documented stable form
    phi = a e^{beta (s - L)} + b e^{-beta s} + c cos(beta s) + d sin(beta s) + e s / L."""
    desc = json.loads((folder / "model.json").read_text())
    L = TABLE1["length"]
    out = []
    for mode in desc["link_modes"][0]:
        beta, (a, b, c, d, e) = mode["beta"], mode["coeffs"]
        out.append((lambda s, beta=beta, a=a, b=b, c=c, d=d, e=e: a * np.exp(beta * (s - L)) + b * np.exp(-beta * s)
                    + c * np.cos(beta * s) + d * np.sin(beta * s) + e * s / L,
                    lambda s, beta=beta, a=a, b=b, c=c, d=d, e=e: beta * (a * np.exp(beta * (s - L))
                    - b * np.exp(-beta * s) - c * np.sin(beta * s) + d * np.cos(beta * s)) + e / L))
    return out


def gram_mass_matrix(folder, q, fore, payload=None, points=20001):
    """rho A int J^T J ds + J_h e_theta e_theta^T (+ the payload) by Simpson's rule in double precision,
    J = dr/dq of the beam point r = Rot(theta) [r0 + s - u_f(s), v(s)] (u_f = 1/2 int_0^s v'^2 with *fore*);
    the payload's centre of mass at r(L) + Rot(theta + v'(L)) [a, b], its inertia turning with theta + v'(L)."""
    from scipy.integrate import cumulative_simpson, simpson
    L = TABLE1["length"]
    s = np.linspace(0.0, L, points)
    modes = shapes(folder)
    phi = np.array([f(s) for f, _ in modes])
    dphi = np.array([g(s) for _, g in modes])
    delta = q[1:]
    v = delta @ phi
    if fore:
        P = cumulative_simpson(dphi[:, None, :] * dphi[None, :, :], x=s, axis=2, initial=0.0)
        duf = np.einsum("jks,k->js", P, delta)            # d u_f / d delta_j
        uf = 0.5 * delta @ duf
    else:
        duf, uf = np.zeros_like(phi), np.zeros_like(s)
    x = R0 + s - uf
    J = np.zeros((2, N + 1, points))     # link frame
    J[0, 0], J[1, 0] = -v, x
    J[0, 1:], J[1, 1:] = -duf, phi
    M = simpson(RHO_A * np.einsum("ias,ibs->abs", J, J), x=s, axis=2)
    M[0, 0] += TABLE1["hub_inertia"]
    if payload is not None:
        m, jp, (a, b) = payload
        slope = dphi[:, -1]
        ang = delta @ slope
        c, sn = np.cos(ang), np.sin(ang)
        rp = np.array([x[-1] + c * a - sn * b, v[-1] + sn * a + c * b])
        drot = np.array([-sn * a - c * b, c * a - sn * b])
        Jp = np.zeros((2, N + 1))
        Jp[:, 0] = [-rp[1], rp[0]]
        Jp[:, 1:] = np.array([-duf[:, -1], phi[:, -1]]) + np.outer(drot, slope)
        e = np.concatenate([[1.0], slope])
        M += m * Jp.T @ Jp + jp * np.outer(e, e)
    return M


@pytest.mark.parametrize("name", ["r0_fs", "r0_off"])
def test_mass_matrix_is_the_exact_gram_matrix(model, name):
    """M(q) at random states with tip deflections up to half the length equals the quadrature of the exact
    kinematics (the hub radius and the payload offset in every term, not only to first order)."""
    mod, folder = model(name), model(name, folder=True)
    payload = (0.1, 1e-4, OFFSET) if name == "r0_off" else None
    rng = np.random.default_rng(3)
    tips = np.array([f(np.array([TABLE1["length"]]))[0] for f, _ in shapes(folder)])
    for _ in range(4):
        d = rng.normal(size=N)
        d *= rng.uniform(0.1, 0.5) * TABLE1["length"] / abs(tips @ d)
        q = np.concatenate([[rng.uniform(-3, 3)], d])
        got = np.asarray(mod.mass_matrix(q))
        want = gram_mass_matrix(folder, q, fore=name == "r0_fs", payload=payload)
        assert np.allclose(got, want, rtol=1e-7, atol=1e-9 * np.max(abs(want)))


def test_c_backend_agrees_with_numpy(model):
    from flmgen.model.loader import load_model

    folder = model("r0_off", folder=True)
    cmodel, nmodel = load_model(folder, backend="c"), load_model(folder)
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = rng.uniform(-1.0, 1.0, 2 * N + 2) * np.array([3.0, 5.0] + [0.05, 1.0] * N)
        u = rng.uniform(-0.5, 0.5, 1)
        want = np.asarray(nmodel.f(x, u))
        assert np.allclose(cmodel.f(x, u), want, rtol=1e-11, atol=1e-11 * np.max(abs(want)))


def test_embedded_step_and_fmu(model, tmp_path):
    """The embedded SDRE step compiles and steps towards a reference; the plant FMU integrates a torque pulse
    like the NumPy module (Co-Simulation, DOP853 reference)."""

    from scipy.integrate import solve_ivp

    from flmgen.export.fmu import export_fmu
    from flmgen.model.loader import load_model

    folder = model("r0_off", folder=True)
    _, u0 = first_step(folder, folder.name, tmp_path)
    assert u0 > 0      # a positive torque towards theta = 0.5
    fmpy = pytest.importorskip("fmpy")
    fmu = export_fmu(folder, tmp_path / "fmu")
    signal = np.array([(0.0, 0.02), (0.05, 0.02), (0.05, 0.0), (0.2, 0.0)], dtype=[("time", float), ("tau", float)])
    mod = load_model(folder)
    names = list(mod.state_names)
    res = fmpy.simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.2, output_interval=1e-3, input=signal,
                            output=names)
    ref = np.zeros(mod.n_states)
    for tau, span in ((0.02, (0.0, 0.05)), (0.0, (0.05, 0.2))):
        ref = solve_ivp(lambda t, x, tau=tau: mod.f(x, tau), span, ref, method="DOP853", rtol=1e-10,
                        atol=1e-13).y[:, -1]
    got = np.array([res[n][-1] for n in names])
    assert np.allclose(got, ref, rtol=0, atol=1e-5 * np.max(abs(ref)))


# ------------------------------------------------------------------ defaults: today's model


def test_absent_and_zero_keys_give_todays_model(tmp_path):
    """``radius = 0`` and ``offset = [0, 0]`` derive what the committed flm2 model (today's code, Table 1,
    two clamped-free modes) holds: the same expressions and constants."""
    import tomllib

    from flmgen.derive.description.build import build_description
    from flmgen.derive.spec.parse import arm_from_mapping, default_text

    data = tomllib.loads(default_text())
    data["hub"]["radius"] = 0.0
    desc = build_description(arm_from_mapping(data, "zero", 2), "clamped-free", "flm2")
    committed = json.loads((Path(__file__).parents[3] / "generated" / "flm2" / "model.json").read_text())
    assert desc["expressions"] == committed["expressions"]
    assert desc["constants"] == committed["constants"]
    assert desc["features"] == committed["features"]
    # a zero offset with a payload is the payload at the tip
    data["payload"] = {"mass": 0.1, "inertia": 1e-4}
    plain = build_description(arm_from_mapping(data, "plain", 2), "clamped-free", "p")
    data["payload"]["offset"] = [0.0, 0.0]
    zero = build_description(arm_from_mapping(data, "zero", 2), "clamped-free", "p")
    assert zero["expressions"] == plain["expressions"] and zero["constants"] == plain["constants"]


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("extra,key", [
    ("radius = -0.1\n", "hub.radius"),
    ("radius = nan\n", "hub.radius"),
    ("[payload]\nmass = 0.1\noffset = [0.1]\n", "payload.offset"),
    ("[payload]\nmass = 0.1\noffset = [0.1, 0.2, 0.3]\n", "payload.offset"),
    ("[payload]\nmass = 0.1\noffset = [0.1, nan]\n", "payload.offset"),
    ("[payload]\ninertia = 0.1\noffset = [0.1, 0.0]\n", "payload.offset"),
])
def test_bad_geometry_exits_2(tmp_path, extra, key):
    params = tmp_path / "bad.toml"
    params.write_text(BASE + extra)
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(params), "--out", str(tmp_path), "-q"])
    assert res.exit_code == 2, res.output
    assert key in res.output and "Traceback" not in res.output
    assert not any(p.is_dir() for p in tmp_path.iterdir())   # nothing written


@pytest.mark.parametrize("args,extra,what", [
    # a parametric model's shapes must be clamped-free, a hub radius or not
    (["--parametric", "--shapes", "hub-exact"], f"radius = {R0!r}\n", "--parametric needs clamped-free shapes"),
])
def test_refused_combinations_exit_2(tmp_path, args, extra, what):
    params = tmp_path / "refused.toml"
    params.write_text(BASE + extra)
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(params), "--out", str(tmp_path), "-q",
                                    *args])
    assert res.exit_code == 2, res.output
    assert what in res.output and "Traceback" not in res.output


def test_derive_prints_the_geometry_it_used(tmp_path):
    params = tmp_path / "used.toml"
    params.write_text(BASE + MODELS["r0_off"])
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(params), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert f"hub radius r0 = {R0:g} m" in res.output
    assert f"centre of mass at [{OFFSET[0]:g}, {OFFSET[1]:g}] m in the tip frame" in res.output
