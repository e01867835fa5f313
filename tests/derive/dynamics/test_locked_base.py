"""Joint 1 locked: the arm clamped at its base.

References set up here: the cantilever frequency equation 1 + cos(u) cosh(u) = 0 and the 4 x 4
boundary-value determinant of the cantilever carrying a rigid tip body (mass m, inertia J about the tip:
Y(0) = Y'(0) = 0, EI Y''(L) = w^2 J Y'(L), EI Y'''(L) = -w^2 m Y(L)), both solved here by bracketing on a
grid and Brent's method; the plane frame finite-element model of
tests/geometry_fe.py with joint 1 held, for the chain; the energy of the free
vibration along a trajectory.

One link with joint 1 locked has no input: ``flmgen derive`` writes its NumPy module (no C model, no
embedded step), ``flmgen modes`` gives its cantilever frequencies, ``model.f(x)`` its free vibration, and
the commands that need an input exit 2 naming the lock.
"""

from __future__ import annotations

import functools
import hashlib
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl
from arms import TABLE1_LINK
from click.testing import CliRunner
from conftest import import_generated
from derive_cache import derived_text
from geometry_fe import TABLE1_FE, fe_arm
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from flmgen.cli.main import main
from flmgen.model.loader import load_model

pytestmark = pytest.mark.numerics

L, RHO_A, EI = 0.9, 2710.0 * 0.0032 * 0.019, 71e9 * 5.253e-11
TIP = (0.1, 1e-4)     # kg, kg m^2 about the tip
LOCK = "locked = true\nangle = 0.0\n"
ONE = TABLE1_LINK + LOCK
ONE_TIP = ONE + f"[payload]\nmass = {TIP[0]!r}\ninertia = {TIP[1]!r}\n"
TWO = TABLE1_LINK + LOCK + "\n" + TABLE1_LINK + "joint_mass = 0.3\n" + f"[payload]\nmass = {TIP[0]!r}\ninertia = {TIP[1]!r}\n"


def roots(func, n, step=0.01):
    """The first *n* positive roots of *func* (sign changes on a grid of *step*, then Brent)."""
    out, u = [], step
    while len(out) < n:
        if func(u) * func(u + step) < 0:
            out.append(brentq(func, u, u + step, xtol=1e-14, rtol=1e-15))
        u += step
    return np.array(out)


def hz(u):
    return np.asarray(u) ** 2 * math.sqrt(EI / RHO_A) / L**2 / (2 * math.pi)


def cantilever_hz(n):
    """1 + cos u cosh u = 0 (divided by cosh u to keep it O(1))."""
    return hz(roots(lambda u: 1 / math.cosh(u) + math.cos(u), n))


def loaded_cantilever_hz(n, m=TIP[0], j=TIP[1]):
    """det of the 4 x 4 system in (A1..A4) of Y = A1 cosh z + A2 sinh z + A3 cos z + A4 sin z, z = beta s,
    divided by cosh^2 u."""
    def det(u):
        b = u / L
        w2 = EI * b**4 / RHO_A
        C, S, c, s = math.cosh(u), math.sinh(u), math.cos(u), math.sin(u)
        y = np.array([C, S, c, s])
        y1 = b * np.array([S, C, -s, c])
        y2 = b**2 * np.array([C, S, -c, -s])
        y3 = b**3 * np.array([S, C, s, -c])
        A = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, b, 0.0, b], EI * y2 - w2 * j * y1, EI * y3 + w2 * m * y])
        A[2:] /= EI * b**3
        return np.linalg.det(A) / C**2
    return hz(roots(det, n))


@functools.cache
def model(text: str, family: str, modes: int):
    """(module, folder) of the arm *text*, derived once per session."""
    name = f"lb{hashlib.sha256(text.encode()).hexdigest()[:8]}_{family.replace('-', '_')}_{modes}"
    folder = derived_text(text, name, modes, family=family)
    return import_generated(folder), folder


def rest_hz(mod, rigid=0):
    """Frequencies (Hz) of M(0) and K, the *rigid* lowest (free joints) left out."""
    w2 = np.sort(sl.eigh(np.asarray(mod.stiffness()), mod.mass_matrix(np.zeros(mod.N_COORDS)), eigvals_only=True))
    assert np.all(abs(w2[:rigid]) < 1e-8 * w2[rigid])
    return np.sqrt(w2[rigid:]) / (2 * np.pi)


