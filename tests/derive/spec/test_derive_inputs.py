"""What ``flmgen derive`` refuses or reports about its inputs: model names that shadow a module of
flmgen's dependencies, a ``--from`` or reused model.json whose content hash does not match, the
slenderness warning of a rigid chain link, and the file-name prefix of every parameter-file error."""

from __future__ import annotations

import importlib.metadata as md
import json
import os
import re
import warnings
from pathlib import Path

import pytest
from chain_models import LINK
from click.testing import CliRunner
from packaging.markers import default_environment
from packaging.requirements import Requirement

from flmgen.cli.main import main
from flmgen.derive.description.schema import content_hash, validate_description
from flmgen.derive.spec.limits import ParameterWarning
from flmgen.derive.spec.names import validate_name
from flmgen.derive.spec.parse import default_text as default_params_text
from flmgen.derive.spec.parse import load_arm
from flmgen.errors import ParameterError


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


def _error_line(res) -> str:
    """Exit 2 and exactly one ``error:`` line on stderr, no traceback; return that line."""
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1, res.output
    assert [ln for ln in res.stdout.splitlines() if ln.strip()] == [], res.output
    return errors[0]


# --- model names that shadow a dependency's module ------------------------------------------------
def _normalise(dist: str) -> str:
    return re.sub(r"[-_.]+", "-", dist).lower()


def _top_level_modules(dist: md.Distribution) -> set[str]:
    """The importable top-level names a distribution installs (its top_level.txt and its RECORD)."""
    names = set((dist.read_text("top_level.txt") or "").split())
    for f in dist.files or []:
        first = f.parts[0]
        if first == ".." or first.endswith((".dist-info", ".egg-info", ".data")) or first == "__pycache__":
            continue
        if len(f.parts) > 1:
            names.add(first)
        elif f.suffix in (".py", ".so", ".pyd"):
            names.add(f.name.split(".")[0])
    return {n for n in names if n.isidentifier() and not n.startswith("__")}


def _installed_closure() -> dict[str, set[str]]:
    """Top-level modules of every installed distribution flmgen needs, with all its extras, and of
    everything those need in turn (markers evaluated for this interpreter): distribution -> modules."""
    root = md.distribution("flmgen")
    todo = [("flmgen", frozenset(root.metadata.get_all("Provides-Extra") or ()))]
    extras_seen: dict[str, frozenset] = {}
    out: dict[str, set[str]] = {}
    while todo:
        name, extras = todo.pop()
        key = _normalise(name)
        if key in extras_seen and extras <= extras_seen[key]:
            continue
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            continue  # an optional extra that is not installed here
        extras_seen[key] = extras_seen.get(key, frozenset()) | extras
        # flmgen's own file list may be the source tree's (derive/, templates/), installed as flmgen.*
        out[key] = {"flmgen"} if key == "flmgen" else _top_level_modules(dist)
        envs = [dict(default_environment(), extra=e) for e in extras_seen[key] | {""}]
        for text in dist.requires or []:
            req = Requirement(text)
            if req.marker is None or any(req.marker.evaluate(env) for env in envs):
                todo.append((req.name, frozenset(req.extras)))
    return out


#: modules of flmgen's dependencies and extras (named in the issue), and what they pull in
NAMED = ["fmpy", "dask", "distributed", "control", "jinja2", "click", "matplotlib", "threadpoolctl", "mpmath",
         "hypothesis", "pytest", "tornado", "msgpack", "psutil", "cloudpickle", "toolz", "yaml", "PIL",
         "dateutil", "fontTools", "mpl_toolkits", "pylab", "isympy", "tlz", "lxml", "nbformat"]


@pytest.mark.parametrize("name", ["fmpy", "dask", "distributed", "control"])
def test_a_name_that_shadows_an_extra_is_refused_naming_what_it_shadows(tmp_path, name):
    res, files = _run(["derive", "--modes", "1", "--name", name, "--out", "gen"], tmp_path)
    line = _error_line(res)
    assert f"model name {name!r} would shadow the Python module {name!r}" in line, line
    assert "extra" in line, line  # says where the module comes from
    assert files == []


