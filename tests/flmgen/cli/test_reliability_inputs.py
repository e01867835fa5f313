"""Bad inputs: one ``error:`` line naming the option or key, exit 2, nothing written; a stored
model.json is validated before reuse; no path ends in a traceback (flmgen issues 8 and 13)."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import GENERATED, import_generated

from flmgen.cli.main import main
from flmgen.control.checks import check_model
from flmgen.derive.api import derive_model
from flmgen.derive.description.schema import content_hash, validate_description
from flmgen.derive.spec.limits import ParameterWarning
from flmgen.derive.spec.names import validate_name
from flmgen.derive.spec.parse import arm_from_mapping, load_arm
from flmgen.derive.spec.parse import default_text as default_params_text
from flmgen.errors import ParameterError
from flmgen.sim.loops import LoopOptions
from flmgen.sim.scenario import Scenario


def _run(args, cwd: Path, env=None):
    """Invoke the CLI in folder *cwd*; return the result and the files it left there."""
    cwd.mkdir(parents=True, exist_ok=True)
    old = os.getcwd()
    os.chdir(cwd)
    try:
        result = CliRunner().invoke(main, args, env=env)
    finally:
        os.chdir(old)
    return result, sorted(str(p.relative_to(cwd)) for p in cwd.rglob("*"))


def _one_error_line(res, *words):
    """Exit 2, exactly one line of output, starting ``error:``, containing *words*; no traceback."""
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    assert len(errors) == 1, res.output
    assert "Traceback" not in res.output
    for w in words:
        assert w in errors[0], errors[0]


def _beam(tmp_path: Path, **changes) -> Path:
    """A parameter file: Table 1 with TOML ``key = value`` lines replaced."""
    text = default_params_text()
    for key, value in changes.items():
        lines = text.splitlines()
        hits = [i for i, ln in enumerate(lines) if ln.split("=")[0].strip() == key]
        assert len(hits) == 1, key
        lines[hits[0]] = f"{key} = {value}"
        text = "\n".join(lines) + "\n"
    path = tmp_path / "beam.toml"
    path.write_text(text)
    return path


# --- extreme parameters --------------------------------------------------------------------------
EXTREME = [
    ({"inertia": "1e300"}, "'hub.inertia'"),
    ({"density": "1e-300"}, "'beam.density'"),
    ({"length": "1e-200"}, "'beam.length'"),
    ({"length": "1e200"}, "'beam.length'"),
    ({"width": "1e-150"}, "'beam.width'"),
    ({"inertia": "1e13"}, "'hub.inertia'"),  # eta = 8e13: the hub is a clamp
]


@pytest.mark.parametrize("changes,key", EXTREME)
def test_extreme_parameters_are_one_error_line_and_nothing_written(tmp_path, changes, key):
    beam = _beam(tmp_path, **changes)
    res, files = _run(["derive", "--modes", "1", "--params", str(beam), "--out", "gen"], tmp_path / "work")
    _one_error_line(res, key)
    assert files == []


def test_the_limits_are_those_where_the_derivation_breaks(table1):
    """eta = I_H / (rho A L^3) just below the limit derives (every root found), just above is refused."""
    from flmgen.derive.modes.shapes import modal_data

    rho_a_l3 = table1.rho_a * table1.length**3
    ok = dataclasses.replace(table1, hub_inertia=0.9e12 * rho_a_l3)
    md = modal_data(ok, "hub-exact", 3)
    # at this eta the hub is a clamp: the cantilever roots 1.8751, 4.6941, 7.8548 (independent constants)
    assert np.allclose(np.array(md.beta) * table1.length, [1.8751040687, 4.6940911330, 7.8547574382], rtol=1e-9)
    with pytest.raises(ParameterError, match="hub.inertia.*clamp"):
        dataclasses.replace(table1, hub_inertia=1.1e12 * rho_a_l3)
    with pytest.raises(ParameterError, match="rho\\*A\\*L\\^3"):
        dataclasses.replace(table1, length=1e-25)
    with pytest.raises(ParameterError, match="'width' must be positive"):
        dataclasses.replace(table1, width=-1.0)


@pytest.mark.parametrize("changes,words", [
    ({"length": "900.0"}, "'beam.length' = 900 m is longer than 50 m: is it in mm?"),
    ({"youngs_modulus": "71000.0"}, "MPa or GPa"),
    ({"density": "2.71"}, "g/cm^3"),
    ({"width": "0.019", "height": "0.0032"}, "swapped"),
])
def test_unit_mistakes_warn_on_stderr_and_still_derive(tmp_path, changes, words):
    beam = _beam(tmp_path, **changes)
    res, files = _run(["derive", "--modes", "1", "--params", str(beam), "--out", "gen", "-q"], tmp_path / "w")
    assert res.exit_code == 0, res.output
    warns = [ln for ln in res.output.splitlines() if ln.startswith("warning: ")]
    assert len(warns) == 1 and words in warns[0], res.output
    assert "gen/flm1/flm1.py" in files


def test_the_paper_beam_gives_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ParameterWarning)
        load_arm()


def test_python_callers_see_a_parameter_warning():
    data = {"beam": {"length": 900.0, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9,
                     "density": 2710.0}, "hub": {"inertia": 5.8598e-4}}
    with pytest.warns(ParameterWarning, match="in mm"):
        arm_from_mapping(data)


def test_derive_prints_the_section_quantities_it_used(tmp_path):
    """With width and height exchanged the printed I and EI are (h/w)^2 = 35x off: derive prints them."""
    res, _ = _run(["derive", "--modes", "1", "--out", "gen"], tmp_path / "a")
    w, h, E, rho, L, IH = 0.0032, 0.019, 71e9, 2710.0, 0.9, 5.8598e-4
    i2 = 5.253e-11  # Table 1's second moment
    line = [ln for ln in res.output.splitlines() if ln.strip().startswith("link 1:")]
    assert line == [f"  link 1: 1 mode(s), L = {L} m, I = {i2:.4g} m^4, EI = {E * i2:.4g} N m^2, "
                    f"rho*A = {rho * w * h:.4g} kg/m, J_h = {IH} kg m^2, eta = J_h/(rho A L^3) = "
                    f"{IH / (rho * w * h * L**3):.4g}"]
    swapped = tmp_path / "swapped.toml"
    swapped.write_text(f"[beam]\nlength = {L}\nwidth = {h}\nheight = {w}\nyoungs_modulus = {E}\n"
                       f"density = {rho}\n[hub]\ninertia = {IH}\n")
    res, _ = _run(["derive", "--modes", "1", "--params", str(swapped), "--out", "gen"], tmp_path / "b")
    assert res.exit_code == 0, res.output
    assert f"I = {w * h**3 / 12:.4g} m^4, EI = {E * w * h**3 / 12:.4g} N m^2" in res.output
    assert "warning:" in res.output and "swapped" in res.output


# --- model names ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name,words", [
    ("care", "care.c"),
    ("CARE", "care.c"),
    ("numpy", "shadow the Python module 'numpy'"),
    ("json", "shadow the Python module 'json'"),
    ("os", "shadow"),
    ("flmgen", "shadow"),
    ("arm_sdre", "'_sdre'"),
    ("arm_care", "'_care'"),
    ("class", "Python keyword"),
    ("", "must not be empty"),
    ("a" * 65, "at most 64"),
])
def test_bad_model_names(tmp_path, name, words):
    with pytest.raises(ParameterError, match=words.replace("(", r"\(")):
        validate_name(name)
    res, files = _run(["derive", "--modes", "1", "--name", name, "--out", "gen"], tmp_path)
    _one_error_line(res, words)
    assert files == []


def test_good_names_are_accepted():
    for name in ("flm2", "flm2_hub", "long_arm", "_private", "Arm3", "careful"):
        assert validate_name(name) == name


# --- model.json reuse ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def derived_flm1(tmp_path_factory):
    out = tmp_path_factory.mktemp("gen")
    derive_model(1, out_dir=out)
    return out / "flm1"


def _copy(folder: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "gen" / folder.name
    shutil.copytree(folder, dest)
    return dest


def _sdc_residual(folder: Path) -> float:
    """max |A(x) x + B(x) u - (f(x) + g(x) u)| over seeded states, relative to |f|."""
    mod = import_generated(folder)
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(20):
        x = rng.uniform(-1, 1, mod.N_STATES) * np.array([3.0, 5.0] + [0.02, 2.0] * mod.N_MODES)
        u = rng.uniform(-2, 2)
        A, B = mod.sdc(x, 1.0)
        ref = mod.f(x, u)
        worst = max(worst, float(np.abs(A @ x + B @ [u] - ref).max() / max(1.0, np.abs(ref).max())))
    return worst


def test_stored_description_validates(derived_flm1):
    desc = json.loads((derived_flm1 / "model.json").read_text())
    assert validate_description(desc) is None
    assert desc["content_hash"] == content_hash(desc)


def test_a_tampered_expression_with_the_same_input_hash_is_derived_again(derived_flm1, tmp_path):
    folder = _copy(derived_flm1, tmp_path)
    path = folder / "model.json"
    desc = json.loads(path.read_text())
    num = desc["expressions"]["sdc_numerator"]["christoffel"]
    i, j = next((i, j) for i, row in enumerate(num) for j, e in enumerate(row) if "K_1_1" in e)
    num[i][j] = f"1000*({num[i][j]})"
    path.write_text(json.dumps(desc, sort_keys=True, indent=1) + "\n")  # input_hash left as it was
    said = []
    res = derive_model(1, out_dir=folder.parent, progress=said.append)
    assert not res.reused
    assert any("model.json failed validation (content hash" in s and "deriving again" in s for s in said)
    assert _sdc_residual(folder) < 1e-10
    assert validate_description(json.loads(path.read_text())) is None


def test_a_deleted_key_is_derived_again_without_a_key_error(derived_flm1, tmp_path):
    folder = _copy(derived_flm1, tmp_path)
    path = folder / "model.json"
    desc = json.loads(path.read_text())
    del desc["constants"]
    path.write_text(json.dumps(desc, sort_keys=True, indent=1) + "\n")
    res, _ = _run(["derive", "--modes", "1", "--out", str(folder.parent)], tmp_path / "cwd")
    assert res.exit_code == 0, res.output
    assert "model.json failed validation (missing key 'constants'): deriving again" in res.output
    assert "derived in" in res.output
    assert "constants" in json.loads(path.read_text())


@pytest.mark.parametrize("damage,words", [
    (lambda d: d.update(n_states=5), "'n_states' = 5 disagrees with the arm (4)"),
    (lambda d: d["modes_per_link"].append(1), "'modes_per_link' = [1, 1] disagrees with the arm ([1])"),
    (lambda d: d["link_modes"][0].append(d["link_modes"][0][0]), "link_modes do not match"),
    (lambda d: d["expressions"].update(energy=7), "expression 'energy'"),
    (lambda d: d.update(format="1"), "format '1' (this flmgen writes 2)"),
])
def test_schema_violations_are_named(derived_flm1, damage, words):
    desc = json.loads((derived_flm1 / "model.json").read_text())
    damage(desc)
    problem = validate_description(desc)
    assert problem is not None and words in problem


def test_unreadable_model_json_is_derived_again(derived_flm1, tmp_path):
    folder = _copy(derived_flm1, tmp_path)
    (folder / "model.json").write_text("{ not json")
    said = []
    res = derive_model(1, out_dir=folder.parent, progress=said.append)
    assert not res.reused and any("unreadable" in s for s in said)


# --- simulate / check ------------------------------------------------------------------------------
@pytest.mark.parametrize("args,words", [
    (["--duration", "inf"], "--duration"),
    (["--duration", "1e300"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "-1"], "--duration"),
    (["--control-rate", "inf"], "--control-rate"),
    (["--control-rate", "1e9"], "--control-rate"),
    (["--duration", "0.00001"], "no control sample"),
    (["--duration", "0.001"], "fewer than 2 recorded samples"),
    (["--record-rate", "20000"], "--record-rate"),
    (["--reference", "nan"], "--reference"),
    (["--reference", "inf"], "--reference"),
    (["--reference", "1e5"], "--reference"),
    (["--seed", "-1"], "--seed"),
    (["--substeps", "0"], "--substeps"),
    (["--substeps", "100000"], "--substeps"),
])
def test_bad_simulate_options(tmp_path, args, words):
    res, files = _run(["simulate", "--case", "sdre", *args, "--out", "out", "-q", "--no-figures"], tmp_path)
    _one_error_line(res, words)
    assert files == []


@pytest.mark.parametrize("args,words", [
    (["--alpha", "nan"], "--alpha"),
    (["--alpha", "inf"], "--alpha"),
    (["--samples", "1000000000"], "--samples"),
    (["--samples", "0"], "--samples"),
    (["--seed", "-1"], "--seed"),
])
def test_bad_check_options(tmp_path, args, words):
    res, files = _run(["check", *args], tmp_path)
    _one_error_line(res, words)
    assert files == []


def test_library_callers_get_the_same_checks(flm2):
    with pytest.raises(ParameterError, match="--duration"):
        Scenario(duration=float("inf"))
    with pytest.raises(ParameterError, match="--seed"):
        Scenario(seed=-1)
    with pytest.raises(ParameterError, match="--reference"):
        Scenario(reference=float("nan"))
    with pytest.raises(ParameterError, match="--control-rate"):
        LoopOptions(control_rate_hz=float("inf"))
    with pytest.raises(ParameterError, match="--record-rate.*cannot exceed"):
        LoopOptions(control_rate_hz=1000.0, record_rate_hz=2000.0)
    with pytest.raises(ParameterError, match="more than"):
        Scenario(duration=1e6, options=LoopOptions(record_rate_hz=500.0))
    model = __import__("flmgen.model.loader", fromlist=["load_model"]).load_model(GENERATED / "flm2")
    with pytest.raises(ParameterError, match="--alpha"):
        check_model(model, samples=3, alpha=float("nan"))
    # alpha outside [0, 1] is still an exact factorisation: accepted
    assert check_model(model, samples=3, alpha=2.0).samples == 3


def test_shortest_valid_run_records_two_samples():
    Scenario(duration=0.002)  # one record interval at 500 Hz: accepted


# --- no traceback on any path ----------------------------------------------------------------------
def test_an_unexpected_exception_is_one_internal_error_line(tmp_path, monkeypatch):
    import flmgen.derive.api as api

    def broken(**kwargs):
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(api, "derive_model", broken)
    monkeypatch.delenv("FLMGEN_DEBUG", raising=False)
    res, files = _run(["derive", "--modes", "1", "--out", "gen", "-q"], tmp_path / "a")
    assert res.exit_code == 1
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("internal error: RuntimeError: boom")
    assert "FLMGEN_DEBUG=1" in lines[0] and "Traceback" not in res.output
    assert files == []
    res, _ = _run(["derive", "--modes", "1", "--out", "gen", "-q"], tmp_path / "b", env={"FLMGEN_DEBUG": "1"})
    assert res.exit_code == 1
    assert "Traceback (most recent call last)" in res.output and "RuntimeError: boom" in res.output


def test_an_unexpected_exception_in_simulate(tmp_path, monkeypatch):
    import flmgen.model.loader as model

    monkeypatch.setattr(model, "load_model", lambda *a, **k: (_ for _ in ()).throw(KeyError("x")))
    monkeypatch.delenv("FLMGEN_DEBUG", raising=False)
    res, files = _run(["simulate", "--case", "sdre", "--duration", "0.01", "--out", "o", "-q"], tmp_path)
    assert res.exit_code == 1 and res.output.startswith("internal error: KeyError")
    assert len(res.output.strip().splitlines()) == 1 and files == []