def test_the_references():
    """The classical numbers: beta_1 L = 1.8751 of the cantilever; the tip body lowers it; without it the
    determinant is the cantilever's."""
    assert roots(lambda u: 1 / math.cosh(u) + math.cos(u), 1)[0] == pytest.approx(1.87510407, rel=1e-8)
    assert np.allclose(loaded_cantilever_hz(3, 0.0, 0.0), cantilever_hz(3), rtol=1e-10)
    assert np.all(loaded_cantilever_hz(3) < cantilever_hz(3) * 0.99)


@pytest.mark.parametrize("family", ["clamped-free", "hub-exact"])
def test_one_locked_link_is_the_cantilever(family):
    """No coordinate for the joint and no input; the clamped-free shapes are the cantilever's modes, so the
    three frequencies are the roots of 1 + cos u cosh u = 0 (hub-exact on a locked link is clamped-loaded,
    the same with nothing at the tip)."""
    mod, folder = model(ONE, family, 3)
    assert mod.N_INPUTS == 0 and mod.INPUT_NAMES == () and mod.STATE_NAMES[0] == "delta1"
    assert not (folder / f"{folder.name}.c").exists() and not (folder / f"{folder.name}_sdre.c").exists()
    want = cantilever_hz(3)
    assert np.allclose(rest_hz(mod), want, rtol=1e-9)
    assert np.allclose(mod.NATURAL_FREQUENCIES_HZ, want, rtol=1e-9)
    assert np.allclose(mod.EXACT_FREQUENCIES_HZ, want, rtol=1e-9)


def test_one_locked_link_with_a_tip_body():
    """With a tip mass and inertia: clamped-loaded shapes meet the loaded-cantilever determinant; clamped-free
    shapes are a Ritz basis above it."""
    mod, _ = model(ONE_TIP, "clamped-loaded", 3)
    want = loaded_cantilever_hz(3)
    assert np.allclose(rest_hz(mod), want, rtol=1e-9), rest_hz(mod) / want - 1
    assert np.allclose(mod.EXACT_FREQUENCIES_HZ, want, rtol=1e-9)
    ritz = rest_hz(model(ONE_TIP, "clamped-free", 3)[0])
    assert np.all(ritz > want * (1 - 1e-9)) and not np.allclose(ritz, want, rtol=1e-3)


def test_free_vibration_keeps_its_energy():
    """model.f(x) with no input: released from a deflection, the energy stays constant (no damping)."""
    mod, folder = model(ONE, "clamped-free", 3)
    m = load_model(folder)
    x0 = np.zeros(mod.N_STATES)
    x0[0], x0[2] = 0.01, -0.002
    sol = solve_ivp(lambda t, x: m.f(x), (0.0, 0.6), x0, method="DOP853", rtol=1e-10, atol=1e-13, dense_output=True)
    xs = sol.sol(np.linspace(0.0, 0.6, 61)).T
    e = np.array([float(m.energy(x)) for x in xs])
    assert sol.success and e[0] > 0 and np.max(abs(e / e[0] - 1)) < 1e-8
    assert np.min(xs[:, 0]) < -0.005     # it swings through: a vibration, not a drift


def test_flmgen_modes_prints_the_cantilever_frequencies(tmp_path):
    _, folder = model(ONE, "clamped-free", 3)
    res = CliRunner().invoke(main, ["modes", "--model", str(folder), "--out", str(tmp_path / "modes.png")])
    assert res.exit_code == 0, res.output
    rows = [line.split() for line in res.output.splitlines() if line.startswith(folder.name)]
    printed = np.array([[float(v) for v in row[3:]] for row in rows])   # linearised, NATURAL, exact (Hz)
    assert printed.shape == (3, 3) and np.allclose(printed, cantilever_hz(3)[:, None], rtol=1e-6), res.output


