"""What the documentation states that is cheap to check without building it (``make docs`` builds it).

The key table is generated from the schema (docs/_ext/flmgen_keys.py): every key, unit, default and
run-time name is in it, and the arm page uses it instead of a hand-written table. The version is one
number (``flmgen --version``, the package metadata, the docs' release). The README's Python example
runs and does what its comments say. The embedded step of docs/guide/interop.md
(examples/embedded_step.c) gives the torque of an SDRE law solved here with scipy. The site's link
checker finds a broken link.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from click.testing import CliRunner
from conftest import GENERATED

import flmgen

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS))

import check_links  # noqa: E402  (docs/check_links.py)
import flmgen_keys  # noqa: E402  (docs/_ext/flmgen_keys.py)

from flmgen.derive import parametric  # noqa: E402
from flmgen.derive.spec import limits, schema  # noqa: E402


def test_every_schema_key_is_in_the_generated_key_table():
    rows = flmgen_keys.key_rows()
    assert len(rows) == len(schema.SCHEMA)
    by_key = {row[0]: row for row in rows}
    for key in schema.SCHEMA:
        row = by_key[f"``{key.link_key}``"]
        assert row[1] == (f"``{key.beam_key}``" if key.beam_key else "–")
        assert row[2] == flmgen_keys._unit(key.unit)
        assert row[3] == schema.LIMITS[key.limit]
        assert row[4] == ("required" if key.default is None else key.default)
    runtime = " ".join(row[6] for row in rows)
    for field, _unit in parametric.BASE_PARAMS:
        assert f"``link<i>.{field}``" in runtime
    for name, _field, _unit, _kind in parametric.LINK_OPTIONAL:
        assert f"``link<i>.{name}``" in runtime
    for field, _unit, _kind, _when in parametric.LINK_DRIVE:
        assert f"``link<i>.{field}``" in runtime
    for name, _field, _unit, _kind in parametric.ARM_OPTIONAL:
        assert f"``{name}``" in runtime
    for name, _index in parametric.OFFSET_PARAMS:
        assert f"``{name}``" in runtime
    assert rows[0][0] == "``length``"
    assert [r[0] for r in flmgen_keys.status_rows("model")][:1] == ["0"]
    limit_text = " ".join(v for _, v in flmgen_keys.limit_rows())
    assert f"1 to {limits.MAX_LINKS}" in limit_text and f"to {limits.MAX_LINK_MODES}" in limit_text


def test_the_arm_page_prints_the_generated_table_and_no_hand_written_one():
    page = (DOCS / "guide" / "arm.md").read_text()
    assert "```{flmgen-keys}" in page and "```{flmgen-limits}" in page
    assert "| key (" not in page and "| `length`" not in page
    conf = (DOCS / "conf.py").read_text()
    assert '"flmgen_directives"' in conf


def test_the_version_is_one_number():
    from flmgen.cli.main import main

    res = CliRunner().invoke(main, ["--version"], prog_name="flmgen")
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"flmgen, version {flmgen.__version__}"
    assert importlib.metadata.version("flmgen") == flmgen.__version__
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and 'version = {attr = "flmgen.__version__"}' in pyproject
    conf = ast.parse((DOCS / "conf.py").read_text())
    releases = [n for n in ast.walk(conf) if isinstance(n, ast.Assign) and any(
        isinstance(t, ast.Name) and t.id == "release" for t in n.targets)]
    assert len(releases) == 1 and ast.unparse(releases[0].value) == "flmgen.__version__"


def test_the_readme_example_runs_and_its_comments_hold():
    readme = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", readme, re.S)
    assert len(blocks) == 1
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - the README's own example
    model, x, xdot, A, B = (namespace[k] for k in ("model", "x", "xdot", "A", "B"))
    assert model.name == "arm2" and model.n_states == 12 and x[4] == 0.002
    assert model.state_names[:5] == ("theta1", "theta1_dot", "theta2", "theta2_dot", "delta1_1")
    u = np.array([0.5, 0.0])
    assert np.allclose(A @ x + B @ u, xdot, rtol=1e-12, atol=1e-9 * np.max(np.abs(xdot)))
    assert np.all(np.isfinite(xdot)) and abs(xdot[1]) > 0


def test_the_embedded_step_example_gives_the_sdre_torque():
    """examples/embedded_step.c, built as its comment says: its first torque against the SDRE law at
    x = 0 towards 1.57 rad solved here with scipy on the NumPy model's SDC pair (Section 6.1's weights)."""
    from flmgen.control.design import paper_weights
    from flmgen.errors import CompilerError
    from flmgen.model.cbuild import build_executable, find_compiler
    from flmgen.model.loader import load_model

    try:
        find_compiler()
    except CompilerError as exc:  # pragma: no cover - no compiler
        pytest.skip(str(exc))
    src = GENERATED / "flm2"
    exe = build_executable([ROOT / "examples" / "embedded_step.c", src / "flm2.c", src / "flm2_sdre.c"], "embedded_step",
                           include_dirs=[src])
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, check=True).stdout
    fields = dict(line.split(" ", 1) for line in out.splitlines() if " " in line)
    assert fields["status"] == "OK"
    model = load_model("flm2")
    x, x_ref = np.zeros(6), np.array([1.57, 0, 0, 0, 0, 0])
    w = paper_weights(model.layout)
    z = x - x_ref
    a, b = model.sdc(x, float(fields["alpha"]))
    p = scipy.linalg.solve_continuous_are(a, b, np.diag(w.base + w.gain * z**2), w.r * np.eye(1))
    u = -(b.T @ p @ z) / w.r
    # the CARE's conditioning at this state (|P| ~ 1e2, closed-loop poles to 4.6e3 rad/s) leaves ~1e-10
    assert float(fields["u"]) == pytest.approx(float(u[0]), rel=1e-8)
    page = " ".join((DOCS / "guide" / "interop.md").read_text().split())
    assert f"a first torque of {float(fields['u']):.4f} N m" in page
    assert f"`bytes: {fields['bytes:']}`" in page


def test_the_link_checker_finds_a_broken_link(tmp_path):
    (tmp_path / "index.html").write_text('<a href="page.html#here">ok</a> <a href="gone.html">x</a> '
                                         '<a href="page.html#nowhere">y</a> <a href="https://example.org">z</a>')
    (tmp_path / "page.html").write_text('<h1 id="here">t</h1><a href="index.html">back</a>')
    bad = check_links.broken_links(tmp_path)
    assert len(bad) == 2 and any("gone.html" in b for b in bad) and any("#nowhere" in b for b in bad)
    (tmp_path / "index.html").write_text('<a href="page.html#here">ok</a>')
    assert check_links.broken_links(tmp_path) == []


def test_every_public_function_of_the_runtime_has_a_docstring():
    """The API reference is built from docstrings: every public function, method and class of flmgen/ has one."""
    missing = []
    for path in sorted((ROOT / "flmgen").rglob("*.py")):
        tree = ast.parse(path.read_text())

        def walk(body, prefix=""):
            for node in body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                    if not ast.get_docstring(node):
                        missing.append(f"{path.relative_to(ROOT)}:{prefix}{node.name}")
                    if isinstance(node, ast.ClassDef):
                        walk(node.body, f"{prefix}{node.name}.")

        walk(tree.body)
    assert not missing, f"public names without a docstring: {missing}"
