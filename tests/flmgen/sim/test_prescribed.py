"""Prescribed joint motion (flmgen/sim/prescribed.py) against references written here: the rigid link's
torque by hand, a finite-element rotating beam with its centrifugal geometric stiffness, the known
divergence of the unstiffened linear model, and the work of the torque against the change of energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import simpson, solve_ivp
from scipy.linalg import eigh

from flmgen.errors import ParameterError, SimulationError
from flmgen.model.loader import load_model
from flmgen.sim.motion import parse_motion
from tests.conftest import GENERATED, ROOT

SPINUP = (ROOT / "examples" / "spinup.toml").read_text()
LINEAR = SPINUP.replace("foreshortening = true", "foreshortening = false")
#: the benchmark's beam (examples/spinup.toml): L (m), rho A (kg/m), EI (N m^2)
L, RHO_A, EI = 10.0, 1.2, 14000.0
# the benchmark's section is wide in the plane of motion (77 mm by 5 mm), which derive notes
pytestmark = pytest.mark.filterwarnings("ignore:.*are width and height swapped")
RIGID = """
[beam]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
[hub]
inertia = 5.8598e-4
[payload]
mass = 0.1
inertia = 1e-4
"""


@pytest.fixture(scope="module")
def spinup_models(derived):
    """(with foreshortening, without), two modes each, derived once."""
    assert "foreshortening = true" in SPINUP
    return (load_model(derived("spinup_fs", SPINUP, 2)), load_model(derived("spinup_lin", LINEAR, 2)))


def fe_spinup(rate, ramp, times, stiffening=True, n_el=20, n_keep=8):
    """Tip deflection (m) at *times* of a clamped beam on a hub spun up by Kane, Ryan and Banerjee's profile:
    Hermite beam elements in the rotating frame, ``M v'' + (K + Omega^2 (K_G - M)) v = -Omega' f`` with the
    centrifugal tension ``rho A Omega^2 (L^2 - x^2)/2`` in the geometric stiffness K_G (without it when not
    *stiffening*), reduced to its first *n_keep* modes at rest."""
    h = L / n_el
    nd = 2 * (n_el + 1)
    M, K, G, F = np.zeros((nd, nd)), np.zeros((nd, nd)), np.zeros((nd, nd)), np.zeros(nd)
    me = RHO_A * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                     [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    ke = EI / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    gp, gw = np.polynomial.legendre.leggauss(6)
    for e in range(n_el):
        i = slice(2 * e, 2 * e + 4)
        M[i, i] += me
        K[i, i] += ke
        for xi, w in zip(gp, gw):
            s = 0.5 * (xi + 1.0)
            x = (e + s) * h
            n = np.array([1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (s**3 - s**2)])
            dn = np.array([6 * s**2 - 6 * s, h * (1 - 4 * s + 3 * s**2), 6 * s - 6 * s**2, h * (3 * s**2 - 2 * s)]) / h
            G[i, i] += 0.5 * h * w * RHO_A * (L * L - x * x) / 2 * np.outer(dn, dn)
            F[i] += 0.5 * h * w * RHO_A * x * n
    M, K, G, F = M[2:, 2:], K[2:, 2:], G[2:, 2:], F[2:]  # clamped at the hub
    V = eigh(K, M)[1][:, :n_keep]
    m, k, g, f = V.T @ M @ V, V.T @ K @ V, V.T @ G @ V, V.T @ F
    g = g if stiffening else 0.0 * g
    minv = np.linalg.inv(m)

    def rhs(t, z):
        c = 2 * math.pi / ramp
        om, al = (rate / ramp * (t - math.sin(c * t) / c), rate / ramp * (1 - math.cos(c * t))) if t < ramp else (rate, 0.0)
        return np.concatenate([z[n_keep:], minv @ (-(k + om * om * (g - m)) @ z[:n_keep] - al * f)])

    sol = solve_ivp(rhs, (0.0, times[-1]), np.zeros(2 * n_keep), method="DOP853", t_eval=times, rtol=1e-10, atol=1e-12)
    return V[-2] @ sol.y[:n_keep]


def tip(model, run):
    return np.asarray(model.tip_deflection(run.x.T), dtype=float).ravel()


# --- the rigid link ------------------------------------------------------------------------------------
def test_rigid_link_torque_is_the_total_inertia_times_the_acceleration(derived):
    from flmgen import prescribed  # the public name

    model = load_model(derived("rigid1", RIGID, 0))
    j_total = 5.8598e-4 + 2710.0 * 0.0032 * 0.019 * 0.9**3 / 3 + 0.1 * 0.9**2 + 1e-4  # hub, beam, payload
    motion = parse_motion("spinup:rate=3,ramp=2", 1)
    run = prescribed(model, motion, 3.0, 0.05)
    accel = np.array([motion(t)[2][0] for t in run.t])
    assert np.abs(accel).max() > 1.0
    np.testing.assert_allclose(run.torque[:, 0], j_total * accel, rtol=1e-12, atol=1e-12 * j_total)
    np.testing.assert_allclose(run.x[:, 0], [motion(t)[0][0] for t in run.t], rtol=0, atol=0)


# --- the spin-up benchmark ----------------------------------------------------------------------------
@pytest.mark.numerics
def test_spinup_tip_deflection_matches_a_finite_element_rotating_beam(spinup_models):
    from flmgen.sim.prescribed import prescribed

    model = spinup_models[0]
    times = np.array([2.0, 5.0, 8.0, 10.0, 12.0, 15.0])
    ref = fe_spinup(6.0, 15.0, times)
    # the reference is converged: twice the elements and half again the modes move it by 1.1e-5 of its peak
    finer = fe_spinup(6.0, 15.0, times, n_el=40, n_keep=12)
    peak = np.abs(ref).max()
    assert np.abs(finer - ref).max() < 1e-4 * peak and 0.4 < peak < 0.7
    run = prescribed(model, parse_motion("spinup:rate=6,ramp=15", 1), 15.0, 0.5)
    got = tip(model, run)[np.round(times / 0.5).astype(int)]
    # two assumed modes against the converged beam: within 1 % of the peak (measured 0.4 %)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-2 * peak)


def test_spinup_stays_bounded_with_foreshortening_and_diverges_without(spinup_models):
    from flmgen.sim.prescribed import MAX_DELTA_FRACTION, prescribed

    stiff, linear = spinup_models
    motion = parse_motion("spinup:rate=6,ramp=15", 1)
    bounded = prescribed(stiff, motion, 20.0, 0.1)
    v = tip(stiff, bounded)
    assert np.abs(v).max() < 0.07 * L  # the benchmark's peak, about 0.057 L
    assert np.abs(v[bounded.t > 16.0]).max() < 0.01 * np.abs(v).max()  # at the steady rate it settles
    # the same beam without stiffening: Omega = 6 rad/s is above its first clamped frequency 3.80 rad/s,
    # where the centrifugal softening leaves it no bending stiffness; the FE beam says the same
    with pytest.raises(SimulationError, match="diverged") as info:
        prescribed(linear, motion, 20.0, 0.1)
    part = info.value.partial
    assert part is not None and part.t[-1] < 12.0
    assert np.abs(tip(linear, part)).max() > 10 * np.abs(v).max()
    assert f"above {MAX_DELTA_FRACTION:g} of the link's length" in str(info.value)
    fe_free = fe_spinup(6.0, 15.0, np.array([5.0, 9.0]), stiffening=False)
    assert abs(fe_free[1]) > 5.0  # metres: the linear beam diverges too
    # first clamped-free bending frequency of the beam, by hand: 1.8751^2 sqrt(EI / (rho A L^4))
    assert 1.8751**2 * math.sqrt(EI / (RHO_A * L**4)) < 6.0


# --- energy ---------------------------------------------------------------------------------------------
@pytest.mark.numerics
@pytest.mark.parametrize("which", ["spinup", "arm2"])
def test_work_of_the_torques_equals_the_change_of_energy(which, spinup_models):
    from flmgen.sim.prescribed import prescribed

    if which == "spinup":
        model, motion, t_end = spinup_models[0], parse_motion("spinup:rate=2,ramp=4", 1), 5.0
    else:  # a chain: both joints move, no damping
        model = load_model(GENERATED / "arm2")
        assert not np.any(model.module.damping())
        motion, t_end = parse_motion("step:angle=0.5/-0.4,rise=2", 2), 2.5
    run = prescribed(model, motion, t_end, 1e-3)
    rates = run.x[:, list(model.layout.joint_rate_states)]
    power = np.sum(run.torque * rates, axis=1)
    work = simpson(power, x=run.t)
    energy = np.asarray(model.energy(run.x.T), dtype=float)
    scale = simpson(np.abs(power), x=run.t)
    assert scale > 1e-3
    assert abs(work - (energy[-1] - energy[0])) < 1e-6 * scale


@pytest.mark.numerics
@pytest.mark.filterwarnings("ignore:.*are width and height swapped")
def test_with_damping_the_work_is_the_change_of_energy_plus_the_dissipation(derived):
    from flmgen.sim.prescribed import prescribed

    damped = SPINUP + "\n[damping]\nmodal_ratios = [0.05, 0.05]\n"
    model = load_model(derived("spinup_damped", damped, 2))
    D = np.asarray(model.module.damping(), dtype=float)
    assert np.abs(D).max() > 0
    run = prescribed(model, parse_motion("spinup:rate=2,ramp=4", 1), 5.0, 1e-3)
    rates = run.x[:, 1::2]  # q' in the order of q
    power = run.torque[:, 0] * run.x[:, 1]
    dissipated = np.einsum("ki,ij,kj->k", rates, D, rates)
    energy = np.asarray(model.energy(run.x.T), dtype=float)
    scale = simpson(np.abs(power), x=run.t)
    assert simpson(dissipated, x=run.t) > 1e-3 * scale  # the damping matters
    assert abs(simpson(power - dissipated, x=run.t) - (energy[-1] - energy[0])) < 1e-6 * scale


# --- arguments ------------------------------------------------------------------------------------------
def test_bad_arguments_are_parameter_errors():
    from flmgen.sim.prescribed import prescribed

    model = load_model(GENERATED / "flm2")
    motion = parse_motion("step:angle=1", 1)
    for kwargs in ({"t_end": -1.0, "dt": 0.1}, {"t_end": 1.0, "dt": 0.0}, {"t_end": 1.0, "dt": 2.0},
                   {"t_end": math.inf, "dt": 0.1}):
        with pytest.raises(ParameterError):
            prescribed(model, motion, **kwargs)
    with pytest.raises(ParameterError, match="method"):
        prescribed(model, motion, 1.0, 0.1, method="Euler")
    with pytest.raises(ParameterError, match="1 value"):
        prescribed(model, lambda t: (np.zeros(2), np.zeros(2), np.zeros(2)), 1.0, 0.1)


# --- backends and stops ---------------------------------------------------------------------------------
def test_both_backends_give_the_same_run():
    from flmgen.sim.prescribed import prescribed

    motion = parse_motion("step:angle=1.2,rise=0.3", 1)
    runs = [prescribed(load_model("flm2", backend=b), motion, 0.6, 0.01) for b in ("numpy", "c")]
    scale = np.abs(runs[0].x).max(axis=0) + 1e-300
    assert np.abs(runs[0].x[:, 2]).max() > 1e-4  # the step excites the modes
    np.testing.assert_allclose(runs[1].x / scale, runs[0].x / scale, rtol=0, atol=1e-8)
    np.testing.assert_allclose(runs[1].torque, runs[0].torque, rtol=0, atol=1e-8 * np.abs(runs[0].torque).max())


class _Leaving:
    """flm2 whose f reports M(q) not positive definite once theta_dot exceeds 1 rad/s (a stand-in for a
    state outside the validity region)."""

    def __init__(self, model):
        self._model = model

    def __getattr__(self, name):
        return getattr(self._model, name)

    def f(self, x, u=None):
        from flmgen.errors import ModelValidityError

        if abs(x[1]) > 1.0:
            raise ModelValidityError("the mass matrix M(q) is not positive definite (stand-in)", state=x)
        return self._model.f(x, u)


def test_leaving_the_validity_region_stops_with_the_time_and_the_rows():
    from flmgen.errors import ModelValidityError
    from flmgen.sim.prescribed import prescribed

    motion = parse_motion("spinup:rate=2,ramp=1", 1)  # theta_dot = 1 rad/s at t = 0.5 s
    with pytest.raises(ModelValidityError, match=r"validity region at t = 0\.[45]\d* s") as info:
        prescribed(_Leaving(load_model(GENERATED / "flm2")), motion, 1.0, 0.01)
    part = info.value.partial
    assert part is not None and 0.4 < part.t[-1] <= 0.5 and np.all(np.abs(part.x[:, 1]) <= 1.0)
    assert info.value.t == pytest.approx(0.5, abs=0.02)


def test_a_model_with_other_coordinates_is_refused():
    import dataclasses

    from flmgen.errors import ModelError
    from flmgen.sim.prescribed import prescribed

    model = load_model(GENERATED / "flm2")
    other = _Leaving(model)  # the same model, its delta2 not declared as a mode
    other.layout = dataclasses.replace(model.layout, link_mode_states=((2,),))
    with pytest.raises(ModelError, match="joint angles and the modal displacements"):
        prescribed(other, parse_motion("step:angle=1", 1), 0.1, 0.01)
