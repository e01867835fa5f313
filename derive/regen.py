"""Regenerate a model from its own description: ``flmgen derive --from NAME/model.json``.

The generated files' headers carry this command, so a model can be rebuilt
from what its folder holds: the parameters, mode family, mode count and name
recorded in ``model.json`` (validated again like a parameter file).

A description whose ``content_hash`` does not match its content was edited or
damaged after flmgen wrote it. Its inputs are then checked against its
``input_hash`` (recomputed with the generator fingerprint it records): when they
match, they are the inputs the model was derived from, and it is derived again
from them with a notice; when they do not, the parameters, shapes or mode count
were changed and nothing records what they were, so the file is refused (a
changed model comes from a parameter file, ``--params``) unless *force* is given.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path

from flmgen.derive.description.chain import chain_input_hash
from flmgen.derive.description.single import content_hash, input_hash
from flmgen.derive.spec.chain_params import ChainParams, chain_from_dict
from flmgen.derive.spec.params import BeamParams, params_from_mapping
from flmgen.errors import ParameterError

#: model.json keys that hold the inputs of a derivation
INPUT_KEYS = ("name", "n_modes", "mode_family", "params")


def read_inputs(path: str | Path, force: bool = False, notice: Callable[[str], None] | None = None) -> dict:
    """The derivation inputs recorded in a model description file.

    Parameters
    ----------
    path : str or Path
        The ``model.json``.
    force : bool
        Accept a description whose content hash does not match and whose inputs do not match
        its input hash (edited parameters), with a notice, instead of refusing it.
    notice : callable, optional
        Receives the notice about a description whose content hash does not match (it names
        the file); default: a :class:`UserWarning`.

    Returns
    -------
    dict
        ``{"name", "n_modes", "family", "params" (BeamParams or ChainParams), "out_dir" (the folder
        above the model's), "parametric" (bool), "damaged" (bool: the content hash did not match)}``

    Raises
    ------
    ParameterError
        Missing or unreadable file, malformed JSON, missing keys or invalid parameters, or (without
        *force*) a content hash that does not match with inputs that do not match the input hash.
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
    missing = [k for k in INPUT_KEYS if k not in desc]
    if missing:
        raise ParameterError(f"--from: {p} lacks {', '.join(missing)} (not a flmgen model.json?)")
    raw = desc["params"]
    if not isinstance(raw, dict):
        raise ParameterError(f"--from: {p}: 'params' must be an object")
    if desc.get("kind") == "chain":  # every link's modes are recorded: --modes does not matter
        inputs = {"name": desc["name"], "n_modes": 1, "family": desc["mode_family"],
                  "params": chain_from_dict(raw, f"{p} (params)"), "parametric": False}
    else:
        inputs = {"name": desc["name"], "n_modes": desc["n_modes"], "family": desc["mode_family"],
                  "params": _beam_params(raw, p, desc["n_modes"]), "parametric": "parametric" in desc}
    inputs["out_dir"] = p.resolve().parent.parent
    inputs["damaged"] = _check_content(desc, inputs, p, force, notice)
    return inputs


def _beam_params(raw: dict, p: Path, n_modes: object) -> BeamParams:
    """The single-link parameters of a description, validated like a parameter file (with its mode count)."""
    fields = {f: raw.get(f) for f in BeamParams.__dataclass_fields__}
    mapping = {
        "beam": {k: fields[k] for k in ("length", "width", "height", "youngs_modulus", "density", "second_moment")
                 if fields[k] is not None},
        "hub": {"inertia": fields["hub_inertia"]} if fields["hub_inertia"] is not None else {},
    }
    # the optional tables, only when present
    optional = {"payload": {"mass": "payload_mass", "inertia": "payload_inertia"},
                "damping": {"modal_ratios": "damping_ratios", "kelvin_voigt": "kelvin_voigt"},
                "gravity": {"g": "gravity"}, "options": {"foreshortening": "foreshortening"}}
    for table, keys in optional.items():
        section = {key: raw[field] for key, field in keys.items() if field in raw}
        if section:
            mapping[table] = section
    return params_from_mapping(mapping, f"{p} (params)", n_modes if type(n_modes) is int else None)


def _recorded_inputs_hash(desc: dict, inputs: dict) -> str | None:
    """The input hash of the inputs read from *desc*, under the generator fingerprint it records."""
    generator = desc.get("generator")
    fingerprint = generator.get("fingerprint") if isinstance(generator, dict) else None
    if not isinstance(fingerprint, str):
        return None
    params = inputs["params"]
    if isinstance(params, ChainParams):
        return chain_input_hash(params, inputs["family"], fingerprint)
    return input_hash(params, inputs["family"], inputs["n_modes"], fingerprint, inputs["parametric"])


def _check_content(desc: dict, inputs: dict, p: Path, force: bool, notice: Callable[[str], None] | None) -> bool:
    """Whether the content hash of *desc* does not match (then notify, or refuse: module docstring)."""
    if "content_hash" not in desc:
        problem = "it has no content hash"
    elif desc["content_hash"] != content_hash(desc):
        problem = "its content hash does not match (the file was edited or damaged)"
    else:
        return False
    trusted = _recorded_inputs_hash(desc, inputs) == desc.get("input_hash")
    if trusted:
        message = (f"{p}: {problem}: it is derived again from the parameters it holds, which match its input hash "
                   "(they are the ones it was derived from)")
    elif not force:
        raise ParameterError(f"--from: {p}: {problem}, and its parameters, shapes or mode count do not match its "
                             "input hash: they are not the ones it was derived from; derive a changed model from a "
                             "parameter file (--params), or add --force to derive from what the file now holds")
    else:
        message = (f"{p}: {problem}, and its parameters, shapes or mode count are not the ones it was derived from "
                   "(they do not match its input hash): derived again from what it now holds (--force)")
    if notice is None:
        warnings.warn(message, UserWarning, stacklevel=3)
    else:
        notice(message)
    return True


def regenerate_command(desc: dict) -> str:
    """The header's "Regenerate instead" line: a command that runs as written from the folder above NAME/."""
    return f"flmgen derive --from {desc['name']}/model.json   (run in the folder that holds {desc['name']}/)"
