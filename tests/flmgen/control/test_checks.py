"""Pointwise controllability / observability checks."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from flmgen import load_model
from flmgen.cli.main import main
from flmgen.control.checks import check_model, measurement_matrix, pbh_margin
from flmgen.errors import ParameterError


def test_pbh_margin_known_pairs():
    A = np.diag([-1.0, -2.0])
    assert pbh_margin(A, np.array([1.0, 0.0])) < 1e-15           # second mode unreachable
    assert pbh_margin(A, np.array([1.0, 1.0])) > 1e-2
    A = np.array([[0.0, 1.0], [0.0, 0.0]])                         # double integrator
    assert pbh_margin(A, np.array([0.0, 1.0])) > 1e-2
    assert pbh_margin(A.T, np.array([0.0, 1.0])) < 1e-15          # velocity alone does not see position


def test_default_model_pointwise():
    model = load_model("flm2")
    rep = check_model(model, samples=20, seed=1)
    assert rep.controllable_everywhere
    assert rep.observable_everywhere["hub"] and rep.observable_everywhere["hub-modes"]
    # The hub angle does not enter the dynamics, so a hub-frame tip sensor cannot see it.
    assert not rep.observable_everywhere["tip"]


def test_measurement_matrices():
    model = load_model("flm2")
    H = measurement_matrix(model, "output")
    x = np.array([0.2, 1.0, 0.01, 0.0, -0.002, 0.0])
    assert np.isclose(H @ x, model.output(x))
    assert measurement_matrix(model, "hub-modes").shape == (3, 6)
    with pytest.raises(ParameterError, match="unknown measurement"):
        measurement_matrix(model, "strain")


def test_check_cli():
    res = CliRunner().invoke(main, ["check", "--samples", "5", "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["controllability"]["all_controllable"] is True
    res = CliRunner().invoke(main, ["check", "--model", "no_such_model"])
    assert res.exit_code == 2 and "no_such_model" in res.output
