"""Regenerate a model from its own description: ``flmgen derive --from NAME/model.json``.

The generated files' headers carry this command, so a model can be rebuilt
from what its folder holds: the parameters, mode family, mode count and name
recorded in ``model.json`` (validated again like a parameter file).
"""

from __future__ import annotations

import json
from pathlib import Path

from flmgen.derive.params import BeamParams, params_from_mapping
from flmgen.errors import ParameterError

#: model.json keys that hold the inputs of a derivation
INPUT_KEYS = ("name", "n_modes", "mode_family", "params")


def read_inputs(path: str | Path) -> dict:
    """The derivation inputs recorded in a model description file.

    Returns
    -------
    dict
        ``{"name", "n_modes", "family", "params" (BeamParams), "out_dir" (the folder above the model's),
        "parametric" (bool)}``

    Raises
    ------
    ParameterError
        Missing or unreadable file, malformed JSON, missing keys or invalid parameters.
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
        from flmgen.derive.chain_params import chain_from_dict

        return {"name": desc["name"], "n_modes": 1, "family": desc["mode_family"],
                "params": chain_from_dict(raw, f"{p} (params)"), "out_dir": p.resolve().parent.parent, "parametric": False}
    fields = {f: raw.get(f) for f in BeamParams.__dataclass_fields__}
    mapping = {
        "beam": {k: fields[k] for k in ("length", "width", "height", "youngs_modulus", "density", "second_moment")
                 if fields[k] is not None},
        "hub": {"inertia": fields["hub_inertia"]} if fields["hub_inertia"] is not None else {},
    }
    # the optional tables (issue 10), only when present
    optional = {"payload": {"mass": "payload_mass", "inertia": "payload_inertia"},
                "damping": {"modal_ratios": "damping_ratios", "kelvin_voigt": "kelvin_voigt"},
                "gravity": {"g": "gravity"}, "options": {"foreshortening": "foreshortening"}}
    for table, keys in optional.items():
        section = {key: raw[field] for key, field in keys.items() if field in raw}
        if section:
            mapping[table] = section
    params = params_from_mapping(mapping, f"{p} (params)")
    return {"name": desc["name"], "n_modes": desc["n_modes"], "family": desc["mode_family"], "params": params,
            "out_dir": p.resolve().parent.parent, "parametric": "parametric" in desc}


def regenerate_command(desc: dict) -> str:
    """The header's "Regenerate instead" line: a command that runs as written from the folder above NAME/."""
    return f"flmgen derive --from {desc['name']}/model.json   (run in the folder that holds {desc['name']}/)"
