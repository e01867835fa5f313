"""SDRE weights ``Q(z) = diag(q0 + q2 z^2)`` and ``R`` from a TOML file and command-line overrides.

The defaults are the paper's Section 6.1 (:func:`flmgen.control.design.paper_weights`):
``q0 = 1`` for every state, ``q2 = 10`` for the angles and rates, ``100`` for
the modal displacements, ``R = 2``, evaluated on the tracking error. A file
(``flmgen simulate --weights FILE``) overrides any of them::

    [weights]
    r = 0.5                      # R, 1/(N m)^2, > 0 (or a list, one per joint torque: R = diag(r))
    on = "error"                 # or "state": what z is
    q0 = [1, 1, 1, 1, 1, 1]      # one value per state, in the model's state order, > 0
    q2 = {delta1 = 400.0}        # or per state by name (the others keep their default), >= 0

Every value is checked (finite, ``q0 > 0``, ``q2 >= 0``, ``r > 0``, a list
has one entry per state, names are the model's states); a bad one raises
:class:`flmgen.errors.ParameterError` naming the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from flmgen.control.design import WEIGHT_ON, Weights
from flmgen.errors import ParameterError

KEYS = ("r", "on", "q0", "q2")


def _number(value, where: str, positive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{where} must be finite, got {value!r}")
    if positive and not v > 0:
        raise ParameterError(f"{where} must be > 0, got {value!r}")
    if not positive and v < 0:
        raise ParameterError(f"{where} must be >= 0, got {value!r}")
    return v


def _vector(value, default: np.ndarray, names: Sequence[str], where: str, positive: bool) -> np.ndarray:
    out = default.copy()
    if isinstance(value, Mapping):
        for name, v in value.items():
            if name not in names:
                raise ParameterError(f"{where}.{name}: not a state of the model (states: {', '.join(names)})")
            out[list(names).index(name)] = _number(v, f"{where}.{name}", positive)
        return out
    if isinstance(value, (list, tuple)):
        if len(value) != len(names):
            raise ParameterError(f"{where} needs {len(names)} values, one per state ({', '.join(names)}); "
                                 f"got {len(value)}")
        return np.array([_number(v, f"{where}[{i}] ({names[i]})", positive) for i, v in enumerate(value)])
    raise ParameterError(f"{where} must be a list of {len(names)} numbers or a table of state = value, got {value!r}")


def weights_from_mapping(doc: Mapping, state_names: Sequence[str], base: Weights, source: str = "weights") -> Weights:
    """:class:`flmgen.control.sdre.Weights` from a mapping with any of the keys ``r, on, q0, q2``.

    Parameters
    ----------
    doc : mapping
        ``{"r": float, "on": "error" | "state", "q0": list | {state: value}, "q2": ...}``.
    state_names : sequence of str, length n_states
        The model's state names (order of the lists, names of the tables).
    base : Weights
        What the missing keys keep (e.g. Section 6.1's, :func:`flmgen.control.design.paper_weights`).
    source : str
        Prefix of the error messages (e.g. ``"weights.toml: [weights]"``).

    Raises
    ------
    ParameterError
        An unknown key or a value that is not valid, named in the message.
    """
    names = tuple(state_names)
    if len(base.base) != len(names):
        raise ParameterError(f"{source}: the weights have {len(base.base)} states, the model {len(names)}")
    unknown = sorted(set(doc) - set(KEYS))
    if unknown:
        raise ParameterError(f"{source}: unknown key(s) {', '.join(unknown)}; use {', '.join(KEYS)}")
    if "r" in doc and isinstance(doc["r"], (list, tuple)):  # one R per joint torque: R = diag(r)
        if not doc["r"]:
            raise ParameterError(f"{source}.r must be a number or a non-empty list (one per input)")
        r = tuple(_number(v, f"{source}.r[{i}]", positive=True) for i, v in enumerate(doc["r"]))
    else:
        r = _number(doc["r"], f"{source}.r", positive=True) if "r" in doc else base.r
    on = doc.get("on", base.on)
    if on not in WEIGHT_ON:
        raise ParameterError(f"{source}.on must be one of {', '.join(WEIGHT_ON)}, got {on!r}")
    q0 = _vector(doc["q0"], np.asarray(base.base, float), names, f"{source}.q0", True) if "q0" in doc \
        else np.asarray(base.base, float)
    q2 = _vector(doc["q2"], np.asarray(base.gain, float), names, f"{source}.q2", False) if "q2" in doc \
        else np.asarray(base.gain, float)
    return Weights(base=q0, gain=q2, r=r, on=on)


def load_weights(path: str | Path, state_names: Sequence[str], base: Weights) -> Weights:
    """Read the ``[weights]`` table of the TOML file *path* (see the module docstring).

    Raises
    ------
    ParameterError
        Unreadable file, TOML syntax error, no ``[weights]`` table, other
        top-level keys, or an invalid value.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ParameterError(f"cannot read the weights file {path}: {exc.strerror or exc}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from exc
    if "weights" not in doc or not isinstance(doc["weights"], Mapping):
        raise ParameterError(f"{path}: no [weights] table (keys {', '.join(KEYS)})")
    extra = sorted(set(doc) - {"weights"})
    if extra:
        raise ParameterError(f"{path}: unknown top-level key(s) {', '.join(extra)}; only [weights] is read")
    return weights_from_mapping(doc["weights"], state_names, base, source=f"{path}: weights")


def parse_vector_option(text: str, option: str) -> list | dict:
    """A command-line vector: ``"1,1,100,1,100,1"`` (one per state) or ``"theta=5,delta1=400"``."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ParameterError(f"{option}: empty value")
    if all("=" in s for s in items):
        out = {}
        for s in items:
            k, v = (p.strip() for p in s.split("=", 1))
            out[k] = _parse_float(v, f"{option} {k}")
        return out
    if any("=" in s for s in items):
        raise ParameterError(f"{option}: give either one number per state or name=value pairs, not both")
    return [_parse_float(s, option) for s in items]


def _parse_float(s: str, where: str) -> float:
    try:
        return float(s)
    except ValueError:
        raise ParameterError(f"{where}: {s!r} is not a number") from None


def weights_to_dict(w: Weights, state_names: Sequence[str]) -> dict:
    """JSON-ready ``{"r", "on", "q0": {state: v}, "q2": {state: v}}``."""
    return {"r": float(w.r) if isinstance(w.r, float) else [float(v) for v in w.r], "on": w.on,
            "q0": {n: float(v) for n, v in zip(state_names, w.base)},
            "q2": {n: float(v) for n, v in zip(state_names, w.gain)}}
