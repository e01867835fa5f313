"""python-control interop (flmgen/export/python_control.py): poles and the LQR gain at the origin against flmgen's own
SDRE at the origin, where Q(x) is constant and the SDRE gain is the LQR gain of the linearisation."""

from __future__ import annotations

import numpy as np
import pytest

from flmgen.errors import ParameterError
from flmgen.model.loader import load_model

control = pytest.importorskip("control")


@pytest.fixture(scope="module", params=["flm2", "flm2_hub"])
def model(request):
    return load_model(request.param)


def test_named_statespace_with_the_model_outputs(model):
    from flmgen.export.python_control import statespace

    sys = statespace(model, outputs=("theta", "y", "tip_deflection", "delta1"))
    assert sys.state_labels == list(model.state_names) and sys.input_labels == ["tau"]
    assert sys.output_labels == ["theta", "y", "tip_deflection", "delta1"]
    assert statespace(model).output_labels == ["theta", "y", "tip_deflection", "tip_x", "tip_y"]
    x = np.random.default_rng(2).normal(size=model.n_states) * 1e-3
    y = sys.C @ x
    assert y[0] == x[0] and y[3] == x[2]
    assert y[1] == pytest.approx(model.output(x)[0], rel=1e-12)
    assert y[2] == pytest.approx(model.tip_deflection(x)[0], rel=1e-12)
    assert sys.B.shape == (model.n_states, 1) and np.all(sys.D == 0)
    # the flexible poles are the model's natural frequencies (undamped: on the imaginary axis)
    poles = np.asarray(control.poles(sys))
    flex = np.sort(np.abs(poles[poles.imag > 1e-6])) / (2 * np.pi)
    np.testing.assert_allclose(flex, model.natural_frequencies_hz, rtol=1e-9)


def test_lqr_gain_equals_the_sdre_gain_at_the_origin(model):
    from flmgen.control.design import paper_weights
    from flmgen.control.sdre import SDRERegulator
    from flmgen.export.python_control import statespace

    sys = statespace(model)
    w = paper_weights(model.layout)
    Q, R = np.diag(w.base), np.array([[w.r]])  # Q(z = 0) of Section 6.1
    K, _, closed = control.lqr(sys, Q, R)
    k_sdre = SDRERegulator(model, w, solver="scipy").gain(np.zeros(model.n_states), np.zeros(model.n_states))
    np.testing.assert_allclose(np.asarray(K), k_sdre, rtol=1e-8)
    cl = np.linalg.eigvals(sys.A - sys.B @ np.asarray(K))
    np.testing.assert_allclose(np.sort_complex(cl), np.sort_complex(np.asarray(closed)), rtol=1e-8)
    assert np.all(cl.real < 0)


def test_bad_outputs_and_points_are_parameter_errors(model):
    from flmgen.export.python_control import statespace

    with pytest.raises(ParameterError, match="unknown output"):
        statespace(model, outputs=("speed",))
    with pytest.raises(ParameterError, match="x0"):
        statespace(model, x0=np.full(model.n_states, np.nan))


def test_a_chain_has_its_own_inputs_outputs_and_lqr_gain():
    """arm2 (two links): inputs tau1, tau2; outputs the module's OUTPUT_NAMES, checked against its own
    output functions (y_i, tip deflections) and a central difference of tip_position; control.lqr at the
    origin equals flmgen's two-input SDRE gain there (Q(0), R = 2 I)."""
    from flmgen.control.design import paper_weights
    from flmgen.control.sdre import SDRERegulator
    from flmgen.export.python_control import statespace

    arm = load_model("arm2")
    sys = statespace(arm)
    assert sys.input_labels == ["tau1", "tau2"] and sys.output_labels == list(arm.output_names)
    assert sys.B.shape == (arm.n_states, 2) and np.all(sys.D == 0)
    np.testing.assert_allclose(sys.B, arm.g(np.zeros(arm.n_states)), rtol=1e-12, atol=1e-14)
    x = np.random.default_rng(4).normal(size=arm.n_states) * 1e-4
    y = dict(zip(sys.output_labels, sys.C @ x))
    np.testing.assert_allclose([y["y1"], y["y2"]], arm.output(x), rtol=1e-9)
    np.testing.assert_allclose([y["tip_deflection1"], y["tip_deflection2"]], arm.tip_deflection(x), rtol=1e-9)
    h = 1e-6
    e = x / np.linalg.norm(x)
    slope = (arm.module.tip_position(h * e) - arm.module.tip_position(-h * e)) / (2 * h)
    np.testing.assert_allclose([sys.C[sys.output_labels.index("tip_x")] @ e, sys.C[sys.output_labels.index("tip_y")] @ e],
                               slope, rtol=1e-6, atol=1e-9)
    w = paper_weights(arm.layout)
    K, _, _ = control.lqr(sys, np.diag(w.base), 2.0 * np.eye(2))
    k_sdre = SDRERegulator(arm, w, solver="scipy").gain(np.zeros(arm.n_states), np.zeros(arm.n_states))
    np.testing.assert_allclose(np.asarray(K), k_sdre, rtol=1e-7, atol=1e-9 * np.abs(k_sdre).max())
    with pytest.raises(ParameterError, match="u0"):
        statespace(arm, u0=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="unknown output"):
        statespace(arm, outputs=("output",))
