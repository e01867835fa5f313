"""Sweep specs (:mod:`flmgen.sweep.run`): validation in one place, and the deterministic samples.

Spec
----
::

    [model]
    path = "flm2p"            # a model folder (relative to the spec file) or a model name (flmgen.model.loader search)
    [scenario]
    case = "kf-full"          # sdre | kf-hub | kf-full
    duration = 2.0            # s, 0 < duration <= 60
    reference = 1.5707963267948966  # rad, |reference| <= 100; one per joint for a chain: [1.57, 0.5]
    [sampling]
    samples = 200             # 1 .. 1_000_000; with grids a multiple of the grid size (default: the grid size)
    seed = 1                  # 0 <= seed < 2**63
    noise_seed = 0            # optional: the same noise for every sample; default one noise seed per sample
    rank_by = "settling_time" # optional: the metric that picks the worst and median samples
    [parameters.link1.youngs_modulus]
    distribution = "normal"   # mean, std or rel_std, optional lower / upper (truncation; default mean -+ 8 std)
    mean = 71e9
    rel_std = 0.05
    [parameters.payload.mass]
    distribution = "uniform"  # low, high; or nominal, rel (nominal * (1 -/+ rel))
    low = 0.0
    high = 0.5
    [parameters."link2.length"]  # the same as [parameters.link2.length]
    distribution = "grid"     # values = [...]; or low, high, count (evenly spaced)
    values = [0.8, 0.9]

Semantics
---------
The spec is checked against its model before any sample runs or a cluster is
contacted (:func:`spec_from_mapping`, the one place):

* the model is a parametric model (``flmgen derive --parametric``, any number of links): a fixed model
  has no run-time parameters to vary;
* every ``[parameters.NAME]`` is a scalar run-time parameter of that model (its
  ``PARAM_KINDS``, named by link: ``link<i>.length``, ``link<i>.youngs_modulus``, ...,
  ``link<i>.hub_inertia`` always, ``link<i>.joint_mass``, ``link<i>.kelvin_voigt``, ``payload.mass``,
  ``payload.inertia`` and ``gravity`` when the model was derived with them) or an alias the model
  accepts (its ``PARAM_ALIASES``: ``payload_mass``; on one link ``length``, ``youngs_modulus``, ...
  without ``link1.``); a dotted name is a nested TOML table (``[parameters.link1.length]``) or a
  quoted key (``[parameters."link1.length"]``; nested tables group under their first part, as TOML
  reads them, which fixes the spec's order of parameters); the samples and the table keep the spelling
  of the spec; no parameter twice under two spellings;
* every value a distribution can produce is one the model accepts: each
  distribution's extremes (low / high, lower / upper or the 8-std cut, the
  grid's smallest and largest value) with the other parameters at the model's
  defaults, and every corner of the box the varied parameters span, go
  through the model's own ``resolve_params`` (the limits of
  :mod:`flmgen.derive.spec.limits`: > 0 or >= 0, every parameter and the derived
  rho*A, rho*A*L^3, E*I, E*I/L^3 and sqrt(E*I/(rho*A))/L^2 within
  [1e-60, 1e60], eta = I_H/(rho*A*L^3) <= 1e12). Each of these limits bounds
  a product of powers of the parameters, so the box is valid where its corners
  are;
* ``scenario.reference`` is one joint angle per joint: a number for one link, a list of N_LINKS numbers
  for a chain (default pi/2 for joint 1, 0 for the others);
* ``rank_by`` is a metric the model's samples have: ``decay_<k>`` for its modes
  k = 1..N only, ``estimation_rms`` not in the ``sdre`` case (no estimator).

Every problem is a :class:`SpecError` (a ParameterError) naming the key and,
from :func:`load_spec`, the spec file.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flmgen.errors import ParameterError

#: the kinds of run-time parameter (a parametric model's ``PARAM_KINDS``) a sweep can vary: > 0, >= 0 and any
#: sign (a payload offset, a locked joint's angle)
SCALAR_KINDS = ("positive", "nonneg", "real")
#: the runner's metrics in table order (``decay_*``: ``decay_<k>`` for each mode k, after peak_torque)
METRIC_ORDER = ("settling_time", "overshoot", "peak_torque", "decay_*", "estimation_rms", "care_failures", "diverged")
CASES = ("sdre", "kf-hub", "kf-full")
DISTRIBUTIONS = ("normal", "uniform", "grid")
MAX_SAMPLES = 1_000_000
MAX_DURATION_S = 60.0
MAX_REFERENCE_RAD = 100.0
MAX_SEED = 2**63 - 1
#: format of sweep.json and the chunk files (part of the spec hash): 2 has the status left_validity
FORMAT = 2

_SECTIONS = {"model": ("path",), "scenario": ("case", "duration", "reference"),
             "sampling": ("samples", "seed", "noise_seed", "rank_by"), "parameters": None}
_DIST_KEYS = {"normal": ("distribution", "mean", "std", "rel_std", "lower", "upper"),
              "uniform": ("distribution", "low", "high", "nominal", "rel"),
              "grid": ("distribution", "values", "low", "high", "count")}


class SpecError(ParameterError):
    """A sweep spec that is invalid, or makes no sense for its model: the message names the key.

    Attributes
    ----------
    detail : str
        The problem, naming the key.
    source : str or None
        The spec file (set by :func:`load_spec`); part of the message when known.
    """

    def __init__(self, detail: str):
        super().__init__(detail)
        self.detail = detail
        self.source: str | None = None

    def __str__(self) -> str:
        return f"sweep spec{'' if self.source is None else ' ' + self.source}: {self.detail}"


@dataclass(frozen=True)
class Parameter:
    """One varied parameter.

    Attributes
    ----------
    name : str
        A scalar run-time parameter of the model (its ``PARAM_KINDS``).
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
        """The parameter as a JSON-ready dict (its distribution and bounds)."""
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
    duration : float
        s.
    reference : float or tuple of float
        rad: a number for one joint, one per joint for a chain.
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
    reference: float | tuple[float, ...]
    samples: int
    seed: int
    noise_seed: int | None
    rank_by: str
    parameters: tuple[Parameter, ...]

    @property
    def grid(self) -> tuple[Parameter, ...]:
        """The grid parameters, in spec order."""
        return tuple(p for p in self.parameters if p.kind == "grid")

    @property
    def grid_size(self) -> int:
        """Number of grid points (the product of the grids' lengths; 1 without grids)."""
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
        """The spec as a JSON-ready dict (its identity, samples, rank_by, hash and model folder)."""
        return {**self.identity(), "samples": self.samples, "rank_by": self.rank_by, "hash": self.hash,
                "model_dir": str(self.model_dir)}

    def run_options(self) -> dict:
        """Keyword arguments of ``ParamLoop.run`` shared by every sample."""
        return {"case": self.case, "duration": self.duration, "reference": self.reference}


