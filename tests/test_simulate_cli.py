"""``flmgen simulate`` (flmgen/simulate_cli.py) through click's CliRunner."""

from __future__ import annotations

import json

from click.testing import CliRunner

from flmgen.cli import main


def invoke(*args):
    return CliRunner().invoke(main, ["simulate", *args])


def test_simulate_writes_outputs_and_table(tmp_path):
    out = tmp_path / "out"
    res = invoke("--case", "sdre", "--duration", "0.05", "--out", str(out), "--no-figures", "-q")
    assert res.exit_code == 0, res.output
    assert "settle" in res.output and "sdre" in res.output
    doc = json.loads((out / "metrics.json").read_text())
    assert list(doc["cases"]) == ["sdre"] and doc["scenario"]["duration"] == 0.05
    assert (out / "sdre.csv").exists() and not list(out.glob("*.png"))


def test_unknown_model_exits_2_with_message(tmp_path):
    res = invoke("--model", "nope", "--out", str(tmp_path / "o"), "-q")
    assert res.exit_code == 2
    assert "error: no model named 'nope'" in res.output


def test_diverging_run_exits_2_and_says_what_to_change(tmp_path):
    res = invoke("--case", "kf-hub", "--duration", "0.05", "--control-rate", "1000", "--out",
                 str(tmp_path / "o"), "-q")
    assert res.exit_code == 2
    assert "diverged" in res.output and "--control-rate" in res.output
    assert not (tmp_path / "o").exists()


def test_bad_case_is_a_usage_error(tmp_path):
    res = invoke("--case", "everything", "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "Invalid value" in res.output
