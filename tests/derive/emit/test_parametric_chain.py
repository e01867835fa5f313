"""Parametric chains (flmgen derive --parametric on an arm of several links).

The reference is an ordinary (fixed) derivation of the same chain at the same parameters, with its own
50-digit modal integrals; the parametric model is bound at those parameters by their link names
(``link1.length``, ``link2.youngs_modulus``, ``payload.mass``, ...), in NumPy and in C.
"""

from __future__ import annotations

import ctypes
import json

import numpy as np
import pytest
from bounds import solve_agreement
from chain_models import PCHAIN_AT as AT
from chain_models import PCHAIN_AT_TOML as AT_TOML
from chain_models import param_chain as chain
from click.testing import CliRunner
from conftest import import_generated

from flmgen.errors import ParameterError
from flmgen.model.cbuild import build_shared


@pytest.fixture(scope="module")
def pair(derived):
    """(parametric chain folder, its module, the fixed chain at AT's module)."""
    pfolder = derived("pchain", chain(), n_modes=2, parametric=True)
    ffolder = derived("fchain", AT_TOML, n_modes=2)
    return pfolder, import_generated(pfolder), import_generated(ffolder)


def _states(mod, rng, k: int = 5) -> np.ndarray:
    scale = np.ones(mod.N_STATES)
    for j in mod.JOINT_STATES:
        scale[j], scale[j + 1] = np.pi, 3.0
    for states in mod.LINK_MODE_STATES:
        for j in states:
            scale[j], scale[j + 1] = 0.004, 0.5
    return rng.uniform(-1.0, 1.0, (k, mod.N_STATES)) * scale


def _close(a, b, what, rtol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    err = np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:.3g}"


def test_chain_parameters_are_named_by_link(pair):
    _, pm, _ = pair
    assert list(pm.PARAM_DEFAULTS)[:8] == ["link1.length", "link1.width", "link1.height", "link1.youngs_modulus",
                                           "link1.density", "link1.second_moment", "link1.hub_inertia",
                                           "link1.kelvin_voigt"]
    assert {"link2.joint_mass", "link2.damping_ratios", "payload.mass", "payload.inertia"} <= set(pm.PARAM_DEFAULTS)
    assert "link1.joint_mass" not in pm.PARAM_DEFAULTS  # joint 1 sits on the ground
    # the bound PARAMS carry the values where a fixed model has them
    arm = pm.params_at(AT)
    assert arm["links"][0]["length"] == 0.8 and arm["links"][1]["youngs_modulus"] == 60e9
    assert arm["links"][1]["modal_ratios"] == (0.03,) and arm["payload_mass"] == 0.3
    # payload_mass is an alias on every arm; the link fields without a link need one link
    assert pm.resolve_params({"payload_mass": 0.3})["payload.mass"] == 0.3


@pytest.mark.numerics
def test_numpy_chain_matches_a_chain_derived_at_the_same_parameters(pair):
    _, pm, ref = pair
    rng = np.random.default_rng(20)
    for x in _states(pm, rng):
        u = rng.uniform(-2.0, 2.0, pm.N_INPUTS)
        tol = solve_agreement(ref.mass_matrix(x[::2]))
        _close(pm.mass_matrix(x[::2], AT), ref.mass_matrix(x[::2]), "M", 1e-12)
        _close(pm.f(x, u, AT), ref.f(x, u), "f", tol)
        for alpha in (1.0, 0.3):
            for a, b in zip(pm.sdc(x, alpha, AT), ref.sdc(x, alpha)):
                _close(a, b, "sdc", tol)
        _close(pm.energy(x, AT), ref.energy(x), "energy", 1e-12)
        _close(pm.tip_position(x, AT), ref.tip_position(x), "tip position", 1e-12)
        _close(pm.deflection(x, np.linspace(0.0, 0.4, 5), link=2, params=AT),
               ref.deflection(x, np.linspace(0.0, 0.4, 5), link=2), "deflection of link 2", 1e-11)
    _close(pm.damping(AT), ref.damping(), "D", 1e-12)
    _close(pm.stiffness(AT), ref.stiffness(), "K", 1e-12)


_DP = ctypes.POINTER(ctypes.c_double)


@pytest.mark.numerics
def test_c_chain_matches_a_chain_derived_at_the_same_parameters(pair):
    folder, pm, ref = pair
    name = folder.name
    par = json.loads((folder / "model.json").read_text())["parametric"]
    lib = ctypes.CDLL(str(build_shared([folder / f"{name}.c"], f"{name}_ctest", flags=("-std=c99", "-O2"),
                                       symbols=(f"{name}_f", f"{name}_consts_init"))))
    p = pm.resolve_params(AT)
    values = np.array([v for q in par["params"] for v in (p[q["name"]] if q["kind"] == "ratios" else [p[q["name"]]])])
    c = np.zeros(len(par["formulas"]))
    init = getattr(lib, f"{name}_consts_init")
    init.restype = ctypes.c_int
    assert init(values.ctypes.data_as(_DP), c.ctypes.data_as(_DP)) == 0
    ns, nq = pm.N_STATES, pm.N_COORDS
    rng = np.random.default_rng(21)
    for x in _states(pm, rng, 4):
        u = rng.uniform(-2.0, 2.0, pm.N_INPUTS)
        tol = solve_agreement(ref.mass_matrix(x[::2]))
        xd, M = np.zeros(ns), np.zeros(nq * nq)
        A, B = np.zeros(ns * ns), np.zeros(ns * pm.N_INPUTS)
        args = [c.ctypes.data_as(_DP)]
        assert getattr(lib, f"{name}_f")(*args, x.ctypes.data_as(_DP), u.ctypes.data_as(_DP), xd.ctypes.data_as(_DP)) == 0
        _close(xd, ref.f(x, u), "C f", tol)
        q = np.ascontiguousarray(x[::2])
        getattr(lib, f"{name}_mass_matrix")(*args, q.ctypes.data_as(_DP), M.ctypes.data_as(_DP))
        _close(M.reshape(nq, nq), ref.mass_matrix(q), "C M", 1e-12)
        assert getattr(lib, f"{name}_sdc")(*args, x.ctypes.data_as(_DP), ctypes.c_double(0.3), A.ctypes.data_as(_DP),
                                            B.ctypes.data_as(_DP)) == 0
        ra, rb = ref.sdc(x, 0.3)
        _close(A.reshape(ns, ns), ra, "C sdc A", tol)
        _close(B.reshape(ns, pm.N_INPUTS), rb, "C sdc B", tol)