@pytest.mark.parametrize("args", [
    ["simulate", "--duration", "0.1"],
    ["simulate", "--duration", "0.1", "--backend", "c"],
    ["simulate", "--duration", "0.1", "--motion", "step:angle=0.1"],
    ["check"],
    ["export-fmu"],
])
def test_what_needs_an_input_exits_2_naming_the_lock(tmp_path, args):
    _, folder = model(ONE, "clamped-free", 3)
    extra = ["--out", str(tmp_path / "out")] if args[0] in ("simulate", "export-fmu") else []
    res = CliRunner().invoke(main, [args[0], "--model", str(folder), *args[1:], *extra])
    assert res.exit_code == 2, res.output
    assert "link[1].locked" in res.output and "no input" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def test_a_chain_clamped_at_its_base():
    """Two links, joint 1 locked, joint 2 free (a cantilever inner link carrying a free outer joint), hub-exact:
    link 1 is clamped-loaded with the outboard arm's effective mass, link 2 on its hub-beam modes; one
    input (tau2); the first two frequencies against the FE model with the root clamped, within 1e-4
    (clamped-free shapes: +0.19 % and +0.94 %).
    SDRE tracking is refused (joint 1 held, the outer angle enters the dynamics)."""
    mod, folder = model(TWO, "hub-exact", 2)
    assert mod.INPUT_NAMES == ("tau2",) and tuple(mod.LINK_SHAPES) == ("clamped-loaded", "hub-exact")
    links = [dict(TABLE1_FE, locked=True), dict(TABLE1_FE, joint_mass=0.3)]
    fe = fe_arm(links, payload=TIP)[:2]
    assert np.allclose(fe, fe_arm(links, n_el=24, payload=TIP)[:2], rtol=1e-5)
    f = rest_hz(mod, rigid=1)[:2]
    assert np.all(f > fe * (1 - 1e-6)) and np.allclose(f, fe, rtol=1e-4), f / fe - 1
    res = CliRunner().invoke(main, ["simulate", "--model", str(folder), "--duration", "0.1", "--case", "sdre",
                                    "--out", str(Path(tempfile.mkdtemp()) / "o")])
    assert res.exit_code == 2 and "link[1].locked" in res.output, res.output


def test_a_locked_base_under_gravity_sags_by_the_cantilever_formula():
    """One link locked at 0.3 rad from the downward vertical, gravity: the static tip deflection of the
    assumed-mode model (3 clamped-free modes) against the uniformly loaded cantilever, q L^4 / (8 EI) with
    q = rho A g sin(0.3) towards the hanging line (the modal series converges as k^-4: 3 modes within 1e-3)."""
    g, angle = 9.81, 0.3
    text = TABLE1_LINK + f"locked = true\nangle = {angle!r}\n[gravity]\ng = {g!r}\n"
    mod, _ = model(text, "clamped-free", 3)
    x_eq, u_eq = mod.equilibrium(np.zeros(0))
    assert u_eq.shape == (0,)
    tip = float(np.ravel(mod.tip_deflection(x_eq))[0])
    hand = -RHO_A * g * math.sin(angle) * L**4 / (8 * EI)
    assert tip == pytest.approx(hand, rel=1e-3)
    # at the equilibrium the arm is at rest: f(x_eq) = 0
    assert np.allclose(mod.f(x_eq, np.zeros(0)), 0.0, atol=1e-9 * np.max(np.abs(x_eq)))


def test_a_chain_on_a_locked_base_under_gravity_holds_its_outer_link_by_hand():
    """Two rigid links (modes 0), joint 1 locked at 0.4 rad, gravity, a payload: the holding torque of joint 2
    at theta2 is g sin(0.4 + theta2) (rho A L^2 / 2 + m_p L) by hand; NumPy and C agree."""
    g, angle, theta2 = 9.81, 0.4, 0.5
    text = (TABLE1_LINK + f"locked = true\nangle = {angle!r}\n\n" + TABLE1_LINK + "joint_mass = 0.3\n"
            + f"[payload]\nmass = {TIP[0]!r}\ninertia = {TIP[1]!r}\n[gravity]\ng = {g!r}\n")
    _, folder = model(text, "clamped-free", 0)
    hand = g * math.sin(angle + theta2) * (RHO_A * L**2 / 2 + TIP[0] * L)
    for backend in ("numpy", "c"):
        m = load_model(folder, backend)
        x_eq, u_eq = m.equilibrium(theta2)
        assert u_eq == pytest.approx([hand], rel=1e-12), backend
        assert np.allclose(m.f(x_eq, u_eq), 0.0, atol=1e-12 * hand)
