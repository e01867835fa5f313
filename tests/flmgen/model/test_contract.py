"""The model-module contract (flmgen/model/contract.py) holds for every backend and the paper preset."""

from __future__ import annotations

import types

import numpy as np
import pytest

from flmgen.errors import ModelError
from flmgen.model.contract import CONSTANTS, FUNCTIONS, ModelModule, check_module
from flmgen.model.loader import load_model

CASES = [("flm2", "numpy"), ("flm2_hub", "numpy"), ("flm2", "c"), ("paper", "numpy")]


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
    ns, nq = mod.N_STATES, mod.N_COORDS
    rng = np.random.default_rng(3)
    x = rng.normal(size=ns) * 1e-2
    X = rng.normal(size=(ns, 4)) * 1e-2
    assert mod.f(x, 0.3).shape == (ns,) and mod.f(X, 0.3).shape == (ns, 4)
    assert mod.g(x).shape == (ns,)
    A, B = mod.sdc(x, 0.5)
    assert A.shape == (ns, ns) and B.shape == (ns,)
    np.testing.assert_allclose(A @ x + B * 0.3, mod.f(x, 0.3), rtol=1e-10, atol=1e-12)
    assert mod.mass_matrix(x[0::2]).shape == (nq, nq)
    assert mod.stiffness().shape == (nq, nq)
    assert mod.coriolis_vector(x).shape == (nq,)
    np.testing.assert_allclose(mod.coriolis_matrix(x) @ x[1::2], mod.coriolis_vector(x), rtol=1e-10, atol=1e-14)
    for fn in (mod.output, mod.tip_deflection, mod.energy):
        assert np.ndim(fn(x)) == 0 and np.shape(fn(X)) == (4,)
    lin = mod.linearize()
    A0, B0 = lin[0], np.asarray(lin[1])
    assert A0.shape == (ns, ns) and B0.shape == ((ns, 1) if len(lin) == 4 else (ns,))
    if len(lin) == 4:  # generated modules: Linearization(A, B, C, D) with the rows OUTPUT_NAMES (issue 12)
        assert lin.C.shape == (len(mod.OUTPUT_NAMES), ns) and lin.D.shape == (len(mod.OUTPUT_NAMES), 1)
    assert len(mod.NATURAL_FREQUENCIES_HZ) == mod.N_MODES


def test_check_module_names_what_is_missing_or_wrong():
    fake = types.SimpleNamespace(**{k: t() for k, t in CONSTANTS.items()})
    for fn in FUNCTIONS:
        setattr(fake, fn, lambda *a: None)
    fake.N_MODES, fake.N_STATES, fake.N_COORDS = 2, 6, 3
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
