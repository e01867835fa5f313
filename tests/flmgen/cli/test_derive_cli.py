"""``flmgen derive`` / ``flmgen check`` through click's CliRunner."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.derive.spec.parse import default_text as default_params_text


def _run(args, cwd: Path):
    """Invoke the CLI in folder *cwd*; return the result and the files it left there."""
    cwd.mkdir(parents=True, exist_ok=True)
    old = os.getcwd()
    os.chdir(cwd)
    try:
        result = CliRunner().invoke(main, args)
    finally:
        os.chdir(old)
    return result, sorted(str(p.relative_to(cwd)) for p in cwd.rglob("*"))


def test_derive_writes_module_and_description(tmp_path):
    res, files = _run(["derive", "--modes", "1", "--out", "gen"], tmp_path)
    assert res.exit_code == 0, res.output
    assert "natural frequencies" in res.output and "gen/flm1/flm1.py" in res.output
    assert "gen/flm1/flm1.py" in files and "gen/flm1/model.json" in files
    assert not [f for f in files if ".tmp-" in f or ".old-" in f]


def test_derive_with_params_file_and_name(tmp_path):
    beam = tmp_path / "beam.toml"
    beam.write_text(default_params_text().replace("length = 0.9 ", "length = 1.2 "))
    res, files = _run(["derive", "--modes", "2", "--params", str(beam), "--shapes", "hub-exact",
                       "--name", "long_arm", "--out", "gen"], tmp_path)
    assert res.exit_code == 0, res.output
    assert "gen/long_arm/long_arm.py" in files
    desc = json.loads((tmp_path / "gen/long_arm/model.json").read_text())
    assert desc["arm"]["links"][0]["length"] == 1.2 and desc["mode_family"] == "hub-exact"


BAD_PARAMS = [
    ("length = 0.9 ", "length = -0.9 ", "'beam.length' must be positive"),
    ("length = 0.9 ", "lenght = 0.9 ", "unknown parameter 'beam.lenght'"),
    ("density = 2710.0", "density = nan", "'beam.density' must be finite"),
    ("inertia = 5.8598e-4", "", "missing parameter 'hub.inertia'"),
    ("width = 0.0032", "width = \"thin\"", "'beam.width' must be a number"),
    ("[hub]", "[hub", "malformed TOML"),
]


@pytest.mark.parametrize("old,new,words", BAD_PARAMS)
def test_bad_parameter_files_exit_2_and_write_nothing(tmp_path, old, new, words):
    beam = tmp_path / "beam.toml"
    text = default_params_text()
    assert old in text
    beam.write_text(text.replace(old, new))
    res, files = _run(["derive", "--params", str(beam), "--out", "gen"], tmp_path / "work")
    assert res.exit_code == 2
    assert words in res.output
    assert files == []


@pytest.mark.parametrize("args,words", [
    (["derive", "--modes", "-1"], "between 0 and 12"),
    (["derive", "--modes", "40"], "between 0 and 12"),
    (["derive", "--modes", "two"], "is not a valid integer"),
    (["derive", "--shapes", "free-free"], "free-free"),
    (["derive", "--name", "9lives"], "must be an identifier"),
    (["derive", "--params", "missing.toml"], "parameter file not found"),
])
def test_bad_options_exit_2(tmp_path, args, words):
    res, files = _run(args + ["--out", "gen"], tmp_path)
    assert res.exit_code == 2, res.output
    assert words in res.output
    assert files == []


def test_failed_regeneration_keeps_the_old_model(tmp_path, monkeypatch):
    res, _ = _run(["derive", "--modes", "1", "--out", str(tmp_path / "gen")], tmp_path)
    assert res.exit_code == 0
    before = (tmp_path / "gen" / "flm1" / "flm1.py").read_bytes()
    import builtins

    import flmgen.derive.emit.render as emit

    calls = []

    def failing_open(path, *args, **kwargs):
        """The second file written fails, as on a full disk."""
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return builtins.open(path, *args, **kwargs)

    monkeypatch.setattr(emit, "open", failing_open, raising=False)
    runner = CliRunner()
    result = runner.invoke(main, ["derive", "--modes", "1", "--shapes", "hub-exact", "--name", "flm1",
                                  "--out", str(tmp_path / "gen")])
    assert result.exit_code == 2 and "No space left" in result.output
    assert len(calls) == 2
    assert (tmp_path / "gen" / "flm1" / "flm1.py").read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "gen").iterdir()) == ["flm1"]


def test_reuse_by_hash(tmp_path):
    res1, _ = _run(["derive", "--modes", "1", "--out", str(tmp_path / "gen")], tmp_path)
    res2, _ = _run(["derive", "--modes", "1", "--out", str(tmp_path / "gen")], tmp_path)
    assert "derived in" in res1.output and "reused derivation" in res2.output
    assert "files unchanged" in res2.output


def test_regenerate_line_in_the_header_runs_as_written(tmp_path, monkeypatch):
    """The "Regenerate instead" command of a generated header reproduces the model byte for byte."""
    import shlex

    from click.testing import CliRunner

    from flmgen.cli.main import main

    gen = tmp_path / "gen"
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--shapes", "hub-exact", "--name", "arm",
                                    "--out", str(gen), "-q"])
    assert res.exit_code == 0, res.output
    before = {p.name: p.read_bytes() for p in (gen / "arm").iterdir()}
    header = (gen / "arm" / "arm.py").read_text().splitlines()
    line = header[header.index(next(h for h in header if "Regenerate instead" in h)) + 1]
    command = line.lstrip("# ").split("   (")[0]
    assert command == "flmgen derive --from arm/model.json"
    monkeypatch.chdir(gen)
    res = CliRunner().invoke(main, shlex.split(command)[1:] + ["--force", "-q"])
    assert res.exit_code == 0, res.output
    after = {p.name: p.read_bytes() for p in (gen / "arm").iterdir()}
    assert after == before
    res = CliRunner().invoke(main, ["derive", "--from", "arm/model.json", "--modes", "3"])
    assert res.exit_code == 2 and "do not combine" in res.output
    (gen / "bad.json").write_text("{}")
    res = CliRunner().invoke(main, ["derive", "--from", "bad.json"])
    assert res.exit_code == 2 and "bad.json has format None, not a model description" in res.output


def test_derive_prints_both_frequency_lines_with_their_numbers(tmp_path):
    from click.testing import CliRunner

    from flmgen.cli.main import main

    res = CliRunner().invoke(main, ["derive", "--modes", "2", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    lines = {ln.split(":")[0].strip(): ln.split(":", 1)[1].strip() for ln in res.output.splitlines() if ":" in ln}
    assert lines["natural frequencies (linearised model, Hz)"] == "13.4042, 36.6882"
    assert lines["exact hub-beam frequencies (Hz)"] == "13.3909, 35.3159"
