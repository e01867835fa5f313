"""Runs that cannot finish stop honestly: a bounded time, a clear error, the rows up to the stop
written and marked incomplete, and advice computed from the loop's own linearisation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flmgen.control.sdre import SDRERegulator
from flmgen.errors import ModelValidityError, SimulationError
from flmgen.model.loader import load_model
from flmgen.sim.loops import LoopOptions, sampled_divergence_advice
from flmgen.sim.scenario import Scenario, run_case

ROOT = Path(__file__).resolve().parents[3]
FLMGEN = str(Path(sys.executable).parent / "flmgen")
TABLE1 = (ROOT / "flmgen" / "data" / "table1.toml").read_text()
#: a hang guard for subprocesses, far above what a run that stops takes (seconds)
HANG_S = 240


def flmgen(*args, cwd: Path, timeout: float = HANG_S) -> subprocess.CompletedProcess:
    return subprocess.run([FLMGEN, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def soft_model(tmp_path_factory) -> Path:
    """Table 1 with E = 1e8 Pa, gravity and foreshortening: a soft beam the paper's weights cannot hold
    through a half-turn step."""
    d = tmp_path_factory.mktemp("soft")
    text = TABLE1.replace("youngs_modulus = 71e9", "youngs_modulus = 1e8")
    assert text != TABLE1
    (d / "soft.toml").write_text(text + "\n[gravity]\ng = 9.81\n[options]\nforeshortening = true\n")
    r = flmgen("derive", "-q", "--modes", "2", "--params", "soft.toml", "--name", "soft", "--out", "models", cwd=d)
    assert r.returncode == 0, r.stderr
    return d


def test_a_stalled_continuous_loop_stops_in_bounded_time_with_its_rows(soft_model):
    r = flmgen("simulate", "--model", "models/soft", "--case", "sdre", "--loop", "continuous", "--reference",
               "3.14159", "--duration", "2", "--no-figures", "--out", "stall", cwd=soft_model)
    assert r.returncode == 3, r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "cannot make progress" in err[0] and "--loop sampled" in err[0]
    assert "Traceback" not in r.stderr
    m = json.loads((soft_model / "stall" / "metrics.json").read_text())
    assert m["incomplete"] == ["sdre"] and m["cases"]["sdre"]["incomplete"] is True
    stop = m["cases"]["sdre"]["stopped"]
    rows = np.loadtxt(soft_model / "stall" / "sdre.csv", delimiter=",", skiprows=1, ndmin=2)
    assert 1 < len(rows) and rows[-1, 0] <= stop["t_s"] < 2.0  # the rows up to the stop, not the whole run
    assert np.all(np.diff(rows[:, 0]) > 0) and np.all(np.isfinite(rows))


def test_the_large_deflection_warning_is_printed_once(soft_model):
    r = flmgen("simulate", "--model", "models/soft", "--case", "all", "--loop", "sampled", "--reference",
               "3.14159", "--duration", "0.5", "--no-figures", "--out", "warn", cwd=soft_model)
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:") and "tip deflection" in ln]
    assert len(warnings) == 1, r.stderr
    m = json.loads((soft_model / "warn" / "metrics.json").read_text())
    ratios = [c["peak_tip_deflection_ratio"] for c in m["cases"].values()]
    # the warning's own check, independently: v(L) / L of the written rows
    mod = load_model(soft_model / "models" / "soft")
    rows = np.loadtxt(soft_model / "warn" / "sdre.csv", delimiter=",", skiprows=1, ndmin=2)
    tip = np.abs(mod.tip_deflection(rows[:, 2:].T)) / 0.9
    assert max(ratios) > 0.1 and tip.max() == pytest.approx(ratios[0], rel=1e-9)


def test_the_plain_model_does_not_warn(tmp_path):
    r = flmgen("simulate", "--case", "sdre", "--duration", "0.3", "--no-figures", "--out", "plain", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "warning:" not in r.stderr
    m = json.loads((tmp_path / "plain" / "metrics.json").read_text())
    assert "incomplete" not in m and 0 < m["cases"]["sdre"]["peak_tip_deflection_ratio"] < 0.1


def test_divergence_advice_names_a_rate_that_works():
    model = load_model("flm2")
    slow = Scenario(duration=0.2, loop="sampled", options=LoopOptions(control_rate_hz=3000.0, record_rate_hz=500.0))
    with pytest.raises(SimulationError) as info:
        run_case(model, "sdre", slow)
    text = str(info.value)
    assert "diverged" in text and "stable from about" in text
    assert info.value.partial is not None and info.value.partial.t[-1] < 0.2
    rate = float(text.split("use --control-rate ")[1].split()[0])
    assert 3000.0 < rate <= 1e6
    # an independent check of the advice: at the named rate the run follows the continuous loop
    ok = Scenario(duration=0.2, loop="sampled", options=LoopOptions(control_rate_hz=rate, record_rate_hz=500.0))
    run = run_case(model, "sdre", ok)
    ref = run_case(model, "sdre", Scenario(duration=0.2, loop="continuous"))
    assert np.abs(run.x[:, 0] - ref.x[:, 0]).max() < 1e-3  # rad, over a 0.27 rad rise


def test_no_rate_helps_an_unstable_closed_loop(soft_model):
    model = load_model(soft_model / "models" / "soft")
    sc = Scenario(reference=3.14159, duration=0.5, loop="sampled")
    with pytest.raises(SimulationError) as info:
        run_case(model, "sdre", sc)
    # the growing oscillation reaches states where M(q) fails before the envelope does, or the envelope first
    assert isinstance(info.value, ModelValidityError) or "no control rate will help" in str(info.value)
    t_stop = info.value.partial.t[-1]
    reg = SDRERegulator(model, sc.weights_for(model), solver="auto")
    advice = sampled_divergence_advice(model, reg, None, None, None, sc.x_ref_for(model), t_stop, sc.options)
    assert "no control rate will help" in advice
    # what the advice claims, checked on its own: the loop without sampling does not get far beyond t_stop
    with pytest.raises(SimulationError) as cont:
        run_case(model, "sdre", Scenario(reference=3.14159, duration=0.5, loop="continuous"))
    assert cont.value.partial.t[-1] < 2 * t_stop