@pytest.mark.parametrize("name", NAMED)
def test_names_of_dependency_modules_are_refused(name):
    with pytest.raises(ParameterError, match=f"would shadow the Python module '{name}'"):
        validate_name(name)


def test_every_module_of_the_installed_dependency_closure_is_refused():
    closure = _installed_closure()
    assert {"numpy", "sympy", "click"} <= set(closure)  # the walk found the runtime dependencies
    accepted = []
    for dist, modules in sorted(closure.items()):
        for module in sorted(modules):
            try:
                validate_name(module)
            except ParameterError as exc:
                assert "shadow" in str(exc) and repr(module) in str(exc), str(exc)
            else:
                accepted.append(f"{module} (from {dist})")
    assert accepted == [], "model names accepted that shadow an installed dependency's module: " + ", ".join(accepted)


def test_names_close_to_a_module_are_still_accepted():
    for name in ("flm2", "dask2", "my_control", "Control", "tornado_arm"):
        assert validate_name(name) == name


# --- --from and reuse of a model.json whose content hash does not match ---------------------------
@pytest.fixture(scope="module")
def flm1_folder(tmp_path_factory):
    base = tmp_path_factory.mktemp("flm1")
    res, _ = _run(["derive", "--modes", "1", "--out", "gen", "-q"], base)
    assert res.exit_code == 0, res.output
    return base / "gen" / "flm1"


def _copy(folder: Path, dest: Path) -> Path:
    dest.mkdir(parents=True)
    for p in folder.iterdir():
        (dest / p.name).write_bytes(p.read_bytes())
    return dest


def _edit(path: Path, change) -> dict:
    desc = json.loads(path.read_text())
    change(desc)
    path.write_text(json.dumps(desc, sort_keys=True, indent=1) + "\n")  # content_hash left as it was
    return desc


def _scale_an_expression(desc: dict) -> None:
    num = desc["expressions"]["sdc_numerator"]["christoffel"]
    i, j = next((i, j) for i, row in enumerate(num) for j, e in enumerate(row) if "K_1_1" in e)
    num[i][j] = f"1000*({num[i][j]})"