@pytest.mark.parametrize("key, why", [("link3.youngs_modulus", "this arm has 2 link(s)"),
                                      ("link2.yongs_modulus", "unknown parameter"),
                                      ("youngs_modulus", "unknown parameter")])  # no link: ambiguous on a chain
def test_unknown_chain_parameter_names_it_and_the_valid_names(pair, key, why):
    _, pm, _ = pair
    with pytest.raises(ParameterError) as err:
        pm.f(np.zeros(pm.N_STATES), np.zeros(pm.N_INPUTS), {key: 1e9})
    msg = str(err.value)
    assert repr(key) in msg and why in msg and "link2.youngs_modulus" in msg and "payload.mass" in msg


@pytest.mark.parametrize("key", ["link3.youngs_modulus", "link2.yongs_modulus"])
def test_sweep_over_an_unknown_chain_parameter_exits_2(pair, tmp_path, key):
    from flmgen.cli.main import main  # imported here: tests/flmgen would shadow flmgen.cli at collection

    folder, _, _ = pair
    spec = tmp_path / "sweep.toml"
    spec.write_text(f'[model]\npath = "{folder}"\n[scenario]\ncase = "sdre"\nduration = 0.01\n'
                    f'[sampling]\nsamples = 2\nseed = 1\n[parameters."{key}"]\ndistribution = "uniform"\n'
                    'low = 5e10\nhigh = 7e10\n')
    res = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert key in res.output and "link2.youngs_modulus" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def _spec(folder, **scenario):
    return {"model": {"path": str(folder)}, "scenario": {"case": "sdre", "duration": 0.02, **scenario},
            "sampling": {"samples": 2, "seed": 1},
            # [parameters.link2.youngs_modulus] and [parameters.payload.mass] as tomllib reads them
            "parameters": {"link2": {"youngs_modulus": {"distribution": "uniform", "low": 5e10, "high": 7e10}},
                           "payload": {"mass": {"distribution": "grid", "values": [0.1, 0.3]}}}}


def test_sweep_spec_over_chain_parameters(pair):
    from flmgen.sweep.spec import SpecError, sample_params, spec_from_mapping

    folder, _, _ = pair
    spec = spec_from_mapping(_spec(folder))
    assert [p.name for p in spec.parameters] == ["link2.youngs_modulus", "payload.mass"]
    assert spec.reference == (np.pi / 2, 0.0)  # one angle per joint
    assert sample_params(spec, 1)["payload.mass"] == 0.3
    with pytest.raises(SpecError, match=r"'scenario.reference' must be 2 angles"):
        spec_from_mapping(_spec(folder, reference=1.0))
    data = _spec(folder)
    data["parameters"]["payload_mass"] = {"distribution": "uniform", "low": 0.0, "high": 0.2}
    with pytest.raises(SpecError, match=r"'parameters.payload_mass' and 'parameters.payload.mass' are the same"):
        spec_from_mapping(data)


@pytest.mark.numerics
def test_sweep_sample_of_a_chain_runs_the_chain_at_its_parameters(pair, derived):
    """A sample's closed loop (the compiled step on the constants of the sample's parameters) is the fixed
    chain's closed loop at those parameters, step for step."""
    from flmgen.model.loader import load_model
    from flmgen.sim.parametric_loop import load
    from flmgen.sim.scenario import Scenario, run_case

    folder, _, _ = pair
    got = load(folder).run(dict(AT), case="sdre", duration=0.02, reference=(0.5, -0.3), keep_trajectory=True)
    assert got["status"] == "ok", got["message"]
    fixed = load_model(derived("fchain", AT_TOML, n_modes=2), backend="c")
    ref = run_case(fixed, "sdre", Scenario(reference=(0.5, -0.3), duration=0.02, seed=0, solver="auto"))
    t = got["trajectory"]
    rows = np.searchsorted(ref.t, t["t"])
    np.testing.assert_allclose(t["x"], ref.x[rows], rtol=1e-9, atol=1e-12)
    # the defaults give another motion (the comparison sees the parameters)
    other = load(folder).run({}, case="sdre", duration=0.02, reference=(0.5, -0.3), keep_trajectory=True)
    assert np.max(np.abs(other["trajectory"]["x"] - ref.x[rows])) > 1e-6 * np.max(np.abs(ref.x[rows]))
