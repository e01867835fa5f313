"""``flmgen derive --from`` on a model.json of format 1 (written before every arm had one description).

Such a file needs re-deriving: its recorded parameters (single link or chain) are read, the model is
derived again with a notice naming the file, and the result is today's model of that arm; a format-1
file whose parameters cannot be read is refused with one error line, nothing written.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import GENERATED, ROOT

from flmgen.cli.main import main
from flmgen.derive.description.schema import content_hash

#: the last commit whose generated/ holds format-1 descriptions
BEFORE = "a3d1842"


def _old(name: str) -> dict:
    r = subprocess.run(["git", "show", f"{BEFORE}:generated/{name}/model.json"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    if r.returncode != 0:
        pytest.skip(f"this checkout lacks commit {BEFORE}: {r.stderr.strip()[:200]}")
    desc = json.loads(r.stdout)
    assert desc["format"] == 1
    return desc


def _run(args, cwd: Path):
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return CliRunner().invoke(main, args)
    finally:
        os.chdir(old)


def _write(tmp_path: Path, desc: dict, name: str) -> Path:
    folder = tmp_path / "gen" / name
    folder.mkdir(parents=True)
    (folder / "model.json").write_text(json.dumps(desc, sort_keys=True, indent=1) + "\n")
    return folder


@pytest.mark.parametrize("name", ["flm2", "flm2_hub", "arm2"])
def test_a_format_1_description_is_derived_again_from_its_parameters(tmp_path, name):
    folder = _write(tmp_path, _old(name), name)
    res = _run(["derive", "--from", f"gen/{name}/model.json", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    notes = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(notes) == 1 and f"gen/{name}/model.json" in notes[0] and "format-1" in notes[0], res.stderr
    assert "re-deriving" in notes[0]
    # today's model of the same arm, shapes, modes and name: the committed generated/ folder
    for f in sorted(GENERATED.joinpath(name).iterdir()):
        if f.is_file():
            assert (folder / f.name).read_bytes() == f.read_bytes(), f.name
    assert json.loads((folder / "model.json").read_text())["format"] == 2


@pytest.mark.parametrize("change, words", [
    (lambda d: d["params"].update(lenght=0.9), "'lenght' cannot be read"),
    (lambda d: d.pop("params"), "cannot be read"),
    (lambda d: d["params"].update(length=-0.9), "must be positive"),
])
def test_a_format_1_description_whose_parameters_cannot_be_read_is_refused(tmp_path, change, words):
    desc = _old("flm2")
    change(desc)
    desc["content_hash"] = content_hash(desc)
    folder = _write(tmp_path, desc, "flm2")
    res = _run(["derive", "--from", "gen/flm2/model.json"], tmp_path)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and "gen/flm2/model.json" in errors[0] and words in errors[0], res.stderr
    assert "Traceback" not in res.output and sorted(p.name for p in folder.iterdir()) == ["model.json"]


def test_a_damaged_format_1_description_needs_force(tmp_path):
    desc = _old("flm2")
    desc["params"]["length"] = 0.8  # content hash left as it was: nothing shows these are its inputs
    folder = _write(tmp_path, desc, "flm2")
    res = _run(["derive", "--from", "gen/flm2/model.json"], tmp_path)
    assert res.exit_code == 2 and "content hash does not match" in res.stderr and "--force" in res.stderr, res.output
    assert sorted(p.name for p in folder.iterdir()) == ["model.json"]
    res = _run(["derive", "--from", "gen/flm2/model.json", "--force", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    assert json.loads((folder / "model.json").read_text())["arm"]["links"][0]["length"] == 0.8
