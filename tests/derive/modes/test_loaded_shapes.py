"""Link shapes that carry what is outboard: clamped-loaded, hub-exact for chains, the per-link shapes key.

References set up here: the 4 x 4 boundary-value determinants of a beam with a rigid tip body (written
from the boundary conditions, dimensional), Gauss-Legendre quadrature of the shapes in double
precision, and the finite-element frame chain of tests/chain_refs.py (joints free, no shared code).
"""

from __future__ import annotations

import functools

import mpmath
import numpy as np
import pytest
import scipy.linalg as sl
from chain_refs import fe_chain_frequencies_hz, table1_arm
from click.testing import CliRunner
from conftest import ROOT, import_generated
from derive_cache import derived_folder
from physics_refs import cantilever_tip_mass_eq

from flmgen.cli.main import main
from flmgen.derive.description.build import link_modal_data
from flmgen.derive.modes.form import shape_values
from flmgen.derive.modes.loads import TipLoad
from flmgen.derive.modes.shapes import modal_data
from flmgen.derive.spec.arm import ArmSpec, LinkSpec
from flmgen.derive.spec.names import default_name
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics

ARM2 = ROOT / "examples" / "arm2.toml"
TABLE1 = dict(length=0.9, width=0.0032, height=0.019, youngs_modulus=71e9, density=2710.0,
              second_moment=5.253e-11, hub_inertia=5.8598e-4)
ELBOWS = (0.0, np.pi / 4, np.pi / 2)
PAYLOAD = dict(payload_mass=0.1, payload_inertia=1e-4)


@functools.cache
def arm2(family: str):
    """examples/arm2.toml with 2 modes per link and *family* shapes, derived once per session."""
    name = "arm2_" + family.replace("-", "_")
    return import_generated(derived_folder(2, ARM2, family, name))


@functools.cache
def fe_reference(theta2: float) -> np.ndarray:
    """First four flexible frequencies (Hz) of the FE chain, 48 elements per link."""
    return fe_chain_frequencies_hz(table1_arm(), [0.0, theta2], 4, n_el=48, **PAYLOAD)


def model_frequencies_hz(mod, theta2: float) -> np.ndarray:
    """Flexible frequencies of the module's M(q) and K at rest with elbow angle *theta2* (joints free)."""
    q = np.zeros(mod.N_COORDS)
    q[1] = theta2
    w2 = sl.eigh(np.asarray(mod.stiffness()), mod.mass_matrix(q), eigvals_only=True)
    assert np.all(abs(w2[:2]) < 1e-8 * w2[2])
    return np.sqrt(w2[2:]) / (2 * np.pi)


def test_the_finite_element_reference_is_converged():
    """24 and 48 elements per link agree far better than the 1 % the shapes are judged by."""
    for th2 in ELBOWS:
        coarse = fe_chain_frequencies_hz(table1_arm(), [0.0, th2], 4, n_el=24, **PAYLOAD)
        assert np.max(abs(coarse / fe_reference(th2) - 1)) < 1e-5


@pytest.mark.parametrize("theta2", ELBOWS)
def test_hub_exact_chain_is_within_one_percent_of_the_finite_elements(theta2):
    """arm2, 2 modes per link, every link on its hub-beam modes with its outboard load: the first four
    flexible frequencies within 1 % of the FE chain (and not below it: both are Ritz bounds, up to the FE
    error)."""
    f = model_frequencies_hz(arm2("hub-exact"), theta2)[:4]
    fe = fe_reference(theta2)
    assert np.all(abs(f / fe - 1) < 0.01), f / fe - 1
    assert np.all(f > fe * (1 - 1e-5))


@pytest.mark.parametrize("theta2", ELBOWS)
def test_clamped_loaded_chain_improves_on_clamped_free(theta2):
    """Every one of the first four frequencies is closer to the FE chain than with clamped-free shapes;
    the first two within 0.2 % (clamped-free: about 1 %)."""
    fe = fe_reference(theta2)
    loaded = model_frequencies_hz(arm2("clamped-loaded"), theta2)[:4] / fe - 1
    free = model_frequencies_hz(arm2("clamped-free"), theta2)[:4] / fe - 1
    assert np.all(loaded > -1e-5) and np.all(loaded < free), (loaded, free)
    assert np.all(loaded[:2] < 2e-3) and np.all(free[:2] > 8e-3)


