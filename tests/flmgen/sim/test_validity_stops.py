"""Runs that leave the model's validity region stop honestly, on every path: the Python sampled loop,
the compiled loop (controller and filter), ``flmgen simulate`` (exit 3, the rows so far, metrics.json
marked incomplete) and the closed-loop FMU (fmi2Error, logged).

Every derived model has a mass matrix positive definite by construction, so the runs use the test model
of :mod:`gate_model`, whose M(q) stops being positive definite at |theta| = THETA_GATE; a reference below
the gate runs through unchanged (the same model inside its region)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gate_model import NAME, THETA_GATE, write_gate_folder

FLMGEN = str(Path(sys.executable).parent / "flmgen")
#: a hang guard far above what these runs take (s)
HANG_S = 240


@pytest.fixture(scope="module")
def gate(tmp_path_factory) -> Path:
    return write_gate_folder(tmp_path_factory.mktemp("gate"))


def _simulate(gate: Path, tmp_path: Path, case: str, reference: float, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([FLMGEN, "simulate", "--model", str(gate), "--case", case, "--reference", repr(reference),
                           "--duration", "2.0", "--no-figures", "-q", "--out", str(tmp_path / "run"), *extra],
                          capture_output=True, text=True, timeout=HANG_S)


def _theta_in(message: str) -> float:
    return float(re.search(r"\btheta=([-0-9.e+]+)", message).group(1))


@pytest.mark.parametrize("backend", [(), ("--backend", "c", "--solver", "fast")], ids=["python", "compiled"])
def test_simulate_stops_where_the_mass_matrix_stops_being_positive_definite(gate, tmp_path, backend):
    r = _simulate(gate, tmp_path, "sdre", 1.57, *backend)
    assert r.returncode == 3, r.stderr
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "case sdre: the state left the model's validity region at t = " in errors[0], r.stderr
    assert "mass matrix M(q) is not positive definite" in errors[0]
    theta = _theta_in(errors[0])
    assert THETA_GATE <= theta <= 1.01 * THETA_GATE  # the first state past the gate (printed to 6 digits)
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["incomplete"] == ["sdre"]
    stop = metrics["cases"]["sdre"]["stopped"]
    assert stop["kind"] == "validity" and 0.0 < stop["t_s"] < 2.0
    rows = np.loadtxt(tmp_path / "run" / "sdre.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(rows) > 10 and rows[-1, 0] <= stop["t_s"]
    assert np.all(np.abs(rows[:, 2]) <= THETA_GATE)  # every written state inside the region


def test_a_compiled_filter_run_stops_the_same_way(gate, tmp_path):
    r = _simulate(gate, tmp_path, "kf-full", 1.57, "--backend", "c", "--solver", "fast")
    assert r.returncode == 3, r.stderr
    assert "case kf-full: the state left the model's validity region at t = " in r.stderr
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["incomplete"] == ["kf-full"]


@pytest.mark.parametrize("backend", [(), ("--backend", "c", "--solver", "fast")], ids=["python", "compiled"])
def test_the_same_model_inside_its_region_runs_through(gate, tmp_path, backend):
    r = _simulate(gate, tmp_path, "sdre", 0.8 * THETA_GATE, *backend)
    assert r.returncode == 0, r.stderr
    assert "incomplete" not in json.loads((tmp_path / "run" / "metrics.json").read_text())


def test_the_closed_loop_fmu_stops_with_fmi2error(gate, tmp_path, fmu_messages):
    from fmpy import simulate_fmu

    from flmgen.export.fmu import export_fmu

    messages, logger = fmu_messages
    fmu = export_fmu(gate, tmp_path, controller=True)
    assert fmu.name == f"{NAME}_closed_loop.fmu"
    with pytest.raises(Exception, match="fmi2DoStep"):
        simulate_fmu(str(fmu), stop_time=2.0, output_interval=1e-3, start_values={"theta_ref": 1.57},
                     logger=logger)
    assert any("fmi2DoStep" in m and "the state left the model's validity region at t = " in m for m in messages), \
        messages