def _warnings(res) -> list[str]:
    return [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_from_a_damaged_description_says_so_and_derives_from_its_parameters(flm1_folder, tmp_path, quiet):
    folder = _copy(flm1_folder, tmp_path / "gen" / "flm1")
    _edit(folder / "model.json", _scale_an_expression)
    res, _ = _run(["derive", "--from", "gen/flm1/model.json", *quiet], tmp_path)
    assert res.exit_code == 0, res.output
    notes = _warnings(res)
    assert len(notes) == 1, res.output
    assert notes[0].startswith("warning: gen/flm1/model.json: ") and "content hash does not match" in notes[0]
    assert "derived again from the parameters it holds" in notes[0], notes[0]
    desc = json.loads((folder / "model.json").read_text())
    assert validate_description(desc) is None
    assert (folder / "flm1.py").read_bytes() == (flm1_folder / "flm1.py").read_bytes()


def test_from_a_description_whose_parameters_were_edited_is_refused(flm1_folder, tmp_path):
    folder = _copy(flm1_folder, tmp_path / "gen" / "flm1")
    _edit(folder / "model.json", lambda d: d["arm"]["links"][0].update(length=0.8))
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    res, _ = _run(["derive", "--from", "gen/flm1/model.json"], tmp_path)
    line = _error_line(res)
    assert "gen/flm1/model.json" in line and "content hash does not match" in line and "input hash" in line, line
    assert "--force" in line and "--params" in line, line
    assert {p.name: p.read_bytes() for p in folder.iterdir()} == before


def test_force_derives_from_edited_parameters_with_a_notice(flm1_folder, tmp_path):
    folder = _copy(flm1_folder, tmp_path / "gen" / "flm1")
    _edit(folder / "model.json", lambda d: d["arm"]["links"][0].update(length=0.8))
    res, _ = _run(["derive", "--from", "gen/flm1/model.json", "--force", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    notes = _warnings(res)
    assert len(notes) == 1 and "gen/flm1/model.json" in notes[0] and "not the ones it was derived from" in notes[0]
    desc = json.loads((folder / "model.json").read_text())
    assert validate_description(desc) is None and desc["arm"]["links"][0]["length"] == 0.8


def test_an_intact_description_regenerates_without_a_notice(flm1_folder, tmp_path):
    _copy(flm1_folder, tmp_path / "gen" / "flm1")
    res, _ = _run(["derive", "--from", "gen/flm1/model.json", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    assert res.stderr == "", res.stderr


def test_from_a_damaged_chain_description_says_so(tmp_path):
    text = LINK.format(length=0.5, hub=5.8598e-4, extra="modes = 1") + LINK.format(
        length=0.4, hub=2e-4, extra="modes = 0\njoint_mass = 0.3")
    (tmp_path / "arm.toml").write_text(text)
    res, _ = _run(["derive", "--params", "arm.toml", "--name", "armz", "--out", "gen", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    path = tmp_path / "gen" / "armz" / "model.json"
    _edit(path, lambda d: d.update(natural_frequencies_hz=[2 * f for f in d["natural_frequencies_hz"]]))
    res, _ = _run(["derive", "--from", "gen/armz/model.json", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    notes = _warnings(res)
    assert len(notes) == 1 and "gen/armz/model.json" in notes[0] and "content hash does not match" in notes[0]
    assert validate_description(json.loads(path.read_text())) is None
    _edit(path, lambda d: d["arm"]["links"][1].update(joint_mass=0.4))
    line = _error_line(_run(["derive", "--from", "gen/armz/model.json"], tmp_path)[0])
    assert "gen/armz/model.json" in line and "input hash" in line, line


def test_library_callers_of_read_inputs_get_a_warning(flm1_folder, tmp_path):
    from flmgen.derive.regen import read_inputs

    folder = _copy(flm1_folder, tmp_path / "flm1")
    _edit(folder / "model.json", _scale_an_expression)
    with pytest.warns(UserWarning, match="content hash does not match"):
        inputs = read_inputs(folder / "model.json")
    assert inputs["damaged"] and inputs["arm"].links[0].length == 0.9
    _edit(folder / "model.json", lambda d: d["arm"]["links"][0].update(length=0.8))
    with pytest.raises(ParameterError, match="input hash"):
        read_inputs(folder / "model.json")


def test_from_a_description_with_a_wrong_ratio_count_names_the_file(flm1_folder, tmp_path):
    folder = _copy(flm1_folder, tmp_path / "gen" / "flm1")
    _edit(folder / "model.json", lambda d: d["arm"]["links"][0].update(modal_ratios=[0.1, 0.1]))
    line = _error_line(_run(["derive", "--from", "gen/flm1/model.json", "--force"], tmp_path)[0])
    assert line.startswith("error: gen/flm1/model.json (arm): parameter 'link[1].modal_ratios' has 2"), line


@pytest.mark.parametrize("quiet", [[], ["-q"]])
def test_reuse_of_a_damaged_model_json_shows_a_notice_naming_the_file(flm1_folder, tmp_path, quiet):
    folder = _copy(flm1_folder, tmp_path / "gen" / "flm1")
    desc = _edit(folder / "model.json", _scale_an_expression)
    assert content_hash(desc) != desc["content_hash"]
    res, _ = _run(["derive", "--modes", "1", "--out", "gen", *quiet], tmp_path)
    assert res.exit_code == 0, res.output
    notes = _warnings(res)
    assert len(notes) == 1, res.output
    assert "gen/flm1/model.json" in notes[0] and "content hash does not match" in notes[0], notes[0]
    assert "deriving again" in notes[0]
    assert validate_description(json.loads((folder / "model.json").read_text())) is None


# --- slenderness of rigid links ---------------------------------------------------------------------
SLENDER = "more than a tenth of the length"


def _warnings_of(path: Path) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        load_arm(path)
    return [str(w.message) for w in caught]


def test_a_rigid_link_gets_no_slenderness_warning_a_flexible_one_does(tmp_path):
    short = LINK.format(length=0.1, hub=2e-4, extra="{extra}")  # height 0.019 m > L/10
    first = LINK.format(length=0.9, hub=5.8598e-4, extra="modes = 1")
    rigid = tmp_path / "rigid.toml"
    rigid.write_text(first + short.format(extra="modes = 0\njoint_mass = 0.3"))
    flexible = tmp_path / "flexible.toml"
    flexible.write_text(first + short.format(extra="modes = 1\njoint_mass = 0.3"))
    default = tmp_path / "default.toml"  # no modes: the derivation's default (>= 1), a flexible link
    default.write_text(first + short.format(extra="joint_mass = 0.3"))
    assert [m for m in _warnings_of(rigid) if SLENDER in m] == []
    for path in (flexible, default):
        hits = [m for m in _warnings_of(path) if SLENDER in m]
        assert len(hits) == 1 and "'link[2].height'" in hits[0], hits
    single = tmp_path / "beam.toml"
    single.write_text(default_params_text().replace("length = 0.9 ", "length = 0.1 "))
    assert len([m for m in _warnings_of(single) if SLENDER in m]) == 1
    # the command line prints no slenderness warning for the rigid link, and derives
    res, _ = _run(["derive", "--params", "rigid.toml", "--name", "armr", "--out", "gen", "-q"], tmp_path)
    assert res.exit_code == 0, res.output
    assert SLENDER not in res.stderr, res.stderr


def test_a_rigid_link_keeps_its_unit_mistake_warnings(tmp_path):
    path = tmp_path / "arm.toml"
    path.write_text(LINK.format(length=0.9, hub=5.8598e-4, extra="modes = 1")
                    + LINK.format(length=0.1, hub=2e-4, extra="modes = 0").replace("density = 2710.0", "density = 2.71"))
    messages = _warnings_of(path)
    assert any("'link[2].density'" in m and "g/cm^3" in m for m in messages), messages


# --- every error reading a parameter file starts with the file's name --------------------------------
TABLE1 = default_params_text()
CHAIN = (LINK.format(length=0.9, hub=5.8598e-4, extra="")
         + LINK.format(length=0.9, hub=5.8598e-4, extra="joint_mass = 0.5"))
BAD_FILES = [
    # single link
    ("malformed TOML", TABLE1.replace("[hub]", "[hub"), []),
    ("unknown table", TABLE1 + "[motor]\nx = 1\n", []),
    ("missing table", TABLE1.split("[hub]")[0], []),
    ("table not a table", "beam = 3\n[hub]\ninertia = 1e-4\n", []),
    ("unknown key", TABLE1.replace("length = 0.9 ", "lenght = 0.9 "), []),
    ("missing key", TABLE1.replace("density = 2710.0", ""), []),
    ("not a number", TABLE1.replace("width = 0.0032", 'width = "thin"'), []),
    ("nan", TABLE1.replace("density = 2710.0", "density = nan"), []),
    ("negative", TABLE1.replace("length = 0.9 ", "length = -0.9 "), []),
    ("outside the magnitude box", TABLE1.replace("length = 0.9 ", "length = 1e200 "), []),
    ("derived magnitude", TABLE1.replace("length = 0.9 ", "length = 1e-25 "), []),
    ("hub is a clamp", TABLE1.replace("inertia = 5.8598e-4", "inertia = 1e13"), []),
    ("optional table not a table", TABLE1 + "payload = 1\n", []),
    ("unknown optional key", TABLE1 + "[payload]\nmas = 0.1\n", []),
    ("negative payload", TABLE1 + "[payload]\nmass = -0.1\n", []),
    ("gravity without g", TABLE1 + "[gravity]\n", []),
    ("zero gravity", TABLE1 + "[gravity]\ng = 0.0\n", []),
    ("foreshortening not a bool", TABLE1 + "[options]\nforeshortening = 1\n", []),
    ("two kinds of damping", TABLE1 + "[damping]\nmodal_ratios = [0.01]\nkelvin_voigt = 1e-3\n", []),
    ("empty ratios", TABLE1 + "[damping]\nmodal_ratios = []\n", []),
    ("ratios not a list", TABLE1 + "[damping]\nmodal_ratios = 0.01\n", []),
    ("ratio count against --modes", TABLE1 + "[damping]\nmodal_ratios = [0.01]\n", ["--modes", "2"]),
    ("ratio count against --modes, hub-exact", TABLE1 + "[damping]\nmodal_ratios = [0.01, 0.01]\n",
     ["--modes", "3", "--shapes", "hub-exact"]),
    ("ratio count against --modes, parametric", TABLE1 + "[damping]\nmodal_ratios = [0.01]\n",
     ["--modes", "2", "--parametric"]),
    ("not UTF-8", b"[beam]\nlength = 0.9 # \xff\n", []),
    # chains
    ("chain with [beam]", "[beam]\nlength = 0.9\n" + CHAIN, []),
    ("chain with [hub]", CHAIN + "[hub]\ninertia = 1e-4\n", []),
    ("chain with negative gravity", CHAIN + "[gravity]\ng = -9.81\n", []),
    ("chain with foreshortening not a bool", CHAIN + "[options]\nforeshortening = 1\n", []),
    ("chain with [damping]", CHAIN + "[damping]\nkelvin_voigt = 1e-3\n", []),
    ("chain with an unknown table", CHAIN + "[motor]\nx = 1\n", []),
    ("link not an array of tables", "link = 3\n", []),
    ("no links", "link = []\n", []),
    ("seven links", LINK.format(length=0.2, hub=1e-4, extra="")
     + LINK.format(length=0.2, hub=1e-4, extra="joint_mass = 0.1") * 6, []),
    ("unknown link key", CHAIN.replace("joint_mass = 0.5", "joint_mas = 0.5"), []),
    ("joint mass on link 1", LINK.format(length=0.9, hub=1e-4, extra="joint_mass = 0.1"), []),
    ("missing link key", CHAIN.replace("density = 2710.0\n", "", 1), []),
    ("modes out of range", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 13"), []),
    ("modes not an integer", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 1.5"), []),
    ("negative link length", CHAIN.replace("length = 0.9", "length = -0.9", 1), []),
    ("link hub inertia outside the box", CHAIN.replace("hub_inertia = 0.00058598", "hub_inertia = 1e80", 1), []),
    ("link hub is a clamp", CHAIN.replace("hub_inertia = 0.00058598", "hub_inertia = 1e13", 1), []),
    ("negative joint mass", CHAIN.replace("joint_mass = 0.5", "joint_mass = -0.5"), []),
    ("payload not a table", CHAIN + "payload = 1\n", []),
    ("unknown payload key", CHAIN + "[payload]\nmas = 0.1\n", []),
    ("link ratios against the link's modes", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 2\n"
                                                           "modal_ratios = [0.01]"), []),
    ("link ratios against --modes", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodal_ratios = [0.01]"),
     ["--modes", "2"]),
]


@pytest.mark.parametrize("what,text,args", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_every_parameter_file_error_starts_with_the_file_name(tmp_path, what, text, args):
    path = tmp_path / "bad.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    res, files = _run(["derive", "--params", "bad.toml", "--name", "armx", "--out", "gen", *args], tmp_path)
    line = _error_line(res)
    assert line.startswith("error: bad.toml: "), f"{what}: {line}"
    assert files == ["bad.toml"]


def test_a_missing_parameter_file_is_named_first(tmp_path):
    res, files = _run(["derive", "--params", "nowhere.toml", "--out", "gen"], tmp_path)
    line = _error_line(res)
    assert line.startswith("error: nowhere.toml: ") and "not found" in line, line
    assert files == []


def test_the_per_link_ratio_count_names_file_key_and_counts(tmp_path):
    (tmp_path / "arm.toml").write_text(CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodal_ratios = [0.01]"))
    res, _ = _run(["derive", "--params", "arm.toml", "--modes", "2", "--out", "gen"], tmp_path)
    line = _error_line(res)
    assert line == ("error: arm.toml: parameter 'link[2].modal_ratios' has 1 entries, the link has 2 mode(s): "
                    "give exactly one ratio per mode"), line
