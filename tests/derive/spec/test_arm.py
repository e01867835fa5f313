"""The arm description: both file forms give the same ArmSpec, every bad input is one named error,
what the derivation does not support yet is refused in one place."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flmgen.cli.main import main
from flmgen.derive import api
from flmgen.derive.spec import names
from flmgen.derive.spec.arm import ArmFeatures, ArmSpec, LinkSpec
from flmgen.derive.spec.limits import MAX_LINKS, ParameterWarning
from flmgen.derive.spec.parse import arm_from_dict, arm_from_mapping, load_arm
from flmgen.derive.spec.schema import ARM_FIELDS, LIMITS, LINK_FIELDS, SCHEMA
from flmgen.derive.spec.support import supported
from flmgen.errors import ParameterError

TABLE1 = {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9, "density": 2710.0,
          "second_moment": 5.253e-11, "hub_inertia": 5.8598e-4}


# --- writing both forms (independently of the schema: the key names as a user writes them) -------------
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def _table(header: str, entries: dict) -> str:
    return f"{header}\n" + "".join(f"{k} = {_value(v)}\n" for k, v in entries.items()) + "\n"


def _arm_tables(arm: dict, options: dict | None = None) -> str:
    """The arm's tables; *options*: link keys of the [beam] form's [options] table (shapes)."""
    out = ""
    payload = {k: arm[f] for k, f in (("mass", "payload_mass"), ("inertia", "payload_inertia"),
                                      ("offset", "payload_offset")) if f in arm}
    if payload:
        out += _table("[payload]", payload)
    if "gravity" in arm:
        out += _table("[gravity]", {"g": arm["gravity"]})
    options = dict(options or {}) | ({"foreshortening": arm["foreshortening"]} if "foreshortening" in arm else {})
    if options:
        out += _table("[options]", options)
    return out


def beam_text(link: dict, arm: dict) -> str:
    """One link in the [beam] form."""
    beam = {k: link[k] for k in ("length", "width", "height", "youngs_modulus", "density", "second_moment")
            if k in link}
    hub = {"inertia": link["hub_inertia"]} | ({"radius": link["hub_radius"]} if "hub_radius" in link else {})
    out = _table("[beam]", beam) + _table("[hub]", hub)
    damping = {k: link[k] for k in ("modal_ratios", "kelvin_voigt") if k in link}
    if damping:
        out += _table("[damping]", damping)
    joint = {JOINT_KEYS.get(k, k): link[k] for k in ("joint_stiffness", "joint_damping", "rotor_inertia",
                                                  "viscous_friction", "coulomb_friction", "coulomb_smoothing")
             if k in link}
    if joint:
        out += _table("[joint]", joint)
    motor = {k: link[k] for k in MOTOR_KEYS if k in link}
    if motor:
        out += _table("[motor]", motor)
    return out + _arm_tables(arm, {"shapes": link["shapes"]} if "shapes" in link else None)


#: the elastic joint's fields as the [joint] table of the [beam] form writes them
JOINT_KEYS = {"joint_stiffness": "stiffness", "joint_damping": "damping"}
#: the motor's fields; in a [[link]] table they are written motor_<field>
MOTOR_KEYS = ("torque_constant", "back_emf", "resistance", "gear_ratio")


def link_text(links: list[dict], arm: dict) -> str:
    """Links in the [[link]] form."""
    return "".join(_table("[[link]]", {f"motor_{k}" if k in MOTOR_KEYS else k: v for k, v in link.items()})
                   for link in links) + _arm_tables(arm)


def _write(tmp_path: Path, text: str, name: str = "arm.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _quiet_load(path, n_modes=None) -> ArmSpec:
    with warnings.catch_warnings():
        warnings.simplefilter("error", ParameterWarning)  # the arms here are plausible: no warning
        return load_arm(path, n_modes)


# --- both forms give the same arm ------------------------------------------------------------------------
SAME = {
    "plain": ({}, {}),
    "payload": ({}, {"payload_mass": 0.1, "payload_inertia": 1e-4}),
    "payload mass only": ({}, {"payload_mass": 0.0}),
    "modal damping": ({"modal_ratios": [0.01, 0.02]}, {}),
    "Kelvin-Voigt damping": ({"kelvin_voigt": 1.5e-3}, {}),
    "gravity": ({}, {"gravity": 9.81}),
    "foreshortening": ({}, {"foreshortening": True}),
    "foreshortening off": ({}, {"foreshortening": False}),
    "second moment by default": ({"second_moment": None}, {}),
    "everything": ({"kelvin_voigt": 2e-3}, {"payload_mass": 0.2, "payload_inertia": 2e-4, "gravity": 9.81,
                                            "foreshortening": True}),
}


@pytest.mark.parametrize("extra,arm", SAME.values(), ids=list(SAME))
def test_both_forms_give_the_same_arm(tmp_path, extra, arm):
    link = {k: v for k, v in (TABLE1 | extra).items() if v is not None}
    one = _quiet_load(_write(tmp_path, beam_text(link, arm), "beam.toml"), 2)
    other = _quiet_load(_write(tmp_path, link_text([link], arm), "link.toml"), 2)
    assert one == other
    assert json.dumps(one.as_dict()) == json.dumps(other.as_dict())
    assert one.digest() == other.digest() and one.units() == other.units()
    assert one.features() == other.features()
    # the content, checked against what the file says
    want = dict(link, modes=2)
    if "second_moment" not in link:
        want["second_moment"] = 0.019 * 0.0032**3 / 12
    assert one.as_dict()["links"][0] == want  # exact: the file's float reprs are read back exactly
    assert {k: v for k, v in one.as_dict().items() if k != "links"} == {k: v for k, v in arm.items()
                                                                         if v is not False}


def test_a_rigid_link_in_both_forms(tmp_path):
    one = _quiet_load(_write(tmp_path, beam_text(TABLE1, {"payload_mass": 0.1}), "beam.toml"), 0)
    other = _quiet_load(_write(tmp_path, link_text([TABLE1 | {"modes": 0}], {"payload_mass": 0.1}), "link.toml"))
    assert one == other and json.dumps(one.as_dict()) == json.dumps(other.as_dict())
    assert one.features() == ArmFeatures(modes=(0,), payload_mass=True)


def test_without_a_mode_count_the_modes_stay_open(tmp_path):
    arm = _quiet_load(_write(tmp_path, beam_text(TABLE1, {})))
    assert arm.modes == (None,) and "modes" not in arm.as_dict()["links"][0]
    with pytest.raises(ParameterError, match="with_modes"):
        arm.features()
    assert arm.with_modes(3).modes == (3,)
    assert arm.with_modes(3) == _quiet_load(_write(tmp_path, link_text([TABLE1 | {"modes": 3}], {}), "l.toml"))


def test_the_default_is_table1():
    arm = load_arm()
    assert arm == ArmSpec((LinkSpec(**TABLE1),))
    assert arm.n_links == 1 and arm.as_dict() == {"links": [TABLE1]}


def test_a_chain_with_every_per_link_feature(tmp_path):
    links = [TABLE1 | {"modes": 2, "modal_ratios": [0.01, 0.02]},
             TABLE1 | {"length": 0.5, "hub_inertia": 2e-4, "joint_mass": 0.3, "kelvin_voigt": 1e-3},
             TABLE1 | {"length": 0.3, "hub_inertia": 1e-4, "joint_mass": 0.0, "modes": 0}]
    arm = _quiet_load(_write(tmp_path, link_text(links, {"payload_mass": 0.05})), 1)
    assert arm.modes == (2, 1, 0)
    assert arm.features() == ArmFeatures(modes=(2, 1, 0), joint_mass=(2, 3),
                                         damping=("modal", "kelvin_voigt", None), payload_mass=True)
    assert hash(arm.features()) == hash(arm.with_modes(7).features())  # modes were all set: unchanged
    supported(arm, "clamped-free", False)  # payload, joint masses, both dampings, a rigid link: every arm


# --- every bad input is one error naming the file and the key --------------------------------------------
T1 = beam_text(TABLE1, {})
L1 = link_text([TABLE1], {})
CHAIN = link_text([TABLE1, TABLE1 | {"joint_mass": 0.5}], {})
BAD = [
    # (what, text, n_modes, words in the message after "FILE: ")
    ("malformed TOML", T1.replace("[hub]", "[hub"), None, "malformed TOML"),
    ("unknown table", T1 + "[gearbox]\nx = 1\n", None, "unknown table [gearbox]"),
    ("missing table", T1.split("[hub]")[0], None, "missing table [hub]"),
    ("table not a table", "beam = 3\n[hub]\ninertia = 1e-4\n", None, "[beam] must be a table"),
    ("unknown key", T1.replace("length =", "lenght ="), None, "unknown parameter 'beam.lenght'"),
    ("missing key", T1.replace("density = 2710.0\n", ""), None, "missing parameter 'beam.density'"),
    ("missing hub inertia", T1.replace("inertia = 0.00058598\n", ""), None, "missing parameter 'hub.inertia'"),
    ("not a number", T1.replace("width = 0.0032", 'width = "thin"'), None, "'beam.width' must be a number"),
    ("nan", T1.replace("density = 2710.0", "density = nan"), None, "'beam.density' must be finite"),
    ("negative", T1.replace("length = 0.9", "length = -0.9"), None, "'beam.length' must be positive"),
    ("outside the box", T1.replace("length = 0.9", "length = 1e200"), None, "'beam.length' = 1e+200 m is outside"),
    ("derived magnitude", T1.replace("length = 0.9", "length = 1e-25"), None, "rho*A*L^3"),
    ("hub is a clamp", T1.replace("inertia = 0.00058598", "inertia = 1e13"), None, "'hub.inertia'"),
    ("negative payload", T1 + "[payload]\nmass = -0.1\n", None, "'payload.mass' must not be negative"),
    ("unknown payload key", T1 + "[payload]\nmas = 0.1\n", None, "unknown parameter 'payload.mas'"),
    ("gravity without g", T1 + "[gravity]\n", None, "missing parameter 'gravity.g'"),
    ("zero gravity", T1 + "[gravity]\ng = 0.0\n", None, "'gravity.g' must be positive"),
    ("foreshortening not a bool", T1 + "[options]\nforeshortening = 1\n", None,
     "'options.foreshortening' must be true or false"),
    ("two kinds of damping", T1 + "[damping]\nmodal_ratios = [0.01]\nkelvin_voigt = 1e-3\n", None,
     "'damping.modal_ratios' and 'damping.kelvin_voigt' exclude each other"),
    ("empty ratios", T1 + "[damping]\nmodal_ratios = []\n", None, "'damping.modal_ratios' must not be empty"),
    ("ratios not a list", T1 + "[damping]\nmodal_ratios = 0.01\n", None, "'damping.modal_ratios' must be a list"),
    ("ratio count", T1 + "[damping]\nmodal_ratios = [0.01]\n", 2,
     "parameter 'damping.modal_ratios' has 1 entries, the link has 2 mode(s): give exactly one ratio per mode"),
    ("Kelvin-Voigt on a rigid beam", T1 + "[damping]\nkelvin_voigt = 1e-3\n", 0,
     "'damping.kelvin_voigt' is given for a rigid link"),
    ("not UTF-8", b"[beam]\nlength = 0.9 # \xff\n", None, "cannot read the parameter file"),
    # the [[link]] form
    ("[beam] with [[link]]", "[beam]\nlength = 0.9\n" + CHAIN, None, "[beam] and [[link]] exclude each other"),
    ("[hub] with [[link]]", CHAIN + "[hub]\ninertia = 1e-4\n", None,
     "[hub] and [[link]] exclude each other: give hub_inertia, hub_radius in each [[link]]"),
    ("[damping] with [[link]]", CHAIN + "[damping]\nkelvin_voigt = 1e-3\n", None,
     "[damping] and [[link]] exclude each other: give modal_ratios, kelvin_voigt in each [[link]]"),
    ("unknown table with [[link]]", CHAIN + "[gearbox]\nx = 1\n", None, "unknown table [gearbox]"),
    ("link not an array of tables", "link = 3\n", None, "'link' must be an array of tables"),
    ("no links", "link = []\n", None, "at least one link"),
    ("seven links", link_text([TABLE1] + [TABLE1 | {"joint_mass": 0.1}] * 6, {}), None,
     f"at most {MAX_LINKS} links, got 7"),
    ("unknown link key", CHAIN.replace("joint_mass", "joint_mas"), None, "unknown parameter 'link[2].joint_mas'"),
    ("missing link key", CHAIN.replace("density = 2710.0\n", "", 1), None, "missing parameter 'link[1].density'"),
    ("joint mass on link 1", link_text([TABLE1 | {"joint_mass": 0.1}], {}), None,
     "'link[1].joint_mass' is not allowed"),
    ("negative joint mass", CHAIN.replace("joint_mass = 0.5", "joint_mass = -0.5"), None,
     "'link[2].joint_mass' must not be negative"),
    ("modes out of range", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 13"), None,
     "'link[2].modes' must be between 0 and 12"),
    ("modes not an integer", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 1.5"), None,
     "'link[2].modes' must be an integer"),
    ("negative link length", CHAIN.replace("length = 0.9", "length = -0.9", 1), None,
     "'link[1].length' must be positive"),
    ("link nan", CHAIN.replace("density = 2710.0", "density = nan", 1), None, "'link[1].density' must be finite"),
    ("link derived magnitude", L1.replace("length = 0.9", "length = 1e-25"), None,
     "check the units of link[1].length"),
    ("link hub is a clamp", CHAIN.replace("hub_inertia = 0.00058598", "hub_inertia = 1e13", 1), None,
     "'link[1].hub_inertia' = 1e+13 kg m^2 is"),
    ("link ratios against the link's modes", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 2\n"
                                                           "modal_ratios = [0.01]"), None,
     "'link[2].modal_ratios' has 1 entries, the link has 2 mode(s)"),
    ("link ratios against the mode count", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodal_ratios = [0.01]"),
     2, "'link[2].modal_ratios' has 1 entries, the link has 2 mode(s)"),
    ("link with both dampings", L1 + "modal_ratios = [0.01]\nkelvin_voigt = 1e-3\n", None,
     "'link[1].modal_ratios' and 'link[1].kelvin_voigt' exclude each other"),
    ("Kelvin-Voigt on a rigid link", CHAIN.replace("joint_mass = 0.5", "joint_mass = 0.5\nmodes = 0\n"
                                                   "kelvin_voigt = 1e-3"), None,
     "'link[2].kelvin_voigt' is given for a rigid link"),
    ("link gravity without g", CHAIN + "[gravity]\n", None, "missing parameter 'gravity.g'"),
    ("link foreshortening not a bool", CHAIN + "[options]\nforeshortening = 1\n", None,
     "'options.foreshortening' must be true or false"),
    ("link negative payload inertia", CHAIN + "[payload]\ninertia = -1.0\n", None,
     "'payload.inertia' must not be negative"),
]


@pytest.mark.parametrize("what,text,n_modes,words", BAD, ids=[b[0] for b in BAD])
def test_every_bad_input_is_one_error_naming_file_and_key(tmp_path, what, text, n_modes, words):
    path = tmp_path / "bad.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        with pytest.raises(ParameterError) as err:
            load_arm(path, n_modes)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    assert words in message, message
    assert "\n" not in message


def test_a_missing_file_is_named(tmp_path):
    with pytest.raises(ParameterError, match=r"nowhere\.toml: parameter file not found"):
        load_arm(tmp_path / "nowhere.toml")


def test_a_mapping_is_validated_like_a_file():
    with pytest.raises(ParameterError, match=r"^mine: expected tables \[beam\] and \[hub\]"):
        arm_from_mapping([1, 2], "mine")
    with pytest.raises(ParameterError, match=r"^mine: unknown table \[tip_load\]"):
        arm_from_mapping({"beam": {}, "hub": {}, "tip_load": {}}, "mine")
    with pytest.raises(ParameterError, match=r"--modes"):
        arm_from_mapping({"link": [TABLE1]}, "mine", 13)


# --- warnings -----------------------------------------------------------------------------------------------
SLENDER = "more than a tenth of the length"


def _warnings_of(path, n_modes=None) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ParameterWarning)
        load_arm(path, n_modes)
    return [str(w.message) for w in caught]


def test_unit_warnings_name_file_and_key_in_both_forms(tmp_path):
    short = TABLE1 | {"length": 0.1}  # height 0.019 m > L/10
    beam = _write(tmp_path, beam_text(short, {}), "beam.toml")
    hits = [m for m in _warnings_of(beam, 1) if SLENDER in m]
    assert hits == [f"{beam}: 'beam.height' = 0.019 m is more than a tenth of the length 0.1 m: not a slender "
                    "beam, Euler-Bernoulli theory does not apply"]
    assert [m for m in _warnings_of(beam, 0) if SLENDER in m] == []  # a rigid link does not bend
    chain = _write(tmp_path, link_text([TABLE1, short | {"joint_mass": 0.1, "modes": 0}], {}), "chain.toml")
    assert [m for m in _warnings_of(chain) if SLENDER in m] == []
    flexible = _write(tmp_path, link_text([TABLE1, short | {"joint_mass": 0.1}], {}), "flex.toml")
    hits = [m for m in _warnings_of(flexible) if SLENDER in m]
    assert len(hits) == 1 and hits[0].startswith(f"{flexible}: 'link[2].height'"), hits
    grams = _write(tmp_path, link_text([TABLE1 | {"density": 2.71, "modes": 0}], {}), "grams.toml")
    assert any(m.startswith(f"{grams}: 'link[1].density'") and "g/cm^3" in m for m in _warnings_of(grams))


def test_the_paper_arm_gives_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ParameterWarning)
        load_arm(None, 2)


# --- the dataclasses validate themselves -------------------------------------------------------------------
def test_the_dataclasses_validate_on_construction():
    with pytest.raises(ParameterError, match="parameter 'length' must be positive"):
        LinkSpec(**TABLE1 | {"length": -1.0})
    with pytest.raises(ParameterError, match="parameter 'hub_inertia'.*clamp"):
        LinkSpec(**TABLE1 | {"hub_inertia": 1e13})
    with pytest.raises(ParameterError, match="'modal_ratios' has 1 entries, the link has 2"):
        LinkSpec(**TABLE1, modes=2, modal_ratios=(0.1,))
    with pytest.raises(ParameterError, match="at least one link"):
        ArmSpec(())
    with pytest.raises(ParameterError, match="'link\\[1\\].joint_mass' is not allowed"):
        ArmSpec((LinkSpec(**TABLE1, joint_mass=0.1),))
    with pytest.raises(ParameterError, match="'gravity.g' must be positive"):
        ArmSpec((LinkSpec(**TABLE1),), gravity=-9.81)
    with pytest.raises(ParameterError, match="must be a LinkSpec"):
        ArmSpec((TABLE1,))
    link = LinkSpec(**TABLE1 | {"youngs_modulus": 71_000_000_000}, modal_ratios=[0, 0.5])
    assert link.youngs_modulus == 71e9 and isinstance(link.youngs_modulus, float)
    assert link.modal_ratios == (0.0, 0.5)
    assert ArmSpec([link]).links == (link,)


def test_with_modes_names_the_link_whose_ratios_do_not_fit():
    arm = ArmSpec((LinkSpec(**TABLE1), LinkSpec(**TABLE1, joint_mass=0.1, modal_ratios=(0.1,))))
    assert arm.with_modes(1).modes == (1, 1)
    with pytest.raises(ParameterError, match=r"'link\[2\].modal_ratios' has 1 entries, the link has 2"):
        arm.with_modes(2)
    with pytest.raises(ParameterError, match="between 0 and 12"):
        arm.with_modes(13)


# --- supported: the one place that refuses what the derivation cannot do ----------------------------------
def test_supported_accepts_every_per_link_feature_on_every_arm():
    links = (LinkSpec(**TABLE1, modes=2, modal_ratios=(0.01, 0.02)),
             LinkSpec(**TABLE1, modes=1, joint_mass=0.2, kelvin_voigt=1e-3),
             LinkSpec(**TABLE1, modes=0, joint_mass=0.1))
    for family in ("clamped-free", "hub-exact", "clamped-loaded"):
        supported(ArmSpec(links, payload_mass=0.1, payload_inertia=1e-4), family, False)
    supported(ArmSpec(links, payload_mass=0.1, payload_inertia=1e-4), "clamped-free", True)  # a parametric chain
    supported(ArmSpec(links, payload_mass=0.1, gravity=9.81, foreshortening=True), "clamped-free", True)


@pytest.mark.parametrize("family,links", [("hub-exact", ()), ("clamped-free", ("clamped-loaded",))])
def test_supported_refuses_parametric_models_without_clamped_free_shapes(family, links):
    """A parametric model needs clamped-free shapes on every link (--shapes or a link's own shapes key)."""
    one = ArmSpec((LinkSpec(**TABLE1, modes=1, shapes=links[0] if links else None),))
    with pytest.raises(ParameterError, match="--parametric needs clamped-free shapes"):
        supported(one, family, True)


# --- through the command line: exit 2, one error line starting with the file's name -----------------------
def _cli(args, cwd: Path):
    cwd.mkdir(parents=True, exist_ok=True)
    old = os.getcwd()
    os.chdir(cwd)
    try:
        res = CliRunner().invoke(main, args)
    finally:
        os.chdir(old)
    return res, sorted(str(p.relative_to(cwd)) for p in cwd.rglob("*"))


CLI_BAD = [
    ("negative gravity on two links", CHAIN + "[gravity]\ng = -9.81\n[options]\nforeshortening = true\n",
     "gravity.g"),
    ("[damping] with [[link]]", CHAIN + "[damping]\nmodal_ratios = [0.01]\n", "give modal_ratios, kelvin_voigt"),
    ("ratio count in the [beam] form", T1 + "[damping]\nmodal_ratios = [0.01]\n", "'damping.modal_ratios' has 1"),
    ("Kelvin-Voigt and modal ratios on a link", CHAIN + "modal_ratios = [0.01, 0.01]\nkelvin_voigt = 1e-3\n",
     "'link[2].modal_ratios' and 'link[2].kelvin_voigt' exclude each other"),
]


@pytest.mark.parametrize("what,text,words", CLI_BAD, ids=[c[0] for c in CLI_BAD])
def test_the_command_line_reports_one_error_line(tmp_path, what, text, words):
    _write(tmp_path, text, "bad.toml")
    res, files = _cli(["derive", "--params", "bad.toml", "--modes", "2", "--name", "armx", "--out", "gen"], tmp_path)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and errors[0].startswith("error: bad.toml: ") and words in errors[0], res.output
    assert "Traceback" not in res.output and files == ["bad.toml"]


# --- one pipeline: what the chain pipeline lacked --------------------------------------------------------
def test_a_chain_link_with_kelvin_voigt_damping_is_derived(tmp_path):
    """Kelvin-Voigt damping on a link of a chain (refused by the chain pipeline before) gives D = c K on it."""
    import json

    kv = _write(tmp_path, link_text([TABLE1 | {"modes": 1}, TABLE1 | {"joint_mass": 0.5, "kelvin_voigt": 1e-3,
                                                                       "modes": 1}], {}), "kv.toml")
    res = api.derive_model(1, params=kv, name="kvarm", out_dir=tmp_path / "out")
    desc = json.loads((res.folder / "model.json").read_text())
    assert desc["features"]["damping"] == [None, "kelvin_voigt"]
    assert desc["constants"]["D_2_1_1"] == pytest.approx(1e-3 * desc["constants"]["K_2_1_1"], rel=1e-15)


# --- the schema lists every key ----------------------------------------------------------------------------
def test_the_schema_lists_every_field_once_with_unit_limit_and_meaning():
    assert [k.field for k in SCHEMA if k.scope == "link"] == [f for f in LinkSpec.__dataclass_fields__]
    assert [k.field for k in SCHEMA if k.scope == "arm"] == [f for f in ArmSpec.__dataclass_fields__ if f != "links"]
    assert set(LINK_FIELDS) | set(ARM_FIELDS) == {k.field for k in SCHEMA} and len(SCHEMA) == len({k.field for k in SCHEMA})
    for key in SCHEMA:
        assert key.limit in LIMITS and key.meaning and isinstance(key.unit, str)


def test_every_schema_key_is_read_in_both_forms(tmp_path):
    """A file with every key of each form parses (the schema and the parser agree)."""
    link = TABLE1 | {"modes": 2, "modal_ratios": [0.01, 0.01], "shapes": "clamped-loaded", "hub_radius": 0.02,
                     "viscous_friction": 0.01, "joint_stiffness": 5.0, "joint_damping": 0.01, "rotor_inertia": 1e-3,
                     "coulomb_friction": 0.02, "coulomb_smoothing": 0.01, "torque_constant": 0.05, "back_emf": 0.05,
                     "resistance": 2.0, "gear_ratio": 10.0}
    arm = {"payload_mass": 0.1, "payload_inertia": 1e-4, "gravity": 9.81, "foreshortening": True,
           "payload_offset": [0.01, 0.0]}
    one = _quiet_load(_write(tmp_path, beam_text(link, arm), "beam.toml"), 2)
    second = TABLE1 | {"joint_mass": 0.1, "kelvin_voigt": 1e-3, "locked": True, "angle": 0.3}
    chain = _quiet_load(_write(tmp_path, link_text([link, second], arm), "chain.toml"))
    assert one.links[0] == chain.links[0] and chain.links[1].kelvin_voigt == 1e-3
    assert {k for ln in chain.as_dict()["links"] for k in ln} == set(LINK_FIELDS)
    assert set(chain.as_dict()) - {"links"} == set(ARM_FIELDS)


# --- model names live in spec.names ------------------------------------------------------------------------
def test_model_names_are_validated_by_spec_names():
    assert api.validate_name is names.validate_name
    with pytest.raises(ParameterError, match="would shadow the Python module 'numpy'"):
        names.validate_name("numpy")


# --- property: random valid arms round-trip ----------------------------------------------------------------
def _pos(lo: float, hi: float):
    """Floats in [lo, hi]; with lo = 0, zero or at least 1e-6 (below 1e-60 is refused: limits.py)."""
    if lo == 0.0:
        return st.just(0.0) | st.floats(1e-6, hi)
    return st.floats(lo, hi)


@st.composite
def links_and_arm(draw):
    n = draw(st.integers(1, MAX_LINKS))
    links = []
    for i in range(n):
        link = {"length": draw(_pos(0.1, 2.0)), "width": draw(_pos(1e-3, 9e-3)), "height": draw(_pos(1e-2, 5e-2)),
                "youngs_modulus": draw(_pos(1e9, 3e11)), "density": draw(_pos(500.0, 2e4)),
                "hub_inertia": draw(_pos(1e-5, 1e-1))}
        if draw(st.booleans()):
            link["second_moment"] = link["height"] * link["width"] ** 3 / draw(_pos(12.0, 100.0))
        modes = draw(st.none() | st.integers(0, 12))
        if modes is not None:
            link["modes"] = modes
        if i > 0 and draw(st.booleans()):
            link["joint_mass"] = draw(_pos(0.0, 2.0))
        damping = draw(st.sampled_from([None, "modal", "kelvin_voigt"]))
        if damping == "modal" and modes:
            link["modal_ratios"] = draw(st.lists(_pos(0.0, 1.0), min_size=modes, max_size=modes))
        elif damping == "kelvin_voigt" and modes != 0:
            link["kelvin_voigt"] = draw(_pos(0.0, 0.1))
        links.append(link)
    arm = {}
    for field, strategy in (("payload_mass", _pos(0.0, 1.0)), ("payload_inertia", _pos(0.0, 1e-2)),
                            ("gravity", _pos(0.1, 30.0)), ("foreshortening", st.booleans())):
        if draw(st.booleans()):
            arm[field] = draw(strategy)
    return links, arm


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(links_and_arm())
def test_random_arms_round_trip_through_toml_and_as_dict(tmp_path, drawn):
    links, arm = drawn
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        spec = load_arm(_write(tmp_path, link_text(links, arm)))
        back = arm_from_dict(json.loads(json.dumps(spec.as_dict())))
        if len(links) == 1 and "modes" not in links[0] and "joint_mass" not in links[0]:
            assert load_arm(_write(tmp_path, beam_text(links[0], arm), "beam.toml")) == spec
    assert back == spec and back.as_dict() == spec.as_dict() and back.digest() == spec.digest()
    # what the file said, field by field
    assert spec.n_links == len(links)
    for link, got in zip(links, spec.links):
        for key, value in link.items():
            assert getattr(got, key) == (tuple(value) if isinstance(value, list) else value), key
    for field in ARM_FIELDS:
        assert getattr(spec, field) == arm.get(field, False if field == "foreshortening" else None), field
