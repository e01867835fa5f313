"""Regenerate a model from its own description: ``flmgen derive --from NAME/model.json``.

The generated files' headers carry this command, so a model can be rebuilt from what its folder
holds: the arm, mode family, name and parametric flag recorded in ``model.json`` (the arm validated
again like a parameter file, :func:`flmgen.derive.spec.parse.arm_from_dict`).

A description whose ``content_hash`` does not match its content was edited or damaged after
flmgen wrote it. Its inputs are then checked against its ``input_hash`` (recomputed with the
generator fingerprint it records): when they match, they are the inputs the model was derived
from, and it is derived again from them with a notice; when they do not, the arm, shapes or mode
counts were changed and nothing records what they were, so the file is refused (a changed model
comes from a parameter file, ``--params``) unless *force* is given.

A description of format 1 (written by an older flmgen, before every arm had one description)
needs re-deriving from the parameters it records: they are read (single link or chain) and the
model is derived again with a notice; a format-1 file whose parameters cannot be read, or whose
content hash does not match (its input hash cannot be checked), is refused, the latter unless
*force* is given.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

from flmgen.derive.description.build import input_hash
from flmgen.derive.description.schema import FORMAT_VERSION, content_hash
from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.limits import SHAPE_FAMILIES, ParameterWarning
from flmgen.derive.spec.parse import arm_from_dict
from flmgen.derive.spec.support import supported
from flmgen.errors import ParameterError

#: model.json keys that hold the inputs of a derivation (format 2)
INPUT_KEYS = ("name", "mode_family", "arm")
#: the keys of a format-1 description that held them
FORMAT1_KEYS = ("name", "mode_family", "params")
#: format-1 single-link parameter -> (where in the arm, key)
_FORMAT1_BEAM = {"length": "link", "width": "link", "height": "link", "youngs_modulus": "link", "density": "link",
                 "second_moment": "link", "hub_inertia": "link", "kelvin_voigt": "link", "damping_ratios": "link",
                 "payload_mass": "arm", "payload_inertia": "arm", "gravity": "arm", "foreshortening": "arm"}


def read_inputs(path: str | Path, force: bool = False, notice: Callable[[str], None] | None = None) -> dict:
    """The derivation inputs recorded in a model description file.

    Parameters
    ----------
    path : str or Path
        The ``model.json``.
    force : bool
        Accept a description whose content hash does not match and whose inputs cannot be shown
        to be the ones it was derived from, with a notice, instead of refusing it.
    notice : callable, optional
        Receives the notices (a damaged description, a format-1 description derived again; each
        names the file); default: a :class:`UserWarning`.

    Returns
    -------
    dict
        ``{"name", "arm" (ArmSpec, modes set), "family", "parametric" (bool), "out_dir" (the folder
        above the model's), "damaged" (bool: the content hash did not match), "format" (int)}``

    Raises
    ------
    ParameterError
        Missing or unreadable file, malformed JSON, missing keys or an invalid arm, an unknown format,
        what :func:`flmgen.derive.spec.support.supported` refuses, or (without *force*) a content hash
        that does not match with inputs that cannot be trusted.
    """
    p = Path(path)
    try:
        desc = json.loads(p.read_text())
    except FileNotFoundError:
        raise ParameterError(f"--from: {p} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"--from: cannot read {p}: {exc}") from None
    except ValueError as exc:
        raise ParameterError(f"--from: {p} is not valid JSON: {exc}") from None
    if not isinstance(desc, dict):
        raise ParameterError(f"--from: {p} is not a model description (expected a JSON object)")
    fmt = desc.get("format")
    if fmt == 1:
        inputs = _format1_inputs(desc, p)
    elif fmt == FORMAT_VERSION:
        missing = [k for k in INPUT_KEYS if k not in desc]
        if missing:
            raise ParameterError(f"--from: {p} lacks {', '.join(missing)} (not a flmgen model.json?)")
        inputs = {"name": desc["name"], "arm": _arm(desc["arm"], p, "arm"), "family": desc["mode_family"],
                  "parametric": "parametric" in desc}
    else:
        raise ParameterError(f"--from: {p} has format {fmt!r}, not a model description this flmgen reads "
                             f"(formats 1 and {FORMAT_VERSION})")
    if not isinstance(inputs["name"], str) or inputs["family"] not in SHAPE_FAMILIES:
        raise ParameterError(f"--from: {p}: 'name' must be a model name and 'mode_family' a mode family")
    try:
        supported(inputs["arm"], inputs["family"], inputs["parametric"])
    except ParameterError as exc:
        raise ParameterError(f"--from: {p}: {exc}") from None
    inputs["out_dir"] = p.resolve().parent.parent
    inputs["format"] = fmt
    inputs["damaged"] = _check_content(desc, inputs, p, force, notice)
    if fmt == 1:
        _notify(notice, f"{p} is a format-1 model.json (written by an older flmgen): it needs re-deriving, and is "
                        "derived again from the parameters it records")
    return inputs


def _arm(raw: object, p: Path, key: str) -> ArmSpec:
    """The arm of a description, validated like a parameter file (unit warnings are not repeated)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        try:
            arm = arm_from_dict(raw, f"{p} ({key})")
        except ParameterError as exc:
            raise ParameterError(str(exc)) from None
    if any(m is None for m in arm.modes):
        raise ParameterError(f"--from: {p} ({key}): every link must record its modes")
    return arm


def _format1_inputs(desc: dict, p: Path) -> dict:
    """The inputs of a format-1 description: its parameters as an arm (a chain's ``links`` with
    ``damping_ratios``; a single link's flat parameters and ``n_modes``)."""
    missing = [k for k in FORMAT1_KEYS if k not in desc]
    raw = desc.get("params")
    if missing or not isinstance(raw, dict):
        raise ParameterError(f"--from: {p} is a format-1 model.json (an older flmgen) whose parameters cannot be "
                             f"read ({', '.join(missing) or 'params'} missing or malformed): derive the model again "
                             "from a parameter file (--params)")
    if desc.get("kind") == "chain":
        links = raw.get("links")
        arm = {k: v for k, v in raw.items() if k != "links"}
        arm["links"] = [{("modal_ratios" if k == "damping_ratios" else k): v for k, v in link.items()}
                        if isinstance(link, dict) else link for link in links] if isinstance(links, list) else links
    else:
        unknown = sorted(set(raw) - set(_FORMAT1_BEAM))
        if unknown:
            raise ParameterError(f"--from: {p} is a format-1 model.json whose parameter {unknown[0]!r} cannot be read: "
                                 "derive the model again from a parameter file (--params)")
        link = {("modal_ratios" if k == "damping_ratios" else k): v for k, v in raw.items()
                if _FORMAT1_BEAM[k] == "link"}
        link["modes"] = desc.get("n_modes")
        arm = {k: v for k, v in raw.items() if _FORMAT1_BEAM[k] == "arm" and v is not False}
        arm["links"] = [link]
    return {"name": desc["name"], "arm": _arm(arm, p, "params"), "family": desc["mode_family"],
            "parametric": "parametric" in desc}


def _recorded_inputs_hash(desc: dict, inputs: dict) -> str | None:
    """The input hash of the inputs read from *desc*, under the generator fingerprint it records."""
    generator = desc.get("generator")
    fingerprint = generator.get("fingerprint") if isinstance(generator, dict) else None
    if not isinstance(fingerprint, str):
        return None
    return input_hash(inputs["arm"], inputs["family"], inputs["parametric"], fingerprint)


def _notify(notice: Callable[[str], None] | None, message: str, stacklevel: int = 3) -> None:
    """*message* to *notice*, or a UserWarning pointing at the caller of :func:`read_inputs`."""
    if notice is None:
        warnings.warn(message, UserWarning, stacklevel=stacklevel + 1)
    else:
        notice(message)


def _check_content(desc: dict, inputs: dict, p: Path, force: bool, notice: Callable[[str], None] | None) -> bool:
    """Whether the content hash of *desc* does not match (then notify, or refuse: module docstring)."""
    if "content_hash" not in desc:
        problem = "it has no content hash"
    elif desc["content_hash"] != content_hash(desc):
        problem = "its content hash does not match (the file was edited or damaged)"
    else:
        return False
    trusted = inputs["format"] == FORMAT_VERSION and _recorded_inputs_hash(desc, inputs) == desc.get("input_hash")
    if trusted:
        message = (f"{p}: {problem}: it is derived again from the parameters it holds, which match its input hash "
                   "(they are the ones it was derived from)")
    elif not force:
        raise ParameterError(f"--from: {p}: {problem}, and its parameters, shapes or mode counts do not match its "
                             "input hash: they are not the ones it was derived from; derive a changed model from a "
                             "parameter file (--params), or add --force to derive from what the file now holds")
    else:
        message = (f"{p}: {problem}, and its parameters, shapes or mode counts are not the ones it was derived from "
                   "(they do not match its input hash): derived again from what it now holds (--force)")
    _notify(notice, message, stacklevel=4)
    return True


def regenerate_command(desc: dict) -> str:
    """The header's "Regenerate instead" line: a command that runs as written from the folder above NAME/."""
    return f"flmgen derive --from {desc['name']}/model.json   (run in the folder that holds {desc['name']}/)"
