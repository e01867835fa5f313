"""The deterministic figures the documentation prints are computed again here, so they cannot drift.

Pinned: the frequency table (docs/guide/modes.md), the audit count and the compare-paper numbers
(docs/guide/paper.md), the scenario metrics table and the two-link chain's scenario figures
(docs/guide/control.md), and the two-link chain's frequency table (docs/guide/chains.md). Each
number is recomputed from the models (the scenario on the compiled path, which is what ``make demo``
writes) and compared at the precision the page prints; the README cites the paper by its title.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import GENERATED, import_generated

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
MODES, PAPER, CONTROL, CHAINS = ((ROOT / "docs" / "guide" / f"{page}.md").read_text()
                                 for page in ("modes", "paper", "control", "chains"))


def _row(label: str, page: str) -> list[str]:
    """The cells after the first of the table row of *page* whose first cell is *label*."""
    for line in page.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.lstrip().startswith("|") and cells[0] == label:
            return cells[1:]
    raise AssertionError(f"the page has no table row {label!r}")


def test_frequency_table():
    flm2 = import_generated(GENERATED / "flm2")
    hub = import_generated(GENERATED / "flm2_hub")
    for label, freqs in (("exact hub–beam frequency equation", flm2.EXACT_FREQUENCIES_HZ),
                         ("`flm2` (clamped-free, N = 2)", flm2.NATURAL_FREQUENCIES_HZ),
                         ("`flm2_hub` (hub-exact, N = 2)", hub.NATURAL_FREQUENCIES_HZ)):
        assert _row(label, MODES) == [f"{f:.4f}" for f in freqs]


def test_audit_count():
    from flmgen.paper.audit import run_audit
    from flmgen.paper.transcription import load_transcription

    audit = run_audit(load_transcription(None), ref="derive")
    total = sum(len(r.comparisons) for r in audit.results)
    quoted = re.findall(r"\*\*(\d+) findings in (\d+) comparisons\*\*", PAPER)
    assert quoted == [(str(len(audit.findings)), str(total))]


def _compiled_or_skip(name):
    from flmgen.errors import CompilerError
    from flmgen.model.cbuild import find_compiler
    from flmgen.model.loader import load_model

    try:
        find_compiler()
    except CompilerError as exc:  # pragma: no cover - no compiler
        pytest.skip(str(exc))
    return load_model(name, backend="c")


@pytest.fixture(scope="module")
def scenario_metrics():
    from flmgen.sim.metrics import run_metrics
    from flmgen.sim.scenario import CASES, Scenario, run_case

    model = _compiled_or_skip("flm2")
    scen = Scenario(solver="fast")
    return {case: run_metrics(run_case(model, case, scen), model) for case in CASES}


@pytest.mark.parametrize("case,label", [("sdre", "sdre"), ("kf-hub", "kf-hub (i)"), ("kf-full", "kf-full (ii)")])
def test_scenario_metrics_table(scenario_metrics, case, label):
    m = scenario_metrics[case]
    settle, over, peak, decay, est, fails = _row(label, CONTROL)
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
    from flmgen.model.loader import load_model
    from flmgen.paper.compiled import compiled_paper_model
    from flmgen.sim.metrics import run_metrics
    from flmgen.sim.scenario import Scenario, run_case

    derived = _compiled_or_skip("flm2")
    paper = compiled_paper_model(load_model("paper"))
    scen = Scenario(solver="fast")
    mp = run_metrics(run_case(paper, "sdre", scen), paper)
    md = run_metrics(run_case(derived, "sdre", scen), derived)
    text = " ".join(PAPER.split())
    decay_p = max(mp["vibration_decay_s"].values())
    assert f"the printed model's vibrations decay in {decay_p:.2f} s" in text
    d1, d2 = md["vibration_decay_s"].values()
    assert f"the derived model's in {d1:.2f} / {d2:.2f} s" in text
    assert (f"peak tip deflection {1e3 * mp['peak_tip_deflection_m']:.1f} mm (paper) against "
            f"{1e3 * md['peak_tip_deflection_m']:.1f} mm (derived)") in text
    assert np.isclose(mp["settling_time_s"], md["settling_time_s"], atol=0.01)


def test_the_paper_is_cited_by_title_not_by_a_path_outside_the_repository():
    """A clone has no ../shared: README, docs, data files and sources cite the paper by its title."""
    root = Path(__file__).resolve().parents[1]
    assert "Vibration Control of Flexible Link Manipulator Using SDRE Controller and Kalman Filtering" in " ".join(README.split())
    bad = []
    for folder in ("flmgen", "derive", "templates", "generated", "bench", "examples", "docs"):
        for path in (root / folder).rglob("*"):
            if path.is_file() and path.suffix in {".py", ".toml", ".md", ".j2", ".c", ".h", ".json", ".txt"}:
                if "shared/paper" in path.read_text(errors="replace"):
                    bad.append(str(path.relative_to(root)))
    if "shared/paper" in README or "shared/paper" in (root / "pyproject.toml").read_text():
        bad.append("README.md or pyproject.toml")
    assert not bad, f"files citing the paper by a path outside the repository: {bad}"


def test_chain_frequency_table():
    """The rest frequencies of examples/arm2.toml (docs/guide/chains.md): the FE column from the frame model, the N = 2
    column from the derived generated/arm2 (eigenvalues of its Jacobian at rest, elbow set), N = 4 and 6
    from Kane's model (tests/chain_refs.py), and the NATURAL_FREQUENCIES_HZ sentence."""
    from chain_refs import KaneChain, fe_chain_frequencies_hz, table1_arm

    arm2 = import_generated(GENERATED / "arm2")
    quoted = ", ".join(f"{f:.4f}" for f in arm2.NATURAL_FREQUENCIES_HZ)
    assert f"`NATURAL_FREQUENCIES_HZ` = {quoted}" in CHAINS.replace("\n", " ")
    kane = {n: KaneChain(table1_arm(modes=n), 0.1, 1e-4) for n in (4, 6)}
    for label, th2 in (("0", 0.0), ("π/4", np.pi / 4), ("π/2", np.pi / 2)):
        fe = fe_chain_frequencies_hz(table1_arm(), [0.0, th2], 3, payload_mass=0.1, payload_inertia=1e-4, n_el=32)
        x = np.zeros(arm2.N_STATES)
        x[2] = th2
        lam = np.linalg.eigvals(arm2.jacobian(x, np.zeros(2))[0])
        derived = np.sort(np.abs(lam[lam.imag > 1e-6]))[:3] / (2 * np.pi)
        cells = [", ".join(f"{f:.4f}" for f in v) for v in
                 (fe, derived, *(kane[n].rest_frequencies_hz([0.0, th2])[:3] for n in (4, 6)))]
        assert _row(label, CHAINS) == cells