def _real(key: str, value: object, *, low: float | None = None, high: float | None = None,
          strict_low: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SpecError(f"'{key}' must be a finite number, got {value!r}")
    v = float(value)
    if low is not None and (v < low or (strict_low and v == low)):
        raise SpecError(f"'{key}' must be {'>' if strict_low else '>='} {low:g}, got {v:g}")
    if high is not None and v > high:
        raise SpecError(f"'{key}' must be at most {high:g}, got {v:g}")
    return v


def _int(key: str, value: object, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not low <= int(value) <= high:
        raise SpecError(f"'{key}' must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def _table(key: str, value: object) -> dict:
    if not isinstance(value, dict):
        raise SpecError(f"'{key}' must be a table ([{key}]), got {value!r}")
    return value


def _unknown(key: str, table: dict, allowed: Sequence[str]) -> None:
    extra = [k for k in table if k not in allowed]
    if extra:
        raise SpecError(f"unknown key '{key}.{extra[0]}' (allowed in [{key}]: {', '.join(allowed)})")


@dataclass(frozen=True)
class ModelInfo:
    """What a sweep needs to know about its model (:func:`model_info`).

    Attributes
    ----------
    folder : Path
    name : str
    n_modes : int
    kinds : dict
        Run-time parameter name -> kind (``"positive"``, ``"nonneg"``, ``"real"``, ``"ratios"``): the model's
        ``PARAM_KINDS``.
    aliases : dict
        Other accepted spelling -> parameter name: the model's ``PARAM_ALIASES``.
    n_links : int
        The model's ``N_LINKS``.
    resolve : callable
        The model's ``resolve_params(params) -> dict``: its one validation of a parameter set (raises
        ParameterError naming the parameter).
    """

    folder: Path
    name: str
    n_modes: int
    kinds: dict
    resolve: Callable[[dict], dict]
    aliases: dict = field(default_factory=dict)
    n_links: int = 1

    def canonical(self, name: str) -> str | None:
        """The model's name of the parameter spelled *name* (None: not one of its parameters)."""
        return name if name in self.kinds else self.aliases.get(name)

    @property
    def scalars(self) -> tuple[str, ...]:
        """The parameters a sweep can vary (the scalar ones), in the model's order."""
        return tuple(k for k, v in self.kinds.items() if v in SCALAR_KINDS)

    def metrics(self, case: str) -> tuple[str, ...]:
        """The metrics every sample of *case* has a value for (the possible ``rank_by`` keys)."""
        out: list[str] = []
        for k in METRIC_ORDER:
            if k == "decay_*":
                out += [f"decay_{i}" for i in range(1, self.n_modes + 1)] + (["decay_max"] if self.n_modes else [])
            elif k == "estimation_rms" and case == "sdre":
                continue  # no estimator in the sdre case: NaN in every sample
            elif k != "diverged":  # a flag, not an order
                out.append(k)
        return tuple(out)


def _read_description(folder: Path) -> tuple[bytes, dict]:
    raw = (folder / "model.json").read_bytes()
    try:
        desc = json.loads(raw)
    except ValueError as exc:
        raise SpecError(f"'model.path': {folder / 'model.json'} is not valid JSON") from exc
    if not isinstance(desc, dict):
        raise SpecError(f"'model.path': {folder / 'model.json'} is not a model description (a JSON object)")
    return raw, desc


def model_info(folder: Path, shown: str | None = None) -> ModelInfo:
    """The sweep's view of the model in *folder*: a parametric model, or SpecError.

    Reads ``model.json`` and imports the model's NumPy module (NumPy only; the
    runtime never imports sympy) for its ``PARAM_KINDS``, ``PARAM_ALIASES``, ``N_MODES`` and
    ``resolve_params``.

    Parameters
    ----------
    folder : Path
        A model folder (with model.json).
    shown : str, optional
        How the spec named it (for the message; default the folder).

    Raises
    ------
    SpecError
        Naming ``model.path``: a fixed (non-parametric) model, or a module that cannot be imported.
    """
    from flmgen.errors import ModelError
    from flmgen.model.numpy_import import import_numpy_module

    folder = Path(folder)
    shown = str(folder) if shown is None else shown
    what = f"'model.path' = {shown!r}" + ("" if Path(shown) == folder else f" ({folder})")
    _, desc = _read_description(folder)
    how = ("a sweep varies the run-time parameters of a parametric model: derive one with "
           "`flmgen derive --modes N --parametric --params FILE --name NAME` and name it in model.path")
    if not isinstance(desc.get("parametric"), dict):
        raise SpecError(f"{what} is not parametric: its parameters are fixed at derivation, so a sweep has nothing "
                        f"to vary; {how}")
    try:
        module = import_numpy_module(folder, folder.name)
    except ModelError as exc:
        raise SpecError(f"{what}: {exc}") from exc
    kinds = getattr(module, "PARAM_KINDS", None)
    resolve = getattr(module, "resolve_params", None)
    n_modes = getattr(module, "N_MODES", None)
    if not (isinstance(kinds, dict) and callable(resolve) and isinstance(n_modes, int)):
        raise SpecError(f"{what}: its module {folder.name}.py lacks PARAM_KINDS, resolve_params or N_MODES, so it "
                        f"is not a parametric model flmgen wrote; {how}")
    aliases = getattr(module, "PARAM_ALIASES", {})
    return ModelInfo(folder=folder, name=folder.name, n_modes=int(n_modes), kinds=dict(kinds), resolve=resolve,
                     aliases=dict(aliases) if isinstance(aliases, dict) else {}, n_links=int(getattr(module, "N_LINKS", 1)))


def _reference(scenario: dict, n_links: int) -> float | tuple[float, ...]:
    """``scenario.reference``: a number (one joint) or one angle per joint (a chain), rad."""
    key = "scenario.reference"
    if n_links == 1:
        value = scenario.get("reference", math.pi / 2)
        if isinstance(value, list) and len(value) == 1:
            value = value[0]
        return _real(key, value, low=-MAX_REFERENCE_RAD, high=MAX_REFERENCE_RAD)
    value = scenario.get("reference", [math.pi / 2] + [0.0] * (n_links - 1))
    if not isinstance(value, list) or len(value) != n_links:
        raise SpecError(f"'{key}' must be {n_links} angles, one per joint of the {n_links}-link model "
                        f"(e.g. reference = [1.57{', 0.0' * (n_links - 1)}]), got {value!r}")
    return tuple(_real(f"{key}[{i}]", v, low=-MAX_REFERENCE_RAD, high=MAX_REFERENCE_RAD) for i, v in enumerate(value))


def _flat_parameters(table: dict) -> dict:
    """``[parameters]`` with the nested tables of dotted names (``[parameters.link1.length]`` reads as
    ``{"link1": {"length": {...}}}``) joined back into ``"link1.length"``; a table with a ``distribution``
    key, or anything that is not a table of tables, is a parameter's own table."""
    out: dict = {}
    for name, value in table.items():
        if isinstance(value, dict) and value and "distribution" not in value \
                and all(isinstance(v, dict) for v in value.values()):
            out |= {f"{name}.{k}": v for k, v in _flat_parameters(value).items()}
        else:
            out[name] = value
    return out


def _refused(info: ModelInfo, values: dict) -> str | None:
    """The model's reason for refusing the parameter set *values* (None when it accepts it)."""
    try:
        info.resolve(dict(values))
    except ParameterError as exc:
        return str(exc)
    return None


def _parameter(name: str, table: object, info: ModelInfo) -> Parameter:
    key = f"parameters.{name}"
    scalars = ", ".join(info.scalars)
    canonical = info.canonical(name)
    if info.kinds.get(canonical) == "ratios":
        raise SpecError(f"'{key}': {name} of model {info.name} is a vector (one value per mode), and a sweep varies "
                        f"scalar parameters (its scalar parameters: {scalars})")
    if canonical is None:
        also = f"; also accepted: {', '.join(info.aliases)}" if info.aliases else ""
        raise SpecError(f"unknown parameter '{key}': model {info.name} has no parameter {name!r} (its run-time "
                        f"parameters: {scalars}{also}; a payload, joint mass, damping or gravity is a parameter "
                        "only of a model derived with it)")
    t = _table(key, table)
    kind = t.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise SpecError(f"'{key}.distribution' must be one of {', '.join(DISTRIBUTIONS)}, "
                        f"got {kind!r}")
    _unknown(key, t, _DIST_KEYS[kind])
    floor = -math.inf if info.kinds[canonical] == "real" else 0.0
    strict = info.kinds[canonical] == "positive"
    what = "> 0" if strict else ">= 0"

    def need(k):
        if k not in t:
            raise SpecError(f"'{key}' ({kind}) needs '{key}.{k}'")
        return t[k]

    def check_support(lo: float, lo_key: str) -> None:
        if lo < floor or (strict and lo == floor):
            raise SpecError(f"'{key}' can take the value {lo:g} ({lo_key}); {name} must be {what}")

    def check_model(value: float, where: str, how: str = "") -> None:
        """*value* (an extreme of the distribution, at *where*) with the other parameters at the defaults."""
        reason = _refused(info, {name: value})
        if reason is not None:
            raise SpecError(f"'{where}': {name} can take the value {value:g}{how}, which model {info.name} "
                            f"refuses: {reason}")

    if kind == "uniform":
        if "nominal" in t or "rel" in t:
            if "low" in t or "high" in t:
                raise SpecError(f"'{key}' gives both low/high and nominal/rel; use one pair")
            nom = _real(f"{key}.nominal", need("nominal"))
            rel = _real(f"{key}.rel", need("rel"), low=0.0, high=1.0, strict_low=True)
            low, high = nom - abs(nom) * rel, nom + abs(nom) * rel
            where_lo = where_hi = f"{key}.nominal' / '{key}.rel"
        else:
            low, high = _real(f"{key}.low", need("low")), _real(f"{key}.high", need("high"))
            where_lo, where_hi = f"{key}.low", f"{key}.high"
        if not low < high:
            raise SpecError(f"'{key}' needs low < high, got low = {low:g}, high = {high:g}")
        check_support(low, where_lo)
        check_model(low, where_lo)
        check_model(high, where_hi)
        return Parameter(name, "uniform", low=low, high=high)
    if kind == "normal":
        mean = _real(f"{key}.mean", need("mean"))
        if ("std" in t) == ("rel_std" in t):
            raise SpecError(f"'{key}' (normal) needs exactly one of '{key}.std' and '{key}.rel_std'")
        std = (_real(f"{key}.std", t["std"], low=0.0, strict_low=True) if "std" in t
               else abs(mean) * _real(f"{key}.rel_std", t["rel_std"], low=0.0, high=10.0, strict_low=True))
        if not (std > 0 and math.isfinite(mean - 8 * std) and math.isfinite(mean + 8 * std)):
            raise SpecError(f"'{key}' needs a positive, finite standard deviation")
        # without a bound the normal is cut at 8 standard deviations (a 1e-15 tail), so no draw is infinite
        lo = _real(f"{key}.lower", t["lower"]) if "lower" in t else mean - 8 * std
        hi = _real(f"{key}.upper", t["upper"]) if "upper" in t else mean + 8 * std
        if not lo < hi:
            raise SpecError(f"'{key}' needs lower < upper, got {lo:g}, {hi:g}")
        from scipy.special import ndtr

        if float(ndtr((hi - mean) / std) - ndtr((lo - mean) / std)) < 1e-9:
            raise SpecError(f"'{key}': [lower, upper] = [{lo:g}, {hi:g}] holds almost none of the "
                            f"normal distribution (mean {mean:g}, std {std:g})")
        if "lower" not in t and (lo < floor or (strict and lo == floor)):
            raise SpecError(f"'{key}' (normal, mean {mean:g}, std {std:g}) reaches values "
                            f"{'<= 0' if strict else '< 0'}; add '{key}.lower' (a truncation bound, "
                            f"{name} must be {what})")
        check_support(lo, f"{key}.lower")
        cut = " (not given: the normal is cut at mean {} 8 std; give '{}' to bound it)"
        check_model(lo, f"{key}.lower", "" if "lower" in t else cut.format("-", f"{key}.lower"))
        check_model(hi, f"{key}.upper", "" if "upper" in t else cut.format("+", f"{key}.upper"))
        return Parameter(name, "normal", mean=mean, std=std, low=lo, high=hi)
    if "values" in t:
        if "low" in t or "high" in t or "count" in t:
            raise SpecError(f"'{key}' gives both values and low/high/count; use one")
        vals = t["values"]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"'{key}.values' must be a non-empty list of numbers, got {vals!r}")
        values = tuple(_real(f"{key}.values", v) for v in vals)
        where_lo = where_hi = f"{key}.values"
    else:
        low, high = _real(f"{key}.low", need("low")), _real(f"{key}.high", need("high"))
        count = _int(f"{key}.count", need("count"), 1, MAX_SAMPLES)
        if count > 1 and not low < high:
            raise SpecError(f"'{key}' needs low < high, got low = {low:g}, high = {high:g}")
        values = tuple(float(v) for v in np.linspace(low, high, count))
        where_lo, where_hi = f"{key}.low", f"{key}.high"
    if len(set(values)) != len(values):
        raise SpecError(f"'{key}' lists a grid value twice")
    check_support(min(values), where_lo)
    check_model(min(values), where_lo)
    check_model(max(values), where_hi)
    return Parameter(name, "grid", values=values)


def _extremes(p: Parameter) -> tuple[float, float]:
    return (min(p.values), max(p.values)) if p.kind == "grid" else (p.low, p.high)


def _check_box(params: Sequence[Parameter], info: ModelInfo) -> None:
    """Every corner of the box the varied parameters span must be a parameter set the model accepts.

    Each limit ``resolve_params`` enforces bounds a product of powers of the parameters (a linear function of
    their logarithms), so over a box it is extreme at a corner. A refused corner is reported with the fewest
    parameters that still make it refused (the others back at their defaults).
    """
    axes = [sorted(set(_extremes(p))) for p in params]
    names = [p.name for p in params]
    for corner in itertools.product(*axes):
        values = dict(zip(names, corner))
        reason = _refused(info, values)
        if reason is None:
            continue
        for n in list(values):
            trial = {k: v for k, v in values.items() if k != n}
            if _refused(info, trial) is not None:
                values = trial
        reason = _refused(info, values)
        together = ", ".join(f"parameters.{k} = {v:g}" for k, v in values.items())
        raise SpecError(f"[parameters]: together, {together} (extremes of their ranges; each alone is accepted) "
                        f"give a parameter set model {info.name} refuses: {reason}; narrow these ranges")


def _rank_by(value: object, info: ModelInfo, case: str) -> str:
    keys = info.metrics(case)
    if isinstance(value, str) and value in keys:
        return value
    why = ""
    if isinstance(value, str) and re.fullmatch(r"decay_\d+", value):
        why = f" (model {info.name} has {info.n_modes} mode(s): decay_1..decay_{info.n_modes})"
    elif value == "estimation_rms":
        why = " (the sdre case has no estimator: estimation_rms is NaN in every sample)"
    raise SpecError(f"'sampling.rank_by' = {value!r} is no metric of the samples of model {info.name} in the "
                    f"{case} case{why}; use one of {', '.join(keys)}")


def resolve_model(text: object, base: Path) -> Path:
    """The model folder named by the spec's ``model.path``: a folder (relative to *base*) or a model name."""
    if not isinstance(text, str) or not text.strip():
        raise SpecError(f"'model.path' must name a model folder or model name, got {text!r}")
    cands = [base / text] if not Path(text).is_absolute() else [Path(text)]
    if "/" not in text and os.sep not in text:
        from flmgen.model.loader import search_dirs

        cands += [d / text for d in search_dirs()]
    for c in cands:
        if (c / "model.json").is_file():
            return c.resolve()
    raise SpecError(f"'model.path' = {text!r}: no model folder (with model.json) found; looked in "
                    f"{', '.join(str(c) for c in cands)} (make one with `flmgen derive --parametric --name NAME`)")


def _model_id(folder: Path) -> str:
    raw, desc = _read_description(folder)
    h = desc.get("content_hash")
    return str(h) if isinstance(h, str) and h else hashlib.sha256(raw).hexdigest()[:20]


def spec_from_mapping(data: dict, base: Path = Path(".")) -> SweepSpec:
    """Validate a parsed spec (the TOML structure, see the module docstring), also against its model.

    Parameters
    ----------
    data : dict
    base : Path
        Folder a relative ``model.path`` is taken from (the spec file's folder).

    Raises
    ------
    SpecError
        A ParameterError naming the offending key: unknown keys, a bad distribution, bounds or sample
        count, a missing model; a model that is not parametric, a parameter it does not have (or one given twice),
        a range it refuses, a rank key it has no metric for.
    """
    _table("spec", data)
    _unknown("spec", data, tuple(_SECTIONS))
    for sec in ("model", "sampling", "parameters"):
        if sec not in data:
            raise SpecError(f"missing table [{sec}]")
    for sec, keys in _SECTIONS.items():
        if sec in data:
            _table(sec, data[sec])
            if keys is not None:
                _unknown(sec, data[sec], keys)
    model = data["model"]
    if "path" not in model:
        raise SpecError("missing 'model.path' (a model folder or name)")
    model_dir = resolve_model(model["path"], Path(base))
    info = model_info(model_dir, model["path"])
    sc = data.get("scenario", {})
    case = sc.get("case", "kf-full")
    if case not in CASES:
        raise SpecError(f"'scenario.case' must be one of {', '.join(CASES)}, got {case!r}")
    duration = _real("scenario.duration", sc.get("duration", 2.0), low=0.0, high=MAX_DURATION_S, strict_low=True)
    reference = _reference(sc, info.n_links)
    params_t = data["parameters"]
    if not params_t:
        raise SpecError("[parameters] is empty; vary at least one parameter")
    params = tuple(_parameter(name, t, info) for name, t in _flat_parameters(params_t).items())
    seen: dict[str, str] = {}
    for p in params:
        first = seen.setdefault(info.canonical(p.name), p.name)
        if first != p.name:
            raise SpecError(f"'parameters.{p.name}' and 'parameters.{first}' are the same parameter "
                            f"{info.canonical(p.name)!r} of model {info.name}; give it once")
    _check_box(params, info)
    sm = data["sampling"]
    grid = math.prod(len(p.values) for p in params if p.kind == "grid")
    if grid > MAX_SAMPLES:
        raise SpecError(f"the grid has {grid} points, more than {MAX_SAMPLES}")
    has_grid = any(p.kind == "grid" for p in params)
    if "samples" not in sm and not has_grid:
        raise SpecError("missing 'sampling.samples' (the number of samples)")
    samples = _int("sampling.samples", sm.get("samples", grid), 1, MAX_SAMPLES)
    if has_grid and samples % grid:
        raise SpecError(f"'sampling.samples' = {samples} must be a multiple of the grid size {grid}")
    if "seed" not in sm:
        raise SpecError("missing 'sampling.seed' (the seed of the parameter draws and noise)")
    seed = _int("sampling.seed", sm["seed"], 0, MAX_SEED)
    noise_seed = _int("sampling.noise_seed", sm["noise_seed"], 0, MAX_SEED) if "noise_seed" in sm else None
    rank_by = _rank_by(sm.get("rank_by", "settling_time"), info, case)
    return SweepSpec(model_dir=model_dir, model_id=_model_id(model_dir), case=case, duration=duration,
                     reference=reference, samples=samples, seed=seed, noise_seed=noise_seed, rank_by=rank_by,
                     parameters=params)


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and validate a TOML sweep spec (:func:`spec_from_mapping`).

    Raises
    ------
    ParameterError
        The file cannot be read or is not TOML; or a :class:`SpecError` naming the key and this file.
    """
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"cannot read sweep spec {path}: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"sweep spec {path} is not valid TOML: {exc}") from exc
    try:
        return spec_from_mapping(data, path.resolve().parent)
    except SpecError as exc:
        exc.source = str(path)
        raise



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
