"""hub-exact and clamped-loaded shapes with a hub radius, an offset payload and locked joints, against a
finite-element model written for the tests.

The reference is the frame finite-element model of tests/geometry_fe.py (:func:`fe_arm`).

One link on its hub-exact shapes holds the exact modes of the hub-beam problem with the hub radius and
the offset payload (span{r0 + s, phi_1..phi_N} contains them), so its N frequencies meet the converged
FE model to its discretisation error; the roots of the frequency equation (EXACT_FREQUENCIES_HZ) too.
"""

from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np
import pytest
from arms import TABLE1_BEAM, TABLE1_LINK
from conftest import import_generated
from geometry_fe import TABLE1_FE, fe_arm

from flmgen.derive.api import derive_model
from flmgen.derive.spec.parse import load_arm

pytestmark = pytest.mark.numerics

R0 = 0.12                  # m, hub radius (Table 1's link is 0.9 m)
PAYLOAD = (0.1, 1e-4)      # kg, kg m^2 about its centre of mass
OFFSET = (0.04, 0.03)      # m, [a, b] in the tip frame
LOCK = 0.7                 # rad, joint 2 held there
JOINT_MASS = 0.3           # kg, at the elbow
PAYLOAD_TOML = f"[payload]\nmass = {PAYLOAD[0]!r}\ninertia = {PAYLOAD[1]!r}\noffset = [{OFFSET[0]!r}, {OFFSET[1]!r}]\n"
ONE = TABLE1_BEAM + f"radius = {R0!r}\n" + PAYLOAD_TOML
CHAIN = (TABLE1_LINK + f"hub_radius = {R0!r}\n\n" + TABLE1_LINK
         + f"hub_radius = {R0 / 2!r}\njoint_mass = {JOINT_MASS!r}\nlocked = true\nangle = {LOCK!r}\n" + PAYLOAD_TOML)


# ------------------------------------------------------------------ the reference (tests/geometry_fe.py)


def one_link(r0=R0):
    return [dict(TABLE1_FE, r0=r0)]


def chain():
    return [dict(TABLE1_FE, r0=R0), dict(TABLE1_FE, r0=R0 / 2, joint_mass=JOINT_MASS, locked=True, angle=LOCK)]


# ------------------------------------------------------------------ the derived models


@functools.cache
def model(text: str, family: str, modes: int):
    """The generated NumPy module of the arm *text* with *modes* modes per link, derived once per session."""
    out = Path(tempfile.mkdtemp(prefix="flmgen-geometry-shapes-"))
    params = out / "arm.toml"
    params.write_text(text)
    name = f"g{abs(hash(text)) % 10**6}_{family.replace('-', '_')}_{modes}"
    return import_generated(derive_model(n_modes=modes, params=params, family=family, name=name, out_dir=out).folder)


def model_hz(mod):
    """Flexible frequencies (Hz) of the module's M(q) and K at rest, the free joints' rigid modes left out."""
    x0 = np.zeros(mod.N_STATES)
    A, _ = mod.jacobian(x0, np.zeros(mod.N_INPUTS))
    w2 = np.sort(np.linalg.eigvals(-A[1::2, 0::2]).real)
    return np.sqrt(w2[mod.N_INPUTS:]) / (2 * np.pi)


# ------------------------------------------------------------------ tests


def test_the_finite_element_reference_is_converged_and_the_geometry_matters():
    """24 and 48 elements per link agree far below the tolerances used here; without the hub radius or the
    offset the first frequency moves by more than those (so the tests below can fail)."""
    pay = dict(payload=PAYLOAD, offset=OFFSET)
    for links in (one_link(), chain()):
        fine, coarse = fe_arm(links, **pay)[:3], fe_arm(links, n_el=24, **pay)[:3]
        assert np.allclose(coarse, fine, rtol=1e-5), coarse / fine - 1
    f = fe_arm(one_link(), **pay)[0]
    assert abs(fe_arm(one_link(0.0), **pay)[0] / f - 1) > 1e-2
    assert abs(fe_arm(one_link(), payload=PAYLOAD)[0] / f - 1) > 1e-3


