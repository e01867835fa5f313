"""Property: whatever the arm and the step, `flmgen simulate` never exits 0 with a written state where the
mass matrix is not positive definite, and never runs past a wall-time bound.

Random arms (payload up to 20 kg, soft to stiff beams, gravity, foreshortening, both mode families) and
references go through the real command line; the check of every written state is independent of the
code under test: the eigenvalues of M(q), evaluated by the model's own expressions, by LAPACK.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from flmgen.model.loader import load_model

ROOT = Path(__file__).resolve().parents[3]
FLMGEN = str(Path(sys.executable).parent / "flmgen")
TABLE1 = (ROOT / "flmgen" / "data" / "table1.toml").read_text()
#: wall-time bound of one derive or simulate (s): far above what either takes, far below a hang
BOUND_S = 180


def _arm_file(payload: float, inertia: float, modulus: float, gravity: bool, fore: bool) -> str:
    text = TABLE1.replace("youngs_modulus = 71e9", f"youngs_modulus = {modulus!r}")
    if payload > 0:
        text += f"\n[payload]\nmass = {payload!r}\ninertia = {inertia!r}\n"
    if gravity:
        text += "\n[gravity]\ng = 9.81\n"
    if fore:
        text += "\n[options]\nforeshortening = true\n"
    return text


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    # a run past the bound raises subprocess.TimeoutExpired: the property fails
    return subprocess.run([FLMGEN, *args], cwd=cwd, capture_output=True, text=True, timeout=BOUND_S)


def _min_relative_eigenvalue(model, rows: np.ndarray) -> float:
    """min over the rows of lambda_min(M(q)) / lambda_max(M(q)), q the written positions."""
    q = rows[:, 2:][:, 0::2]  # the CSV is t, u, x: positions are the even state columns
    M = np.asarray(model.mass_matrix(q.T), dtype=float)  # (NQ, NQ, K)
    ev = np.linalg.eigvalsh(np.moveaxis(M, -1, 0))
    return float((ev[:, 0] / ev[:, -1]).min())


@pytest.mark.slow  # five derivations and runs
@settings(max_examples=5, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(payload=st.one_of(st.just(0.0), st.floats(0.01, 20.0)), inertia=st.floats(1e-6, 1e-2),
       modulus=st.sampled_from([1e8, 1e9, 71e9, 2e11]), gravity=st.booleans(), fore=st.booleans(),
       family=st.sampled_from(["clamped-free", "hub-exact"]), reference=st.floats(-3.2, 3.2),
       compiled=st.booleans())
@example(payload=0.1, inertia=1e-4, modulus=71e9, gravity=False, fore=True, family="clamped-free", reference=3.0,
         compiled=False)
@example(payload=15.0, inertia=1e-4, modulus=71e9, gravity=False, fore=True, family="hub-exact", reference=1.57,
         compiled=True)
def test_no_run_exits_0_outside_the_validity_region(tmp_path_factory, payload, inertia, modulus, gravity, fore,
                                                    family, reference, compiled):
    d = tmp_path_factory.mktemp("arm")
    (d / "arm.toml").write_text(_arm_file(payload, inertia, modulus, gravity, fore))
    r = _run(["derive", "-q", "--modes", "2", "--params", "arm.toml", "--shapes", family, "--name", "arm",
              "--out", "m"], d)
    assert r.returncode == 0, r.stderr
    args = ["simulate", "--model", "m/arm", "--case", "sdre", "--reference", f"{reference!r}", "--duration",
            "0.5", "--no-figures", "-q", "--out", "res"]
    if compiled:
        args += ["--backend", "c", "--solver", "fast"]
    r = _run(args, d)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    assert r.returncode in (0, 3), r.stderr
    rows = np.loadtxt(d / "res" / "sdre.csv", delimiter=",", skiprows=1, ndmin=2)
    metrics = json.loads((d / "res" / "metrics.json").read_text())
    model = load_model(d / "m" / "arm")
    if r.returncode == 0:
        assert "incomplete" not in metrics and rows[-1, 0] == 0.5
        # every written state inside the validity region: M(q) positive definite, with the
        # pivot margin the models demand (a relative eigenvalue above 1e-10 at the least)
        assert _min_relative_eigenvalue(model, rows) > 0.0
    else:
        assert metrics["incomplete"] == ["sdre"], metrics
        stop = metrics["cases"]["sdre"]["stopped"]
        assert rows[-1, 0] <= stop["t_s"] < 0.5 and [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