def test_models_report_the_family_of_every_link():
    arm = load_arm(ARM2, 2)
    assert arm.link_shapes("hub-exact") == ("hub-exact", "hub-exact")
    mixed = ArmSpec((arm.links[0], LinkSpec(**{**arm.links[1].as_dict(), "shapes": "clamped-loaded"})),
                    **PAYLOAD)
    assert mixed.link_shapes("clamped-free") == ("clamped-free", "clamped-loaded")
    assert arm2("clamped-loaded").MODE_FAMILY == "clamped-loaded"
    assert tuple(arm2("clamped-loaded").LINK_SHAPES) == ("clamped-loaded", "clamped-loaded")
    one = ArmSpec((LinkSpec(**TABLE1, modes=2),))
    assert [default_name(one, fam) for fam in ("clamped-free", "hub-exact", "clamped-loaded")] == [
        "flm2", "flm2_hub", "flm2_loaded"]
    own = ArmSpec((LinkSpec(**TABLE1, modes=2, shapes="clamped-loaded"),))
    assert default_name(own, "clamped-free") == "flm2_loaded" and own.link_shapes("hub-exact") == ("clamped-loaded",)


# --------------------------------------------------------------------------- exact frequency equations


def tip_body_matrix(u, length, rho_a, ei, load, hub_inertia=None):
    """The 4 x 4 boundary-value matrix of Y = A1 cosh bs + A2 sinh bs + A3 cos bs + A4 sin bs (mp).

    Root: clamped (Y = Y' = 0), or a free hub of inertia I_H (Y = 0, EI Y''(0) = -I_H w^2 Y'(0)).
    Tip body (m, S, J about the tip): EI Y''(L) = w^2 (S Y + J Y'), EI Y'''(L) = -w^2 (m Y + S Y').
    """
    L = mpmath.mpf(length)
    b = mpmath.mpf(u) / L
    w2 = ei * b**4 / rho_a
    m, S, J = (mpmath.mpf(v) for v in (load.mass, load.first_moment, load.inertia))

    def d(k, x):   # k-th derivative of (cosh, sinh, cos, sin)(b x)
        z = b * x
        hyp = (mpmath.cosh(z), mpmath.sinh(z)) if k % 2 == 0 else (mpmath.sinh(z), mpmath.cosh(z))
        trig = [(mpmath.cos(z), mpmath.sin(z)), (-mpmath.sin(z), mpmath.cos(z)),
                (-mpmath.cos(z), -mpmath.sin(z)), (mpmath.sin(z), -mpmath.cos(z))][k]
        return [b**k * v for v in (*hyp, *trig)]

    rows = [d(0, 0)]
    if hub_inertia is None:
        rows.append(d(1, 0))
    else:
        rows.append([ei * a + hub_inertia * w2 * c for a, c in zip(d(2, 0), d(1, 0))])
    y, y1, y2, y3 = (d(k, L) for k in range(4))
    rows.append([ei * a - w2 * (S * p + J * r) for a, p, r in zip(y2, y, y1)])
    rows.append([ei * a + w2 * (m * p + S * r) for a, p, r in zip(y3, y, y1)])
    return mpmath.matrix(rows)


def scaled_det(A) -> mpmath.mpf:
    """det A over the product of its row norms (0 for a singular matrix, O(1) for a well-conditioned one)."""
    norms = [mpmath.sqrt(mpmath.fsum(A[i, j] ** 2 for j in range(4))) for i in range(4)]
    return mpmath.det(A) / mpmath.fprod(norms)


LOADS = {"payload": TipLoad(0.1, 0.0, 1e-4), "rigid body": TipLoad(0.7, 0.16, 0.12), "none": TipLoad()}


@pytest.mark.parametrize("which", list(LOADS))
def test_clamped_loaded_roots_satisfy_the_tip_body_determinant(which):
    link = LinkSpec(**TABLE1, modes=4)
    load = LOADS[which]
    md = modal_data(link, "clamped-loaded", tip_load=load)
    with mpmath.workdps(40):
        for beta in md.beta:
            u = mpmath.mpf(beta) * link.length
            assert abs(scaled_det(tip_body_matrix(u, link.length, link.rho_a, link.ei, load))) < 1e-12
            assert abs(scaled_det(tip_body_matrix(u * 1.001, link.length, link.rho_a, link.ei, load))) > 1e-9
            if load.first_moment == 0:   # the classical cantilever with tip mass and tip inertia
                mu, jay = load.mass / (link.rho_a * link.length), load.inertia / (link.rho_a * link.length**3)
                assert abs(cantilever_tip_mass_eq(u, mu, jay)) < 1e-12


