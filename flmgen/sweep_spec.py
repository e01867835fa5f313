"""Sweep specs (:mod:`flmgen.sweep`): validation in one place, and the deterministic samples.

Spec
----
::

    [model]
    path = "flm2p"            # a model folder (relative to the spec file) or a model name (flmgen.model search)
    [scenario]
    case = "kf-full"          # sdre | kf-hub | kf-full
    duration = 2.0            # s, 0 < duration <= 60
    reference = 1.5707963267948966  # rad, |reference| <= 100
    [sampling]
    samples = 200             # 1 .. 1_000_000; with grids a multiple of the grid size (default: the grid size)
    seed = 1                  # 0 <= seed < 2**63
    noise_seed = 0            # optional: the same noise for every sample; default one noise seed per sample
    rank_by = "settling_time" # optional: the metric that picks the worst and median samples
    [parameters.youngs_modulus]
    distribution = "normal"   # mean, std or rel_std, optional lower / upper (truncation; default mean -+ 8 std)
    mean = 71e9
    rel_std = 0.05
    [parameters.payload_mass]
    distribution = "uniform"  # low, high; or nominal, rel (nominal * (1 -/+ rel))
    low = 0.0
    high = 0.5
    [parameters.length]
    distribution = "grid"     # values = [...]; or low, high, count (evenly spaced)
    values = [0.8, 0.9]

Parameter names are derive/params.py's scalar fields (:data:`PARAMETER_NAMES`).
Every value a distribution can produce must be valid for the parameter (> 0,
or >= 0 for the payload and Kelvin-Voigt entries): a normal distribution that
reaches beyond needs a ``lower`` bound.

Determinism
-----------
Sample ``i``'s parameters and noise seed depend only on ``(seed, i)``:
the random parameters are the inverse CDFs of
``default_rng(SeedSequence(seed, spawn_key=(i, 0))).random(n)`` in the spec's
order; the noise seed is a 63-bit word of ``SeedSequence(seed, spawn_key=(i, 1))``
(or ``noise_seed``); with grids, sample ``i`` takes grid point ``i mod G``
(the product of the grid axes in spec order, the last axis fastest). So the
table does not depend on the chunking or the number of workers, and raising
``samples`` on a rerun keeps the samples already computed.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import numbers
import os
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import ParameterError

#: scalar model parameters a sweep may vary (derive/params.py names)
PARAMETER_NAMES = ("length", "width", "height", "youngs_modulus", "density", "second_moment", "hub_inertia",
                   "payload_mass", "payload_inertia", "kelvin_voigt", "gravity")
#: parameters that may be 0 (the others must be > 0)
NONNEGATIVE = ("payload_mass", "payload_inertia", "kelvin_voigt")
CASES = ("sdre", "kf-hub", "kf-full")
DISTRIBUTIONS = ("normal", "uniform", "grid")
MAX_SAMPLES = 1_000_000
MAX_DURATION_S = 60.0
MAX_REFERENCE_RAD = 100.0
MAX_SEED = 2**63 - 1
#: format of sweep.json and the chunk files (part of the spec hash)
FORMAT = 1

_SECTIONS = {"model": ("path",), "scenario": ("case", "duration", "reference"),
             "sampling": ("samples", "seed", "noise_seed", "rank_by"), "parameters": None}
_DIST_KEYS = {"normal": ("distribution", "mean", "std", "rel_std", "lower", "upper"),
              "uniform": ("distribution", "low", "high", "nominal", "rel"),
              "grid": ("distribution", "values", "low", "high", "count")}


@dataclass(frozen=True)
class Parameter:
    """One varied parameter.

    Attributes
    ----------
    name : str
        A :data:`PARAMETER_NAMES` entry.
    kind : {"normal", "uniform", "grid"}
    mean, std : float
        Normal distribution (SI units of the parameter).
    low, high : float
        Uniform support, or the truncation bounds of a normal (mean -+ 8 std when not given).
    values : tuple of float
        Grid values.
    """

    name: str
    kind: str
    mean: float = 0.0
    std: float = 0.0
    low: float = -math.inf
    high: float = math.inf
    values: tuple[float, ...] = ()

    def value(self, u: float) -> float:
        """The parameter at probability *u* in (0, 1) (inverse CDF; not for grids)."""
        from scipy.special import ndtr, ndtri

        if self.kind == "uniform":
            return float(self.low + u * (self.high - self.low))
        a = ndtr((self.low - self.mean) / self.std)
        b = ndtr((self.high - self.mean) / self.std)
        x = float(self.mean + self.std * ndtri(a + u * (b - a)))
        return min(max(x, self.low), self.high)

    def as_dict(self) -> dict:
        if self.kind == "grid":
            return {"name": self.name, "distribution": "grid", "values": list(self.values)}
        if self.kind == "uniform":
            return {"name": self.name, "distribution": "uniform", "low": self.low, "high": self.high}
        return {"name": self.name, "distribution": "normal", "mean": self.mean, "std": self.std,
                "lower": self.low, "upper": self.high}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (:func:`load_spec` / :func:`spec_from_mapping`).

    Attributes
    ----------
    model_dir : Path
        The model folder (absolute).
    model_id : str
        The model's ``content_hash`` from ``model.json`` (or a hash of that file).
    case : str
    duration, reference : float
        s, rad.
    samples, seed : int
    noise_seed : int or None
        None: one noise seed per sample.
    rank_by : str
    parameters : tuple of Parameter
        In spec order.
    """

    model_dir: Path
    model_id: str
    case: str
    duration: float
    reference: float
    samples: int
    seed: int
    noise_seed: int | None
    rank_by: str
    parameters: tuple[Parameter, ...]

    @property
    def grid(self) -> tuple[Parameter, ...]:
        return tuple(p for p in self.parameters if p.kind == "grid")

    @property
    def grid_size(self) -> int:
        return math.prod(len(p.values) for p in self.grid)

    def identity(self) -> dict:
        """Everything that fixes sample i's result (not the sample count, nor the model's location)."""
        return {"format": FORMAT, "model": self.model_id, "case": self.case, "duration": self.duration,
                "reference": self.reference, "seed": self.seed, "noise_seed": self.noise_seed,
                "parameters": [p.as_dict() for p in self.parameters]}

    @property
    def hash(self) -> str:
        """SHA-256 (20 hex digits) of :meth:`identity`: chunks of another hash are never reused."""
        text = json.dumps(self.identity(), sort_keys=True, allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def as_dict(self) -> dict:
        return {**self.identity(), "samples": self.samples, "rank_by": self.rank_by, "hash": self.hash,
                "model_dir": str(self.model_dir)}

    def run_options(self) -> dict:
        """Keyword arguments of ``ParamLoop.run`` shared by every sample."""
        return {"case": self.case, "duration": self.duration, "reference": self.reference}


def _real(key: str, value: object, *, low: float | None = None, high: float | None = None,
          strict_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(f"sweep spec: '{key}' must be a finite number, got {value!r}")
    v = float(value)
    if low is not None and (v < low or (strict_low and v == low)):
        raise ParameterError(f"sweep spec: '{key}' must be {'>' if strict_low else '>='} {low:g}, got {v:g}")
    if high is not None and v > high:
        raise ParameterError(f"sweep spec: '{key}' must be at most {high:g}, got {v:g}")
    return v


def _int(key: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= int(value) <= high:
        raise ParameterError(f"sweep spec: '{key}' must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def _table(key: str, value: object) -> dict:
    if not isinstance(value, dict):
        raise ParameterError(f"sweep spec: '{key}' must be a table ([{key}]), got {value!r}")
    return value


def _unknown(key: str, table: dict, allowed: Sequence[str]) -> None:
    extra = [k for k in table if k not in allowed]
    if extra:
        raise ParameterError(f"sweep spec: unknown key '{key}.{extra[0]}' (allowed in [{key}]: {', '.join(allowed)})")


def _parameter(name: str, table: object) -> Parameter:
    key = f"parameters.{name}"
    if name not in PARAMETER_NAMES:
        raise ParameterError(f"sweep spec: unknown parameter '{key}' (parameters: {', '.join(PARAMETER_NAMES)})")
    t = _table(key, table)
    kind = t.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise ParameterError(f"sweep spec: '{key}.distribution' must be one of {', '.join(DISTRIBUTIONS)}, "
                             f"got {kind!r}")
    _unknown(key, t, _DIST_KEYS[kind])
    floor = 0.0
    strict = name not in NONNEGATIVE
    what = "> 0" if strict else ">= 0"

    def need(k):
        if k not in t:
            raise ParameterError(f"sweep spec: '{key}' ({kind}) needs '{key}.{k}'")
        return t[k]

    def check_support(lo: float, lo_key: str) -> None:
        if lo < floor or (strict and lo == floor):
            raise ParameterError(f"sweep spec: '{key}' can take the value {lo:g} ({lo_key}); {name} must be {what}")

    if kind == "uniform":
        if "nominal" in t or "rel" in t:
            if "low" in t or "high" in t:
                raise ParameterError(f"sweep spec: '{key}' gives both low/high and nominal/rel; use one pair")
            nom = _real(f"{key}.nominal", need("nominal"))
            rel = _real(f"{key}.rel", need("rel"), low=0.0, high=1.0, strict_low=True)
            low, high = nom - abs(nom) * rel, nom + abs(nom) * rel
        else:
            low, high = _real(f"{key}.low", need("low")), _real(f"{key}.high", need("high"))
        if not low < high:
            raise ParameterError(f"sweep spec: '{key}' needs low < high, got low = {low:g}, high = {high:g}")
        check_support(low, f"{key}.low")
        return Parameter(name, "uniform", low=low, high=high)
    if kind == "normal":
        mean = _real(f"{key}.mean", need("mean"))
        if ("std" in t) == ("rel_std" in t):
            raise ParameterError(f"sweep spec: '{key}' (normal) needs exactly one of '{key}.std' and '{key}.rel_std'")
        std = (_real(f"{key}.std", t["std"], low=0.0, strict_low=True) if "std" in t
               else abs(mean) * _real(f"{key}.rel_std", t["rel_std"], low=0.0, high=10.0, strict_low=True))
        if std <= 0:
            raise ParameterError(f"sweep spec: '{key}' needs a positive standard deviation")
        # without a bound the normal is cut at 8 standard deviations (a 1e-15 tail), so no draw is infinite
        lo = _real(f"{key}.lower", t["lower"]) if "lower" in t else mean - 8 * std
        hi = _real(f"{key}.upper", t["upper"]) if "upper" in t else mean + 8 * std
        if not lo < hi:
            raise ParameterError(f"sweep spec: '{key}' needs lower < upper, got {lo:g}, {hi:g}")
        from scipy.special import ndtr

        if float(ndtr((hi - mean) / std) - ndtr((lo - mean) / std)) < 1e-9:
            raise ParameterError(f"sweep spec: '{key}': [lower, upper] = [{lo:g}, {hi:g}] holds almost none of the "
                                 f"normal distribution (mean {mean:g}, std {std:g})")
        if "lower" not in t and (lo < floor or (strict and lo == floor)):
            raise ParameterError(f"sweep spec: '{key}' (normal, mean {mean:g}, std {std:g}) reaches values "
                                 f"{'<= 0' if strict else '< 0'}; add '{key}.lower' (a truncation bound, "
                                 f"{name} must be {what})")
        check_support(lo, f"{key}.lower")
        return Parameter(name, "normal", mean=mean, std=std, low=lo, high=hi)
    if "values" in t:
        if "low" in t or "high" in t or "count" in t:
            raise ParameterError(f"sweep spec: '{key}' gives both values and low/high/count; use one")
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise ParameterError(f"sweep spec: '{key}.values' must be a non-empty list of numbers, got {vals!r}")
        values = tuple(_real(f"{key}.values", v) for v in vals)
    else:
        low, high = _real(f"{key}.low", need("low")), _real(f"{key}.high", need("high"))
        count = _int(f"{key}.count", need("count"), 1, MAX_SAMPLES)
        if count > 1 and not low < high:
            raise ParameterError(f"sweep spec: '{key}' needs low < high, got low = {low:g}, high = {high:g}")
        values = tuple(float(v) for v in np.linspace(low, high, count))
    if len(set(values)) != len(values):
        raise ParameterError(f"sweep spec: '{key}' lists a grid value twice")
    check_support(min(values), f"{key}.values")
    return Parameter(name, "grid", values=values)


def resolve_model(text: object, base: Path) -> Path:
    """The model folder named by the spec's ``model.path``: a folder (relative to *base*) or a model name."""
    if not isinstance(text, str) or not text.strip():
        raise ParameterError(f"sweep spec: 'model.path' must name a model folder or model name, got {text!r}")
    cands = [base / text] if not Path(text).is_absolute() else [Path(text)]
    if "/" not in text and os.sep not in text:
        from flmgen.model import search_dirs

        cands += [d / text for d in search_dirs()]
    for c in cands:
        if (c / "model.json").is_file():
            return c.resolve()
    raise ParameterError(f"sweep spec: 'model.path' = {text!r}: no model folder (with model.json) found; looked in "
                         f"{', '.join(str(c) for c in cands)} (make one with `flmgen derive --parametric --name NAME`)")


def _model_id(folder: Path) -> str:
    raw = (folder / "model.json").read_bytes()
    try:
        desc = json.loads(raw)
    except ValueError as exc:
        raise ParameterError(f"sweep spec: 'model.path': {folder / 'model.json'} is not valid JSON") from exc
    h = desc.get("content_hash") if isinstance(desc, dict) else None
    return str(h) if isinstance(h, str) and h else hashlib.sha256(raw).hexdigest()[:20]


def spec_from_mapping(data: dict, base: Path = Path(".")) -> SweepSpec:
    """Validate a parsed spec (the TOML structure, see the module docstring).

    Parameters
    ----------
    data : dict
    base : Path
        Folder a relative ``model.path`` is taken from (the spec file's folder).

    Raises
    ------
    ParameterError
        Naming the offending key: unknown keys and parameters, a bad
        distribution, bounds or sample count, a missing model.
    """
    _table("spec", data)
    _unknown("spec", data, tuple(_SECTIONS))
    for sec in ("model", "sampling", "parameters"):
        if sec not in data:
            raise ParameterError(f"sweep spec: missing table [{sec}]")
    for sec, keys in _SECTIONS.items():
        if sec in data:
            _table(sec, data[sec])
            if keys is not None:
                _unknown(sec, data[sec], keys)
    model = data["model"]
    if "path" not in model:
        raise ParameterError("sweep spec: missing 'model.path' (a model folder or name)")
    model_dir = resolve_model(model["path"], Path(base))
    sc = data.get("scenario", {})
    case = sc.get("case", "kf-full")
    if case not in CASES:
        raise ParameterError(f"sweep spec: 'scenario.case' must be one of {', '.join(CASES)}, got {case!r}")
    duration = _real("scenario.duration", sc.get("duration", 2.0), low=0.0, high=MAX_DURATION_S, strict_low=True)
    reference = _real("scenario.reference", sc.get("reference", math.pi / 2), low=-MAX_REFERENCE_RAD,
                      high=MAX_REFERENCE_RAD)
    params_t = data["parameters"]
    if not params_t:
        raise ParameterError("sweep spec: [parameters] is empty; vary at least one parameter")
    params = tuple(_parameter(name, t) for name, t in params_t.items())
    sm = data["sampling"]
    grid = math.prod(len(p.values) for p in params if p.kind == "grid")
    if grid > MAX_SAMPLES:
        raise ParameterError(f"sweep spec: the grid has {grid} points, more than {MAX_SAMPLES}")
    has_grid = any(p.kind == "grid" for p in params)
    if "samples" not in sm and not has_grid:
        raise ParameterError("sweep spec: missing 'sampling.samples' (the number of samples)")
    samples = _int("sampling.samples", sm.get("samples", grid), 1, MAX_SAMPLES)
    if has_grid and samples % grid:
        raise ParameterError(f"sweep spec: 'sampling.samples' = {samples} must be a multiple of the grid size {grid}")
    if "seed" not in sm:
        raise ParameterError("sweep spec: missing 'sampling.seed' (the seed of the parameter draws and noise)")
    seed = _int("sampling.seed", sm["seed"], 0, MAX_SEED)
    noise_seed = _int("sampling.noise_seed", sm["noise_seed"], 0, MAX_SEED) if "noise_seed" in sm else None
    rank_by = sm.get("rank_by", "settling_time")
    if not isinstance(rank_by, str) or not re.fullmatch(
            r"settling_time|overshoot|peak_torque|decay_max|decay_\d+|estimation_rms|care_failures", rank_by):
        raise ParameterError("sweep spec: 'sampling.rank_by' must be settling_time, overshoot, peak_torque, "
                             f"decay_max, decay_<k>, estimation_rms or care_failures, got {rank_by!r}")
    return SweepSpec(model_dir=model_dir, model_id=_model_id(model_dir), case=case, duration=duration,
                     reference=reference, samples=samples, seed=seed, noise_seed=noise_seed, rank_by=rank_by,
                     parameters=params)


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a TOML sweep spec (ParameterError naming the key on any problem)."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"cannot read sweep spec {path}: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"sweep spec {path} is not valid TOML: {exc}") from exc
    return spec_from_mapping(data, path.resolve().parent)


# --------------------------------------------------------------------------- sampling

def sample_params(spec: SweepSpec, i: int) -> dict[str, float]:
    """Parameters of sample *i* (they depend only on the spec's seed and *i*)."""
    rand = [p for p in spec.parameters if p.kind != "grid"]
    u = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(i, 0))).random(len(rand))
    out = {p.name: p.value(float(ui)) for p, ui in zip(rand, u)}
    grid = spec.grid
    if grid:
        sizes = [len(p.values) for p in grid]
        point = np.unravel_index(i % spec.grid_size, sizes)
        out.update({p.name: p.values[int(k)] for p, k in zip(grid, point)})
    return {p.name: float(out[p.name]) for p in spec.parameters}


def sample_seed(spec: SweepSpec, i: int) -> int:
    """Noise seed of sample *i*: ``noise_seed`` or a 63-bit word from ``(seed, i)``."""
    if spec.noise_seed is not None:
        return spec.noise_seed
    word = np.random.SeedSequence(spec.seed, spawn_key=(i, 1)).generate_state(1, np.uint64)[0]
    return int(word >> np.uint64(1))


def plan_chunks(missing: Sequence[int], chunk_size: int) -> list[tuple[int, int]]:
    """Split the sorted sample indices *missing* into ``[start, stop)`` runs of at most *chunk_size*."""
    out: list[tuple[int, int]] = []
    for _, grp in itertools.groupby(enumerate(missing), key=lambda t: t[1] - t[0]):
        idx = [v for _, v in grp]
        for k in range(0, len(idx), chunk_size):
            part = idx[k:k + chunk_size]
            out.append((part[0], part[-1] + 1))
    return out


def default_chunk_size(samples: int) -> int:
    """ceil(sqrt(samples)): far fewer tasks than samples, enough for load balancing; independent of the workers."""
    return max(1, math.isqrt(samples - 1) + 1) if samples > 1 else 1
