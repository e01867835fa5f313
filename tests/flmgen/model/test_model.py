"""flmgen.load_model and the Model wrapper (flmgen/model/loader.py)."""

from __future__ import annotations

import dataclasses
import shutil
import types

import numpy as np
import pytest
from conftest import GENERATED

from flmgen.errors import ModelError
from flmgen.model.layout import Layout
from flmgen.model.loader import BACKENDS, Model, load_model
from flmgen.model.presets import preset_names, register_preset


def test_load_by_name_and_by_path_agree():
    by_name = load_model("flm2")
    by_path = load_model(GENERATED / "flm2")
    assert by_name.n_modes == 2 and by_name.n_states == 6
    assert by_name.state_names == ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
    x = np.array([0.3, -1.0, 0.01, 0.2, -0.002, 0.1])
    np.testing.assert_array_equal(by_name.f(x, 0.4), by_path.f(x, 0.4))
    a, b = by_name.sdc(x)
    assert b.shape == (6, 1)
    np.testing.assert_allclose(a @ x + b @ [0.4], by_name.f(x, [0.4]), rtol=1e-12, atol=1e-12)


def test_model_is_immutable():
    m = load_model("flm2")
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.n_modes = 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.layout = None


@pytest.mark.parametrize("name, backend", [("flm2", "numpy"), ("flm2", "c"), ("arm2", "numpy"), ("arm2", "c"),
                                           ("paper", "numpy")])
def test_every_model_carries_its_layout_and_one_api(name, backend):
    """One API for every model: u (NU,), g and B (NS, NU), output and tip deflection (NL,), the rows
    OUTPUT_NAMES of linearize's C; the layout read once, at load."""
    m = load_model(name, backend=backend)
    lay = m.layout
    assert isinstance(lay, Layout) and lay.n_inputs == m.n_inputs == lay.n_links
    assert lay.state_names == m.state_names and len(lay.input_names) == lay.n_inputs
    assert sorted([*lay.joint_states, *lay.joint_rate_states, *lay.mode_states, *(i + 1 for i in lay.mode_states)]) \
        == list(range(m.n_states))
    assert lay.link_lengths == tuple(float(lp["length"]) for lp in m.params["links"])
    ns, nu, nl = m.n_states, lay.n_inputs, lay.n_links
    x = np.random.default_rng(1).normal(size=ns) * 1e-2
    u = np.linspace(0.2, -0.3, nu)
    a, b = m.sdc(x)
    assert a.shape == (ns, ns) and b.shape == (ns, nu) and m.g(x).shape == (ns, nu)
    np.testing.assert_allclose(a @ x + b @ u, m.f(x, u), rtol=1e-10, atol=1e-10)
    assert m.output(x).shape == (nl,) and m.tip_deflection(x).shape == (nl,)
    X = np.column_stack([x, 2 * x, -x])
    assert m.output(X).shape == (nl, 3) and m.f(X, u).shape == (ns, 3)
    lin = m.linearize()
    assert lin.B.shape == (ns, nu) and lin.C.shape == (len(m.output_names), ns) and lin.D.shape == (len(m.output_names), nu)
    rows = dict(zip(m.output_names, lin.C))
    names = ("y", "tip_deflection") if nl == 1 else tuple(f"{k}{i + 1}" for k in ("y", "tip_deflection") for i in range(nl))
    assert set(names) | {"tip_x", "tip_y"} <= set(rows)
    e = np.eye(ns)
    np.testing.assert_allclose(np.array([rows[n] for n in names[:nl]]), m.output(e), rtol=1e-12, atol=1e-15)
    x_eq, u_eq = m.equilibrium(np.zeros(nl))
    assert x_eq.shape == (ns,) and u_eq.shape == (nu,)


def test_a_python_number_is_a_torque_where_there_is_one_input():
    m = load_model("flm2")
    x = np.array([0.3, -1.0, 0.01, 0.2, -0.002, 0.1])
    np.testing.assert_array_equal(m.f(x, 0.4), m.f(x, np.array([0.4])))
    with pytest.raises(ValueError):
        m.f(x, np.array([0.4, 0.1]))