@pytest.mark.parametrize("which", list(LOADS))
def test_clamped_loaded_shapes_are_mass_orthogonal_with_the_tip_body(which):
    """rho A int phi_i phi_j + [phi, phi']_L [[m, S], [S, J]] [phi, phi']_L = 0 for i != j (Gauss-Legendre,
    double precision), and phi(0) = phi'(0) = 0."""
    link = LinkSpec(**TABLE1, modes=4)
    load = LOADS[which]
    md = modal_data(link, "clamped-loaded", tip_load=load)
    x, w = np.polynomial.legendre.leggauss(120)
    s, w = (x + 1) * link.length / 2, w * link.length / 2
    phi = np.array([shape_values(sh, link.length, s) for sh in md.shapes])
    tip = np.array([[shape_values(sh, link.length, np.array([link.length]), k)[0] for k in (0, 1)]
                    for sh in md.shapes])
    body = np.array([[load.mass, load.first_moment], [load.first_moment, load.inertia]], dtype=float)
    G = link.rho_a * (phi * w) @ phi.T + tip @ body @ tip.T
    off = G - np.diag(np.diag(G))
    assert np.max(abs(off)) < 1e-10 * np.min(np.diag(G))
    for sh in md.shapes:
        assert abs(shape_values(sh, link.length, np.array([0.0]))[0]) < 1e-12
        assert abs(shape_values(sh, link.length, np.array([0.0]), 1)[0]) < 1e-10 * sh.beta
    if load.mass == 0:
        cf = modal_data(link, "clamped-free")
        assert np.allclose(md.beta, cf.beta, rtol=1e-14)


def test_a_single_link_clamped_loaded_carries_the_payload():
    arm = ArmSpec((LinkSpec(**TABLE1, modes=3),), **PAYLOAD)
    (md,) = link_modal_data(arm, "clamped-loaded")
    ref = modal_data(arm.links[0], "clamped-loaded", tip_load=LOADS["payload"])
    assert md.beta == ref.beta and md.family == "clamped-loaded"


def test_the_first_link_of_a_hub_exact_chain_carries_the_rest_of_the_arm():
    """Link 1's hub-exact roots satisfy the hub-beam determinant with the outboard arm on its tip: through
    the free elbow it is the effective mass m_h + m - S^2 / J (link 2, its hub and the payload about the
    elbow), no moment."""
    arm = load_arm(ARM2, 3)
    first, second = arm.links
    m2 = second.rho_a * second.length + PAYLOAD["payload_mass"]
    S2 = second.rho_a * second.length**2 / 2 + PAYLOAD["payload_mass"] * second.length
    J2 = (second.rho_a * second.length**3 / 3 + second.hub_inertia + PAYLOAD["payload_mass"] * second.length**2
          + PAYLOAD["payload_inertia"])
    load = TipLoad(second.joint_mass + m2 - S2**2 / J2, 0.0, 0.0)
    md1, md2 = link_modal_data(arm, "hub-exact")
    assert md1.family == md2.family == "hub-exact"
    with mpmath.workdps(40):
        for beta in md1.beta:
            u = mpmath.mpf(beta) * first.length
            A = tip_body_matrix(u, first.length, first.rho_a, first.ei, load, first.hub_inertia)
            assert abs(scaled_det(A)) < 1e-12
            A = tip_body_matrix(u * 1.001, first.length, first.rho_a, first.ei, load, first.hub_inertia)
            assert abs(scaled_det(A)) > 1e-9
        for beta in md2.beta:   # the last link carries the payload on its own hub
            u = mpmath.mpf(beta) * second.length
            A = tip_body_matrix(u, second.length, second.rho_a, second.ei, LOADS["payload"], second.hub_inertia)
            assert abs(scaled_det(A)) < 1e-12


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("form", ["link", "beam"])
def test_an_unknown_shapes_value_exits_2_naming_the_key(tmp_path, form):
    text = ARM2.read_text()
    if form == "link":
        text = text.replace("joint_mass = 0.5", 'joint_mass = 0.5\nshapes = "clampd-loaded"')
        key = "link[2].shapes"
    else:
        text = ("[beam]\nlength = 0.9\nwidth = 0.0032\nheight = 0.019\nyoungs_modulus = 71e9\ndensity = 2710.0\n"
                '[hub]\ninertia = 5.8598e-4\n[options]\nshapes = "clampd-loaded"\n')
        key = "options.shapes"
    path = tmp_path / "bad.toml"
    path.write_text(text)
    res = CliRunner().invoke(main, ["derive", "--params", str(path), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert f"'{key}'" in res.output and "clamped-free, hub-exact, clamped-loaded" in res.output
    assert "Traceback" not in res.output and not (tmp_path / "out").exists()
