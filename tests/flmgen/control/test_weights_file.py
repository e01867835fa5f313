"""SDRE weights from TOML / command-line values (flmgen/control/weights_file.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from conftest import one_link

from flmgen.control.design import paper_weights
from flmgen.control.weights_file import load_weights, parse_vector_option, weights_from_mapping, weights_to_dict
from flmgen.errors import ParameterError

NAMES = ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")
BASE = paper_weights(one_link(2))


def test_missing_keys_keep_section_6_1():
    w = weights_from_mapping({}, NAMES, BASE)
    p = paper_weights(one_link(2))
    assert np.array_equal(w.base, p.base) and np.array_equal(w.gain, p.gain) and (w.r, w.on) == (2.0, "error")
    np.testing.assert_array_equal(w.gain, [10, 10, 100, 10, 100, 10])


def test_lists_tables_and_overrides(tmp_path):
    f = tmp_path / "w.toml"
    f.write_text('[weights]\nr = 0.25\non = "state"\nq0 = [1, 2, 3, 4, 5, 6]\nq2 = {delta2 = 7.5, theta = 0}\n')
    w = load_weights(f, NAMES, BASE)
    np.testing.assert_array_equal(w.base, [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(w.gain, [0, 10, 100, 10, 7.5, 10])
    assert (w.r, w.on) == (0.25, "state")
    w2 = weights_from_mapping({"r": 3}, NAMES, base=w)
    assert w2.r == 3.0 and np.array_equal(w2.base, w.base)
    d = weights_to_dict(w, NAMES)
    assert d["q2"]["delta2"] == 7.5 and d["on"] == "state"


def test_q_of_z_is_what_the_file_says():
    w = weights_from_mapping({"q0": [1, 1, 2, 1, 1, 1], "q2": {"delta1": 50}}, NAMES, BASE)
    x = np.array([0.5, 0, 0.01, 0, 0, 0])
    x_ref = np.array([1.57, 0, 0, 0, 0, 0])
    z = x - x_ref
    np.testing.assert_allclose(w.q_diag(x, x_ref), [1 + 10 * z[0] ** 2, 1, 2 + 50 * 0.01**2, 1, 1, 1])


@pytest.mark.parametrize("doc, key", [
    ({"q0": [1, 1, -1, 1, 1, 1]}, "q0[2] (delta1)"),
    ({"q2": [1, 1, 1, 1, 1, -0.1]}, "q2[5] (delta2_dot)"),
    ({"q2": {"delta1": "big"}}, "q2.delta1"),
    ({"q0": [1, 1, 1, 1, 1, float("inf")]}, "q0[5]"),
    ({"r": 0}, "r"),
    ({"r": True}, "r"),
    ({"q0": 3.0}, "q0"),
])
def test_invalid_values_name_the_key(doc, key):
    with pytest.raises(ParameterError, match=re.escape(key)):
        weights_from_mapping(doc, NAMES, BASE, source="f")


def test_wrong_model_size_and_extra_tables(tmp_path):
    with pytest.raises(ParameterError, match="6 states, the model 4"):
        weights_from_mapping({}, NAMES[:4], base=paper_weights(one_link(2)))
    f = tmp_path / "w.toml"
    f.write_text("[weights]\nr = 1\n[filter]\nw = 2\n")
    with pytest.raises(ParameterError, match="unknown top-level key"):
        load_weights(f, NAMES, BASE)


def test_parse_vector_option():
    assert parse_vector_option("1, 2,3", "--x") == [1.0, 2.0, 3.0]
    assert parse_vector_option("theta=5,delta1=4e2", "--x") == {"theta": 5.0, "delta1": 400.0}
    for bad in ("", "a", "theta=1,2", "theta=x"):
        with pytest.raises(ParameterError):
            parse_vector_option(bad, "--x")


def test_scenario_refuses_weights_of_another_size():
    from flmgen.model.loader import load_model
    from flmgen.sim.scenario import Scenario

    model = load_model("flm2")
    with pytest.raises(ParameterError, match="the weights have 4 states"):
        Scenario(weights=paper_weights(one_link(1))).weights_for(model)
    assert Scenario(weights=paper_weights(one_link(2), r=0.5)).weights_for(model).r == 0.5
    assert Scenario().as_dict()["weights"] is None
    assert Scenario(weights=paper_weights(one_link(2), r=0.5)).as_dict()["weights"]["r"] == 0.5
