"""``flmgen simulate --motion`` (flmgen/cli/prescribed.py) through click's CliRunner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from flmgen.cli.main import main


def invoke(*args):
    return CliRunner().invoke(main, ["simulate", *args])


def test_spinup_writes_named_columns_and_the_torque(tmp_path):
    out = tmp_path / "o"
    res = invoke("--model", "flm2", "--motion", "spinup:rate=2,ramp=0.4", "--duration", "0.5",
                 "--record-rate", "100", "--out", str(out), "-q")
    assert res.exit_code == 0, res.output
    header = (out / "prescribed.csv").read_text().splitlines()[0].split(",")
    assert header == ["t", "theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot", "tau"]
    rows = np.loadtxt(out / "prescribed.csv", delimiter=",", skiprows=1)
    assert rows.shape == (51, 8)
    assert rows[-1, 2] == pytest.approx(2.0)  # theta_dot at the steady rate
    doc = json.loads((out / "run.json").read_text())
    assert doc["motion"] == "spinup:rate=2,ramp=0.4" and doc["incomplete"] is False
    assert doc["peak_torque_Nm"][0] > 0 and (out / "prescribed.png").is_file()


@pytest.mark.parametrize("motion, message", [
    ("spinup:rate=6", "spinup needs ramp"),
    ("wobble", "unknown profile 'wobble'"),
    ("step:angle=1/2", "2 values, the arm has 1"),
    ("csv:missing.csv", "cannot read"),
])
def test_bad_profiles_exit_2_and_write_nothing(tmp_path, motion, message):
    out = tmp_path / "o"
    res = invoke("--model", "flm2", "--motion", motion, "--duration", "0.1", "--out", str(out), "-q")
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output
    assert not out.exists()


def test_bad_csv_exits_2_and_controller_options_are_refused(tmp_path):
    bad = tmp_path / "m.csv"
    bad.write_text("t,theta\n0,0\n0.1,oops\n0.2,0\n0.3,0\n")
    out = tmp_path / "o"
    res = invoke("--model", "flm2", "--motion", f"csv:{bad}", "--duration", "0.1", "--out", str(out), "-q")
    assert res.exit_code == 2 and "not a number" in res.output and not out.exists()
    res = invoke("--model", "flm2", "--motion", "step:angle=1", "--case", "sdre", "--out", str(out), "-q")
    assert res.exit_code == 2 and "--case" in res.output and not out.exists()
    short = tmp_path / "short.csv"
    short.write_text("0,0\n0.1,0.01\n0.2,0.04\n0.3,0.09\n")
    res = invoke("--model", "flm2", "--motion", f"csv:{short}", "--duration", "1", "--out", str(out), "-q")
    assert res.exit_code == 2 and "ends at t = 0.3 s" in res.output and not out.exists()


def test_csv_motion_runs(tmp_path):
    t = np.linspace(0.0, 0.4, 41)
    path = tmp_path / "m.csv"
    np.savetxt(path, np.column_stack([t, 0.5 * t**2]), delimiter=",", header="t,theta", comments="")
    out = tmp_path / "o"
    res = invoke("--model", "flm2", "--motion", f"csv:{path}", "--duration", "0.4", "--record-rate", "50",
                 "--out", str(out), "-q", "--no-figures")
    assert res.exit_code == 0, res.output
    rows = np.loadtxt(out / "prescribed.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 2], rows[:, 0], atol=1e-12)  # theta_dot = t
    assert not (out / "prescribed.png").exists()


@pytest.mark.filterwarnings("ignore:.*are width and height swapped")  # the benchmark's wide section
def test_a_diverging_run_writes_its_rows_and_exits_3(tmp_path, derived):
    from tests.conftest import ROOT

    linear = (ROOT / "examples" / "spinup.toml").read_text().replace("foreshortening = true", "foreshortening = false")
    folder = derived("spinup_cli_lin", linear, 1)
    out = tmp_path / "o"
    res = invoke("--model", str(folder), "--motion", "spinup:rate=6,ramp=15", "--duration", "15",
                 "--record-rate", "10", "--out", str(out), "-q", "--no-figures")
    assert res.exit_code == 3, res.output
    assert "diverged" in res.output and "marked incomplete" in res.output
    doc = json.loads((out / "run.json").read_text())
    assert doc["incomplete"] is True and doc["stopped"]["kind"] == "stopped" and doc["stopped"]["t_s"] < 15
    rows = np.loadtxt(out / "prescribed.csv", delimiter=",", skiprows=1)
    assert rows[-1, 0] < 15 and rows.shape[0] == doc["rows"]


def test_default_out_is_beside_the_scenario_results(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = invoke("--model", "flm2", "--motion", "step:angle=0.5,rise=0.1", "--duration", "0.1", "-q", "--no-figures")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "results" / "flm2-prescribed" / "prescribed.csv").is_file()
    assert not (tmp_path / "results" / "flm2").exists()