@pytest.mark.parametrize("modes", [2, 3])
def test_one_link_hub_exact_meets_the_finite_elements(modes):
    """One link, hub radius and offset payload, hub-exact: every frequency of the N-mode model and every root
    of the frequency equation meet the FE model to its discretisation error (far inside 0.1 %)."""
    mod = model(ONE, "hub-exact", modes)
    fe = fe_arm(one_link(), n_el=96, payload=PAYLOAD, offset=OFFSET)[:modes]
    assert np.allclose(model_hz(mod), fe, rtol=1e-6), model_hz(mod) / fe - 1
    assert np.allclose(mod.EXACT_FREQUENCIES_HZ, fe, rtol=1e-6), np.asarray(mod.EXACT_FREQUENCIES_HZ) / fe - 1
    # the shapes vanish with their slope at the beam's root (the constant term of phi = Y - (r0 + s) Y'(0))
    assert np.allclose(mod.mode_shapes(np.array([0.0]), 0)[:, 0], 0.0, atol=1e-12)
    assert np.allclose(mod.mode_shapes(np.array([0.0]), 1)[:, 0], 0.0, atol=1e-11)


def test_one_link_clamped_loaded_bounds_the_finite_elements():
    """Clamped-loaded shapes carry the offset payload at the tip but not the turning hub: a Ritz basis, above
    the FE frequencies and close on the first."""
    f = model_hz(model(ONE, "clamped-loaded", 3))
    fe = fe_arm(one_link(), payload=PAYLOAD, offset=OFFSET)[:3]
    assert np.all(f > fe * (1 - 1e-6)) and abs(f[0] / fe[0] - 1) < 1e-3 and np.all(f / fe - 1 < 0.06), f / fe - 1


def test_locked_chain_hub_exact_meets_the_finite_elements():
    """Two links with hub radii, joint 2 locked at 0.7 rad, a joint mass and an offset payload, hub-exact:
    link 1 on its hub-beam modes carrying the welded outboard arm (mass, first moment, inertia), link 2
    clamped-loaded (its root does not turn); at two modes per link above the FE model (Ritz), the first
    frequency within 1e-4 of it and the second within 0.2 % (clamped-free shapes on this arm: +15 % and
    +0.8 %)."""
    mod = model(CHAIN, "hub-exact", 2)
    assert tuple(mod.LINK_SHAPES) == ("hub-exact", "clamped-loaded")
    f = model_hz(mod)[:2]
    fe = fe_arm(chain(), payload=PAYLOAD, offset=OFFSET)[:2]
    assert np.all(f > fe * (1 - 1e-6)), f / fe - 1
    assert abs(f[0] / fe[0] - 1) < 1e-4 and abs(f[1] / fe[1] - 1) < 2e-3, f / fe - 1


def test_free_chain_with_hub_radii_hub_exact_meets_the_finite_elements():
    """Two links with hub radii 0.12 and 0.06 m, both joints free, a joint mass and the offset payload,
    hub-exact at two modes per link (each link on its hub-beam modes, link 1 carrying the outboard arm through
    the free joint 2 as an effective mass): the first four frequencies within 1e-4 of the FE model and above
    it (clamped-free shapes on this arm: +0.7 % to +19 %)."""
    text = (TABLE1_LINK + f"hub_radius = {R0!r}\n\n" + TABLE1_LINK
            + f"hub_radius = {R0 / 2!r}\njoint_mass = {JOINT_MASS!r}\n" + PAYLOAD_TOML)
    links = [dict(TABLE1_FE, r0=R0), dict(TABLE1_FE, r0=R0 / 2, joint_mass=JOINT_MASS)]
    fe = fe_arm(links, payload=PAYLOAD, offset=OFFSET)[:4]
    assert np.allclose(fe, fe_arm(links, n_el=24, payload=PAYLOAD, offset=OFFSET)[:4], rtol=1e-5)
    f = model_hz(model(text, "hub-exact", 2))[:4]
    assert np.all(f > fe * (1 - 1e-6)) and np.allclose(f, fe, rtol=1e-4), f / fe - 1


def test_the_combinations_derive_and_parametric_still_refuses(tmp_path):
    """The hub-exact and clamped-loaded families take the geometry keys; a parametric model needs clamped-free
    shapes, with the geometry or without (exit 2)."""
    from click.testing import CliRunner

    from flmgen.cli.main import main

    params = tmp_path / "arm.toml"
    params.write_text(CHAIN)
    assert load_arm(params).link_shapes("hub-exact") == ("hub-exact", "clamped-loaded")
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--params", str(params), "--out", str(tmp_path), "-q",
                                    "--parametric", "--shapes", "hub-exact"])
    assert res.exit_code == 2 and "--parametric needs clamped-free" in res.output and "Traceback" not in res.output, \
        res.output