def test_the_loader_knows_no_preset_by_name(tmp_path, monkeypatch):
    """Presets register themselves (flmgen.model.presets): the paper's is registered by its package, and
    any registered module loads by its name."""
    import ast

    import flmgen.model.loader as loader

    tree = ast.parse(open(loader.__file__).read())
    imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    texts = [c.value for c in ast.walk(tree) if isinstance(c, ast.Constant) and isinstance(c.value, str)]
    assert not any("paper" in (m or "") for m in imported) and not any("flmgen.paper" in t for t in texts)
    assert "paper" in preset_names()
    register_preset("toy_preset", "flmgen.paper.model")
    m = load_model("toy_preset")
    assert m.name == "toy_preset" and m.folder is None and m.n_modes == 2


def test_env_dir_takes_precedence(tmp_path, monkeypatch):
    shutil.copytree(GENERATED / "flm2", tmp_path / "flm2")
    monkeypatch.setenv("FLMGEN_GENERATED", str(tmp_path))
    m = load_model("flm2")
    assert m.folder == tmp_path / "flm2"


def test_unknown_name_lists_places_and_names(tmp_path, monkeypatch):
    monkeypatch.setenv("FLMGEN_GENERATED", str(tmp_path))
    with pytest.raises(ModelError) as err:
        load_model("no_such_model")
    msg = str(err.value)
    assert str(tmp_path / "no_such_model") in msg
    assert "flm2" in msg  # the repository's models are listed


def test_unknown_backend_names_the_available_ones():
    with pytest.raises(ModelError, match="numpy"):
        load_model("flm2", backend="fortran")
    assert "numpy" in BACKENDS


def test_c_backend_matches_numpy():
    mc = load_model("flm2", backend="c")
    mn = load_model("flm2")
    x = np.array([0.3, -1.0, 0.01, 0.2, -0.002, 0.1])
    np.testing.assert_allclose(mc.f(x, 0.4), mn.f(x, 0.4), rtol=1e-10, atol=1e-12)
    assert mc.backend == "c" and not mc.theta_enters_dynamics()


def test_bare_name_ignores_unrelated_cwd_folder(tmp_path, monkeypatch):
    (tmp_path / "flm2").mkdir()  # e.g. a results folder named like the model
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLMGEN_GENERATED", raising=False)
    assert load_model("flm2").folder == GENERATED / "flm2"


def test_folder_without_module_is_rejected(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelError, match="empty.py"):
        load_model(tmp_path / "empty")


def test_contract_violation_is_reported():
    with pytest.raises(ModelError, match="lacks"):
        Model.from_module(types.SimpleNamespace(N_MODES=2), "broken", None, "numpy")


def _theta_dependent_copy(module):
    """A module-like copy of *module* whose f and sdc depend on theta."""
    fake = types.SimpleNamespace(**{k: getattr(module, k) for k in dir(module) if not k.startswith("__")})

    def sdc(x, alpha=1.0):
        a, b = module.sdc(x, alpha)
        a = a.copy()
        a[1, 2] += 0.5 * np.cos(x[0])  # theta now enters A (and thus f)
        return a, b

    fake.sdc = sdc
    fake.f = lambda x, u=None: sdc(x)[0] @ x + sdc(x)[1] @ np.atleast_1d(0.0 if u is None else u)
    return fake


def test_theta_dependence_is_detected():
    flm2 = load_model("flm2").module
    assert not Model.from_module(flm2, "flm2", None, "numpy").theta_enters_dynamics()
    bad = Model.from_module(_theta_dependent_copy(flm2), "bad", None, "numpy")
    assert bad.theta_enters_dynamics()
    with pytest.raises(ModelError, match="theta"):
        bad.require_theta_free()
    from flmgen.control.sdre import SDRERegulator

    with pytest.raises(ModelError):
        SDRERegulator(bad)


def test_paper_model_loads():
    m = load_model("paper")
    assert m.n_modes == 2 and m.folder is None
    x = np.array([0.1, 0.2, 0.003, -0.1, 0.001, 0.05])
    a, b = m.sdc(x)
    np.testing.assert_allclose(a @ x + b @ [0.3], m.f(x, 0.3), rtol=1e-10, atol=1e-10)
