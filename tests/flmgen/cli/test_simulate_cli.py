"""``flmgen simulate`` (flmgen/cli/simulate.py) through click's CliRunner."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from flmgen.cli.main import main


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


def test_diverging_run_exits_3_keeps_its_rows_and_says_what_to_change(tmp_path):
    res = invoke("--case", "kf-hub", "--duration", "0.05", "--control-rate", "1000", "--out",
                 str(tmp_path / "o"), "-q")
    assert res.exit_code == 3
    assert "diverged" in res.output and "--control-rate" in res.output
    doc = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert doc["incomplete"] == ["kf-hub"] and doc["cases"]["kf-hub"]["incomplete"] is True
    assert "diverged" in doc["cases"]["kf-hub"]["stopped"]["reason"]


def test_bad_case_is_a_usage_error(tmp_path):
    res = invoke("--case", "everything", "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "Invalid value" in res.output


# --- output folder, progress, weights ---------------------------------------
def test_default_out_is_named_after_the_model(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke("--case", "sdre", "--duration", "0.02", "--no-figures", "-q")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "results" / "flm2" / "metrics.json").is_file()
    assert not (tmp_path / "results" / "paper-scenario").exists()
    assert "to results/flm2" in res.output
    from flmgen.cli.simulate import default_out

    assert str(default_out("generated/flm2_hub/")) == "results/flm2_hub"


def test_progress_is_one_line_per_case_when_stderr_is_not_a_terminal(tmp_path):
    res = invoke("--case", "all", "--duration", "0.02", "--out", str(tmp_path / "o"), "--no-figures")
    assert res.exit_code == 0, res.output
    err = res.stderr.splitlines()
    assert [line for line in err if line.startswith("simulating")] == [
        "simulating sdre (1/3) ...", "simulating kf-hub (2/3) ...", "simulating kf-full (3/3) ..."]
    assert sum(" done in " in line for line in err) == 3
    assert "simulating" not in res.stdout


def test_line_progress_reports_tenths_only_on_long_cases():
    from flmgen.cli.simulate import LineProgress

    lines = []
    p = LineProgress(("sdre",), echo=lines.append)
    p.start("sdre")
    for k in range(1, 10):
        p("sdre", k / 10)
    p("sdre", 1.0)
    assert lines[0] == "simulating sdre (1/1) ..." and len(lines) == 2  # fast: no 10 % lines
    lines.clear()
    p.start("sdre")
    p.t0 -= 100.0  # pretend it has been running for 100 s
    for k in range(1, 10):
        p("sdre", k / 10)
    p("sdre", 1.0)
    assert [line.split(":")[1].split("%")[0].strip() for line in lines[1:-1]] == [str(10 * k) for k in range(1, 10)]


def test_weights_file_reaches_the_controller(tmp_path):
    import numpy as np
    import scipy.linalg

    from flmgen.model.loader import load_model

    wfile = tmp_path / "w.toml"
    wfile.write_text('[weights]\nr = 0.5\non = "error"\nq2 = {delta1 = 400.0}\n'
                     'q0 = [2.0, 1.0, 1.0, 1.0, 1.0, 1.0]\n')
    out = tmp_path / "o"
    res = invoke("--case", "sdre", "--loop", "sampled", "--duration", "0.01", "--weights", str(wfile),
                 "--weights-q2", "theta=20", "--out", str(out), "--no-figures", "-q")
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["weights"]["r"] == 0.5 and doc["weights"]["q2"]["delta1"] == 400.0
    assert doc["weights"]["q2"]["theta"] == 20.0 and doc["weights"]["q0"]["theta"] == 2.0
    # Independent check: at rest the first torque is the LQR law of A(0), B(0) with Q(x0 - x_ref), R.
    model = load_model("flm2")
    a, b = model.sdc(np.zeros(6))
    x_ref = np.array([1.57, 0, 0, 0, 0, 0])
    z = -x_ref
    q = np.diag(np.array([2.0, 1, 1, 1, 1, 1]) + np.array([20.0, 10, 400, 10, 100, 10]) * z**2)
    p = scipy.linalg.solve_continuous_are(a, b, q, np.array([[0.5]]))
    (u0,) = -(b.T @ p @ z) / 0.5
    first = np.loadtxt(out / "sdre.csv", delimiter=",", skiprows=1)[0]
    assert first[1] == pytest.approx(u0, rel=1e-6)
    default = invoke("--case", "sdre", "--loop", "sampled", "--duration", "0.01", "--out", str(tmp_path / "d"),
                     "--no-figures", "-q")
    assert default.exit_code == 0
    u_default = np.loadtxt(tmp_path / "d" / "sdre.csv", delimiter=",", skiprows=1)[0, 1]
    assert abs(u_default - u0) > 0.1  # the weights changed the law


@pytest.mark.parametrize("content, message", [
    ("[weights]\nq0 = [1, 1, 0, 1, 1, 1]\n", "weights.q0[2] (delta1) must be > 0"),
    ("[weights]\nq2 = [1, 1, 1]\n", "weights.q2 needs 6 values"),
    ("[weights]\nr = -1\n", "weights.r must be > 0"),
    ("[weights]\nr = nan\n", "weights.r must be finite"),
    ("[weights]\nq2 = {delta9 = 1.0}\n", "weights.q2.delta9: not a state"),
    ("[weights]\nR = 1\n", "unknown key(s) R"),
    ("[weights]\non = 'x'\n", "weights.on must be one of"),
    ("r = 1\n", "no [weights] table"),
    ("[weights\n", "not valid TOML"),
])
def test_bad_weights_file_exits_2_naming_the_key(tmp_path, content, message):
    wfile = tmp_path / "w.toml"
    wfile.write_text(content)
    res = invoke("--case", "sdre", "--duration", "0.01", "--weights", str(wfile), "--out", str(tmp_path / "o"), "-q")
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists()


def test_bad_weights_options_exit_2(tmp_path):
    res = invoke("--case", "sdre", "--duration", "0.01", "--weights-q0", "theta=1,2", "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "either one number per state or name=value" in res.output
    res = invoke("--case", "sdre", "--duration", "0.01", "--weights-r", "0", "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "r must be > 0" in res.output
    res = invoke("--case", "sdre", "--duration", "0.01", "--weights", str(tmp_path / "missing.toml"),
                 "--out", str(tmp_path / "o"))
    assert res.exit_code == 2 and "missing.toml" in res.output


def test_help_names_the_defaults_and_every_option():
    res = invoke("--help")
    assert res.exit_code == 0
    text = " ".join(res.output.split())
    assert "Section 6.1" in text and "results/<model name>" in text
    for opt in ("--substeps", "--record-rate", "--no-figures", "-q", "--weights", "--weights-r", "--weights-q0"):
        assert opt in text


# --- input limit --------------------------------------------------------------
@pytest.mark.parametrize("backend", ["numpy", "c"])
def test_limit_saturates_every_input(tmp_path, backend):
    """The paper's step asks for 5.6 N m at the start; --limit 2 holds every recorded input within 2 N m."""
    import numpy as np

    out = tmp_path / backend
    res = invoke("--case", "sdre", "--duration", "0.05", "--backend", backend, "--solver", "fast", "--limit", "2",
                 "--out", str(out), "--no-figures", "-q")
    assert res.exit_code == 0, res.output
    u = np.genfromtxt(out / "sdre.csv", delimiter=",", names=True)["u"]
    assert np.abs(u).max() == pytest.approx(2.0)  # saturated from the first sample


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_a_bad_limit_exits_2_naming_it(tmp_path, value):
    res = invoke("--case", "sdre", "--duration", "0.05", "--limit", value, "--out", str(tmp_path / "o"), "-q")
    assert res.exit_code == 2 and "--limit" in res.output and "Traceback" not in res.output, res.output
    assert not (tmp_path / "o").exists()