def test_chain_scenario_sentence():
    """The arm2 scenario figures (docs/guide/control.md) (compiled sdre case, 8 s, seed 0, as make demo runs it)."""
    from flmgen.sim.metrics import run_metrics
    from flmgen.sim.scenario import Scenario, run_case

    arm = _compiled_or_skip("arm2")
    run = run_case(arm, "sdre", Scenario(reference=(1.57, -0.785), solver="fast"))
    m = run_metrics(run, arm)
    j1, j2 = m["joints"]["theta1"], m["joints"]["theta2"]
    text = CONTROL.replace("\n", " ")
    assert (f"joint 1 settles (2 %) in {j1['settling_time_s']:.2f} s with {j1['overshoot_pct']:.1f} % overshoot and "
            f"{j1['peak_torque_Nm']:.2f} N m peak torque") in text
    assert f"joint 2 in {j2['settling_time_s']:.2f} s without overshoot and {j2['peak_torque_Nm']:.2f} N m" in text
    assert j2["overshoot_pct"] == 0
    d1, d2 = m["links"]["1"]["vibration_decay_s"], m["links"]["2"]["vibration_decay_s"]
    assert (f"link 1's modes decay in {d1['delta1_1']:.2f} / {d1['delta1_2']:.2f} s, link 2's in "
            f"{d2['delta2_1']:.2f} / {d2['delta2_2']:.2f} s") in text
