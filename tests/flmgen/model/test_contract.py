"""The model-module contract (flmgen/model/contract.py) holds for every backend and the paper preset."""

from __future__ import annotations

import types

import numpy as np
import pytest

from flmgen.errors import ModelError
from flmgen.model.contract import CONSTANTS, FUNCTIONS, ModelModule, check_module
from flmgen.model.loader import load_model

CASES = [("flm2", "numpy"), ("flm2_hub", "numpy"), ("flm2", "c"), ("paper", "numpy"), ("arm2", "numpy"), ("arm2", "c")]


@pytest.fixture(scope="module", params=CASES, ids=[f"{m}-{b}" for m, b in CASES])
def model(request):
    name, backend = request.param
    if backend == "c":
        from flmgen.errors import CompilerError
        from flmgen.model.cbuild import find_compiler

        try:
            find_compiler()
        except CompilerError as exc:
            pytest.skip(str(exc))
    return load_model(name, backend=backend)


def test_module_follows_the_protocol(model):
    mod = model.module
    check_module(mod, model.name)
    assert isinstance(mod, ModelModule)
    assert not hasattr(type(mod), "__getattr__") or isinstance(mod, types.ModuleType)


def test_shapes_for_one_state_and_a_batch(model):
    mod = model.module
    ns, nq, nu, nl = mod.N_STATES, mod.N_COORDS, mod.N_INPUTS, mod.N_LINKS
    rng = np.random.default_rng(3)
    x = rng.normal(size=ns) * 1e-2
    X = rng.normal(size=(ns, 4)) * 1e-2
    u = np.full(nu, 0.3)
    assert mod.f(x, u).shape == (ns,) and mod.f(X, u).shape == (ns, 4)
    assert mod.g(x).shape == (ns, nu)
    A, B = mod.sdc(x, 0.5)
    assert A.shape == (ns, ns) and B.shape == (ns, nu)
    np.testing.assert_allclose(A @ x + B @ u, mod.f(x, u), rtol=1e-10, atol=1e-12)
    assert mod.mass_matrix(x[0::2]).shape == (nq, nq)
    assert mod.stiffness().shape == (nq, nq)
    assert mod.coriolis_vector(x).shape == (nq,)
    np.testing.assert_allclose(mod.coriolis_matrix(x) @ x[1::2], mod.coriolis_vector(x), rtol=1e-10, atol=1e-14)
    for fn in (mod.output, mod.tip_deflection):
        assert np.shape(fn(x)) == (nl,) and np.shape(fn(X)) == (nl, 4)
    assert np.ndim(mod.energy(x)) == 0 and np.shape(mod.energy(X)) == (4,)
    A0, B0, C0, D0 = mod.linearize()
    assert A0.shape == (ns, ns) and np.shape(B0) == (ns, nu)
    assert np.shape(C0) == (len(mod.OUTPUT_NAMES), ns) and np.shape(D0) == (len(mod.OUTPUT_NAMES), nu)
    assert len(mod.NATURAL_FREQUENCIES_HZ) == mod.N_MODES


def test_check_module_names_what_is_missing_or_wrong():
    fake = types.SimpleNamespace(**{k: t() for k, t in CONSTANTS.items()})
    for fn in FUNCTIONS:
        setattr(fake, fn, lambda *a: None)
    fake.N_LINKS, fake.N_INPUTS, fake.N_MODES, fake.N_STATES, fake.N_COORDS = 1, 1, 2, 6, 3
    fake.MODES_PER_LINK = (2,)
    fake.STATE_NAMES = fake.STATE_UNITS = tuple("abcdef")
    check_module(fake, "fake")
    del fake.energy
    with pytest.raises(ModelError, match="lacks energy"):
        check_module(fake, "fake")
    fake.energy = 3.0
    with pytest.raises(ModelError, match="wrong type: energy"):
        check_module(fake, "fake")
    fake.energy = lambda x: 0.0
    fake.N_COORDS = 4
    with pytest.raises(ModelError, match="inconsistent"):
        check_module(fake, "fake")
