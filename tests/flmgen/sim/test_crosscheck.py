"""``python -m flmgen.sim.crosscheck`` (flmgen/sim/crosscheck.py) on CSVs written by flmgen.sim.scenario.write_csv."""

from __future__ import annotations

import numpy as np
import pytest

from flmgen.sim.crosscheck import compare_runs, main, read_run_csv
from flmgen.sim.loops import Run
from flmgen.sim.scenario import write_csv

NAMES = ("theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot")


def _run(n, rate=500.0, bump=0.0):
    t = np.arange(n) / rate
    x = np.column_stack([np.sin(t + k) for k in range(6)])
    u = 5 * np.exp(-t) + bump * (t > 0.1)
    return Run("sdre", "sampled", t, u, x, np.zeros(6), NAMES)


def test_differences_over_the_common_span(tmp_path, capsys):
    write_csv(_run(101), tmp_path / "a.csv")
    write_csv(_run(401, bump=1e-3), tmp_path / "b.csv")
    res = compare_runs(read_run_csv(tmp_path / "a.csv"), read_run_csv(tmp_path / "b.csv"))
    assert res["rows"] == 101 and res["t_end"] == pytest.approx(0.2)
    assert res["columns"]["u"][0] == pytest.approx(1e-3, rel=1e-6)
    assert res["columns"]["u"][1] == pytest.approx(1e-3 / 5.0, rel=1e-6)
    assert res["columns"]["theta"] == (0.0, 0.0)
    assert main([str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "--tol", "1e-3"]) == 0
    assert main([str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "--tol", "1e-5"]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_different_grids_are_refused(tmp_path, capsys):
    write_csv(_run(101), tmp_path / "a.csv")
    write_csv(_run(101, rate=1000.0), tmp_path / "b.csv")
    assert main([str(tmp_path / "a.csv"), str(tmp_path / "b.csv")]) == 2
    assert "different time grids" in capsys.readouterr().err
    assert main([str(tmp_path / "a.csv"), str(tmp_path / "missing.csv")]) == 2
