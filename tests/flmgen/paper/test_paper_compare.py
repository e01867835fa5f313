"""`flmgen compare-paper`: the scenario on the printed and on a derived model, side by side."""

import json

import pytest
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.errors import ParameterError


def test_compare_cli_writes_overlays_and_metrics(tmp_path):
    out = tmp_path / "cmp"
    res = CliRunner().invoke(main, ["compare-paper", "--case", "sdre", "--duration", "0.3", "--out", str(out), "-q"])
    assert res.exit_code == 0, res.output
    assert (out / "cmp_sdre.png").stat().st_size > 10_000
    for name in ("paper", "flm2"):
        assert (out / name / "sdre.csv").is_file() and (out / name / "metrics.json").is_file()
    data = json.loads((out / "metrics.json").read_text())
    assert set(data["models"]) == {"paper", "flm2"}
    import flmgen.paper.model as pm

    assert data["models"]["paper"]["model"]["natural_frequencies_hz"] == pytest.approx(pm.NATURAL_FREQUENCIES_HZ)
    assert data["models"]["paper"]["cases"]["sdre"]["peak_torque_Nm"] > 0
    assert "sdre: paper" in res.output and "sdre: flm2" in res.output
    assert (out / "metrics.txt").read_text().strip() in res.output


def test_compare_filter_case_without_figures(tmp_path):
    from flmgen.paper.compare import format_comparison, run_comparison, write_comparison
    from flmgen.sim.scenario import Scenario

    scen = Scenario(duration=0.02)
    models, runs = run_comparison(("paper", "flm2"), ("kf-hub",), scen)
    metrics = write_comparison(models, runs, scen, tmp_path / "c", figures=False)
    assert not list((tmp_path / "c").glob("*.png"))
    assert "estimation rms theta" in format_comparison(metrics)


def test_compare_needs_two_models():
    from flmgen.paper.compare import run_comparison

    with pytest.raises(ParameterError):
        run_comparison(("paper", "paper"), ("sdre",))


def test_compare_on_the_compiled_path_matches_the_reference_path(tmp_path):
    """--backend c --solver fast runs both models (the paper preset through its C transcription) in the
    compiled loop; the same sampled scenario on the reference path gives the same metrics."""
    out = tmp_path / "c"
    res = CliRunner().invoke(main, ["compare-paper", "--case", "kf-full", "--duration", "0.05", "--backend", "c",
                                    "--solver", "fast", "--out", str(out), "--no-figures", "-q"])
    assert res.exit_code == 0, res.output
    fast = json.loads((out / "metrics.json").read_text())["models"]
    assert {m["cases"]["kf-full"]["loop"] for m in fast.values()} == {"sampled-c"}
    assert fast["paper"]["model"]["backend"] == "c"
    from flmgen.paper.compare import run_comparison
    from flmgen.sim.scenario import Scenario

    models, runs = run_comparison(("paper", "flm2"), ("kf-full",), Scenario(duration=0.05, solver="fast"))
    for name in ("paper", "flm2"):
        assert runs[name]["kf-full"].loop == "sampled"
        assert fast[name]["cases"]["kf-full"]["peak_torque_Nm"] == pytest.approx(
            float(abs(runs[name]["kf-full"].u).max()), rel=1e-9)
    assert "[1] time after which |delta_i| stays within" in res.output


def test_compare_rejects_an_unknown_backend():
    from flmgen.paper.compare import run_comparison

    with pytest.raises(ParameterError, match="backend"):
        run_comparison(("paper", "flm2"), ("sdre",), backend="fortran")
