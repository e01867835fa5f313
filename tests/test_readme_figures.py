"""The README's deterministic figures are computed again here, so they cannot drift.

Pinned: the frequency table, the audit count, the scenario metrics table and the
compare-paper numbers quoted in the README. Each number is recomputed from the
models (the scenario on the compiled path, which is what ``make demo`` writes)
and compared at the precision the README prints.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import GENERATED, import_generated

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _row(label: str) -> list[str]:
    """The cells after the first of the README table row whose first cell is *label*."""
    for line in README.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.lstrip().startswith("|") and cells[0] == label:
            return cells[1:]
    raise AssertionError(f"README has no table row {label!r}")


def test_frequency_table():
    flm2 = import_generated(GENERATED / "flm2")
    hub = import_generated(GENERATED / "flm2_hub")
    for label, freqs in (("exact hub–beam frequency equation", flm2.EXACT_FREQUENCIES_HZ),
                         ("`flm2` (clamped-free, N = 2)", flm2.NATURAL_FREQUENCIES_HZ),
                         ("`flm2_hub` (hub-exact, N = 2)", hub.NATURAL_FREQUENCIES_HZ)):
        assert _row(label) == [f"{f:.4f}" for f in freqs]


def test_audit_count():
    from flmgen.paper.audit import run_audit
    from flmgen.paper.transcription import load_transcription

    audit = run_audit(load_transcription(None), ref="derive")
    total = sum(len(r.comparisons) for r in audit.results)
    quoted = re.findall(r"\*\*(\d+) findings in (\d+) comparisons\*\*", README)
    assert quoted == [(str(len(audit.findings)), str(total))]


def _compiled_or_skip(name):
    from flmgen.cbuild import find_compiler
    from flmgen.errors import CompilerError
    from flmgen.model import load_model

    try:
        find_compiler()
    except CompilerError as exc:  # pragma: no cover - no compiler
        pytest.skip(str(exc))
    return load_model(name, backend="c")


@pytest.fixture(scope="module")
def scenario_metrics():
    from flmgen.metrics import run_metrics
    from flmgen.scenario import CASES, Scenario, run_case

    model = _compiled_or_skip("flm2")
    scen = Scenario(solver="fast")
    return {case: run_metrics(run_case(model, case, scen), model) for case in CASES}


@pytest.mark.parametrize("case,label", [("sdre", "sdre"), ("kf-hub", "kf-hub (i)"), ("kf-full", "kf-full (ii)")])
def test_scenario_metrics_table(scenario_metrics, case, label):
    m = scenario_metrics[case]
    settle, over, peak, decay, est, fails = _row(label)
    assert settle == f"{m['settling_time_s']:.2f} s"
    assert over == "0" and m["overshoot_pct"] < 0.005
    assert peak == f"{m['peak_torque_Nm']:.2f} N m"
    assert decay == " / ".join(f"{v:.2f}" for v in m["vibration_decay_s"].values()) + " s"
    if case == "sdre":
        assert est == "–"
    else:
        assert est == f"{m['estimation_rms']['theta']:.1e} rad ({m['measurement_rms']['theta']:.1e})".replace(
            "e-05", "e-5").replace("e-04", "e-4")
    assert fails == f"{m['care_failures']} / {m['care_solves']}"


def test_compare_paper_numbers():
    from flmgen.metrics import run_metrics
    from flmgen.model import load_model
    from flmgen.paper.compiled import compiled_paper_model
    from flmgen.scenario import Scenario, run_case

    derived = _compiled_or_skip("flm2")
    paper = compiled_paper_model(load_model("paper"))
    scen = Scenario(solver="fast")
    mp = run_metrics(run_case(paper, "sdre", scen), paper)
    md = run_metrics(run_case(derived, "sdre", scen), derived)
    text = " ".join(README.split())
    decay_p = max(mp["vibration_decay_s"].values())
    assert f"the printed model's vibrations decay in {decay_p:.2f} s" in text
    d1, d2 = md["vibration_decay_s"].values()
    assert f"the derived model's in {d1:.2f} / {d2:.2f} s" in text
    assert (f"peak tip deflection {1e3 * mp['peak_tip_deflection_m']:.1f} mm (paper) against "
            f"{1e3 * md['peak_tip_deflection_m']:.1f} mm (derived)") in text
    assert np.isclose(mp["settling_time_s"], md["settling_time_s"], atol=0.01)


def test_the_paper_is_cited_by_title_not_by_a_path_outside_the_repository():
    """A clone has no ../shared: README, data files and sources cite the paper by its title."""
    root = Path(__file__).resolve().parents[1]
    assert "Vibration Control of Flexible Link Manipulator Using SDRE Controller and Kalman Filtering" in " ".join(README.split())
    bad = []
    for folder in ("flmgen", "derive", "templates", "generated", "bench", "examples"):
        for path in (root / folder).rglob("*"):
            if path.is_file() and path.suffix in {".py", ".toml", ".md", ".j2", ".c", ".h", ".json", ".txt"}:
                if "shared/paper" in path.read_text(errors="replace"):
                    bad.append(str(path.relative_to(root)))
    if "shared/paper" in README or "shared/paper" in (root / "pyproject.toml").read_text():
        bad.append("README.md or pyproject.toml")
    assert not bad, f"files citing the paper by a path outside the repository: {bad}"
