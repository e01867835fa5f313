"""Monte Carlo and grid sweeps of the compiled closed loop over model parameters, on Dask.

A sweep is described by a TOML spec (:func:`load_spec`, validated here and
only here), run sample by sample through :mod:`flmgen.paramloop` (the compiled
closed loop of a parametric model: ``load(model_dir).run(params, case=...,
duration=..., reference=..., seed=...)``) on a dask.distributed cluster, and
written into an output folder (:func:`run_sweep`).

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

Output folder
-------------
``sweep.json`` (the normalised spec and its hash), ``chunks/`` (one JSON file
per finished chunk, written atomically as each chunk returns: a killed sweep
rerun with the same spec computes only the missing samples), ``samples.csv``
(one row per sample, sorted by index: ``index, seed, status, <parameters>,
<metrics>, message``; ``samples.parquet`` too when pyarrow is importable),
``summary.json`` (counts by status, percentiles per metric and parameter, the
worst and median samples), ``worst.csv`` / ``median.csv`` (their trajectories,
run again with ``keep_trajectory=True``) and the figures ``hist.png``,
``scatter_<metric>.png`` and ``trajectories.png``. The folder follows
:mod:`flmgen.atomic` (marker file; a non-empty folder flmgen did not write is
refused); the final files replace it in one atomic swap. A folder holding a
sweep of another spec is refused unless ``restart=True``.

Worst and median
----------------
Samples that ran (status ok, diverged, care_failed) are ordered by the key
``(severity, rank_by, decay_max, peak_torque)``: severity 2 for diverged, 1 for
care_failed, 0 for ok; ``decay_max`` the largest ``decay_<k>``; a missing or
NaN metric counts as +inf; ties go to the lower index. The worst sample has
the largest key; the median is the lower median of the ok samples in that order.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import math
import numbers
import os
import re
import shutil
import signal
import sys
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import DependencyError, FlmgenError, ParameterError, SimulationError

#: scalar model parameters a sweep may vary (derive/params.py names)
PARAMETER_NAMES = ("length", "width", "height", "youngs_modulus", "density", "second_moment", "hub_inertia",
                   "payload_mass", "payload_inertia", "kelvin_voigt", "gravity")
#: parameters that may be 0 (the others must be > 0)
NONNEGATIVE = ("payload_mass", "payload_inertia", "kelvin_voigt")
CASES = ("sdre", "kf-hub", "kf-full")
DISTRIBUTIONS = ("normal", "uniform", "grid")
#: sample statuses: the runner's four, and "error" for a runner that raised
STATUSES = ("ok", "diverged", "care_failed", "invalid_params", "error")
#: the runner's metrics in table order (``decay_<k>`` per mode comes after peak_torque)
METRIC_ORDER = ("settling_time", "overshoot", "peak_torque", "decay_*", "estimation_rms", "care_failures", "diverged")
MAX_SAMPLES = 1_000_000
MAX_CHUNK_SIZE = 100_000
MAX_DURATION_S = 60.0
MAX_REFERENCE_RAD = 100.0
MAX_SEED = 2**63 - 1
PERCENTILES = (5, 25, 50, 75, 95)
#: how long to try to reach a --scheduler, s
SCHEDULER_TIMEOUT_S = 10
#: format of sweep.json and the chunk files
FORMAT = 1
WHAT = "flmgen sweep"

_SECTIONS = {"model": ("path",), "scenario": ("case", "duration", "reference"),
             "sampling": ("samples", "seed", "noise_seed", "rank_by"), "parameters": None}
_DIST_KEYS = {"normal": ("distribution", "mean", "std", "rel_std", "lower", "upper"),
              "uniform": ("distribution", "low", "high", "nominal", "rel"),
              "grid": ("distribution", "values", "low", "high", "count")}
_CHUNK_RE = re.compile(r"^chunk-(\d{8})-(\d{8})\.json$")


# --------------------------------------------------------------------------- spec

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


# --------------------------------------------------------------------------- the task

def _clean_metrics(metrics: object) -> dict:
    out = {}
    if isinstance(metrics, dict):
        for k, v in metrics.items():
            if isinstance(v, bool):
                out[str(k)] = int(v)
            elif isinstance(v, numbers.Integral):
                out[str(k)] = int(v)
            elif isinstance(v, numbers.Real):
                out[str(k)] = float(v)
            elif v is None:
                out[str(k)] = math.nan
    return out


def run_sample(loop, index: int, params: dict, seed: int, options: dict, keep_trajectory: bool = False) -> dict:
    """One sample through ``loop.run``: a row (index, seed, params, status, message, metrics[, trajectory]).

    Never raises for a sample: an exception from the runner is a row with status ``error``.
    """
    try:
        res = loop.run(dict(params), seed=int(seed), keep_trajectory=keep_trajectory, **options)
        status = res.get("status") if isinstance(res, dict) else None
        if status not in STATUSES:
            raise TypeError(f"the runner returned status {status!r}")
        row = {"status": status, "message": str(res.get("message", "")), "metrics": _clean_metrics(res.get("metrics"))}
        traj = res.get("trajectory") if keep_trajectory else None
    except Exception as exc:  # noqa: BLE001 - a failing sample is a row, never a crash of the sweep
        row = {"status": "error", "message": f"{type(exc).__name__}: {exc}", "metrics": {}}
        traj = None
    row = {"index": int(index), "seed": int(seed), "params": dict(params), **row}
    if keep_trajectory:
        row["trajectory"] = traj
    return row


def run_chunk(model_dir: str, options: dict, items: list) -> list[dict]:
    """The Dask task: load the runner once (cached per process) and run *items* ``(index, params, seed)``.

    *model_dir* is a path (never a library handle): each worker process loads
    and, on first use, builds the compiled library itself.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    from flmgen import paramloop

    with threadpool_limits(limits=1):
        try:
            loop = paramloop.load(Path(model_dir))
        except Exception as exc:  # noqa: BLE001 - reported per row
            msg = f"cannot load the model: {type(exc).__name__}: {exc}"
            return [{"index": int(i), "seed": int(s), "params": dict(p), "status": "error", "message": msg,
                     "metrics": {}} for i, p, s in items]
        return [run_sample(loop, i, p, s, options) for i, p, s in items]


# --------------------------------------------------------------------------- output folder state

def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _fault_after(n_written: int) -> None:
    """``FLMGEN_FAULT_INJECT=sweep:chunks:<k>``: SIGKILL this process after k chunk files (tests)."""
    for item in os.environ.get("FLMGEN_FAULT_INJECT", "").split(","):
        if item.startswith("sweep:chunks:") and item.split(":")[2].isdigit() and int(item.split(":")[2]) == n_written:
            sys.stdout.flush()
            sys.stderr.flush()
            os.kill(os.getpid(), signal.SIGKILL)


def _start_folder(spec: SweepSpec, out: Path) -> None:
    from flmgen.atomic import atomic_folder

    with atomic_folder(out, WHAT) as tmp:
        (tmp / "chunks").mkdir()
        (tmp / "sweep.json").write_text(json.dumps(spec.as_dict(), indent=2, sort_keys=True) + "\n")


def prepare_folder(spec: SweepSpec, out: Path, restart: bool = False) -> str:
    """Make *out* hold this sweep: ``"new"``, ``"resumed"`` or ``"restarted"``.

    A sweep of the same spec hash is resumed; with *restart* whatever *out*
    holds (flmgen's) is replaced by an empty sweep. Raises ParameterError for a
    folder flmgen did not write, and for a sweep of another spec unless *restart*.
    """
    from flmgen.atomic import check_destination

    target = check_destination(out, WHAT)
    state = target / "sweep.json"
    if restart:
        _start_folder(spec, out)
        return "restarted"
    if state.is_file() and (target / "chunks").is_dir():
        try:
            old = json.loads(state.read_text())
        except ValueError:
            old = {}
        if isinstance(old, dict) and old.get("hash") == spec.hash:
            return "resumed"
        n = len([p for p in (target / "chunks").iterdir() if _CHUNK_RE.match(p.name)])
        raise ParameterError(
            f"output folder {out} holds a sweep of another spec (hash {old.get('hash')!r}, this spec "
            f"{spec.hash!r}; the model, scenario, seeds or parameters differ) with {n} finished chunk(s); "
            "rerun with --restart to discard them and start over, or give another --out")
    _start_folder(spec, out)
    return "new"


def load_chunks(spec: SweepSpec, out: Path) -> dict[int, dict]:
    """Rows of the finished chunks in *out*/chunks of this spec (index -> row), for indices < samples."""
    rows: dict[int, dict] = {}
    folder = Path(out) / "chunks"
    for p in sorted(folder.iterdir()) if folder.is_dir() else ():
        if not _CHUNK_RE.match(p.name):
            continue
        try:
            doc = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # unreadable: its samples are computed again
        if not isinstance(doc, dict) or doc.get("spec_hash") != spec.hash or doc.get("format") != FORMAT:
            continue
        for r in doc.get("rows", ()):
            if isinstance(r, dict) and isinstance(r.get("index"), int) and r["index"] < spec.samples:
                rows[r["index"]] = r
    return rows


def write_chunk(spec: SweepSpec, out: Path, start: int, stop: int, rows: list[dict]) -> Path:
    """Write one finished chunk atomically (temporary file + rename)."""
    path = Path(out) / "chunks" / f"chunk-{start:08d}-{stop:08d}.json"
    _write_atomic(path, json.dumps({"format": FORMAT, "spec_hash": spec.hash, "rows": rows}))
    return path


# --------------------------------------------------------------------------- dask

def require_dask():
    """Import dask.distributed or raise :class:`DependencyError` (exit 2 on the command line)."""
    try:
        import distributed
    except ImportError as exc:
        raise DependencyError("flmgen sweep needs dask.distributed: pip install 'flmgen[sweep]' "
                              "(or pip install 'dask[distributed]')") from exc
    return distributed


def cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A dask.distributed Client: on *scheduler* (an address), or on a new local cluster of *workers*
    processes with one thread each and OPENBLAS_NUM_THREADS=1."""
    distributed = require_dask()
    import logging

    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"cannot connect to the Dask scheduler --scheduler {scheduler}: {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    import dask

    with dask.config.set({"distributed.nanny.pre-spawn-environ.OPENBLAS_NUM_THREADS": "1"}):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           # the HTTP server on a free local port (never a shared default)
                                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    try:
        with distributed.Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def compute_chunks(spec: SweepSpec, out: Path, chunks: list[tuple[int, int]], client,
                   progress: Callable[[int, int, tuple | None], None] | None = None) -> int:
    """Run *chunks* on *client*; write each chunk file as it returns. Returns the samples computed.

    *progress(done, total, (start, stop))* is called once with ``(0, total, None)`` and after each
    chunk (done, total: samples of this run).
    """
    total = sum(b - a for a, b in chunks)
    if progress is not None:
        progress(0, total, None)
    distributed = require_dask()
    opts = spec.run_options()
    futures = {}
    for start, stop in chunks:
        items = [(i, sample_params(spec, i), sample_seed(spec, i)) for i in range(start, stop)]
        fut = client.submit(run_chunk, str(spec.model_dir), opts, items, pure=False,
                            key=f"flmgen-sweep-{spec.hash[:10]}-{start}-{stop}-{time.monotonic_ns()}")
        futures[fut] = (start, stop)
    done, written, failed = 0, 0, []
    try:
        for fut in distributed.as_completed(list(futures)):
            start, stop = futures[fut]
            try:
                rows = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker or task: reported once below
                failed.append(f"samples {start}-{stop - 1}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
                continue
            write_chunk(spec, out, start, stop, rows)
            written += 1
            done += stop - start
            if progress is not None:
                progress(done, total, (start, stop))
            _fault_after(written)
    finally:
        for fut in futures:
            fut.cancel()
    if failed:
        raise SimulationError(f"{len(failed)} chunk(s) failed on the cluster ({failed[0]}); the {written} finished "
                              "chunk(s) are kept: rerun the same command to compute only the rest")
    return done


# --------------------------------------------------------------------------- assembly

def metric_names(rows: Sequence[dict]) -> list[str]:
    """The metric columns in table order (:data:`METRIC_ORDER`, then any other in sorted order)."""
    names = {k for r in rows for k in r.get("metrics", {})}
    decays = sorted((k for k in names if re.fullmatch(r"decay_\d+", k)), key=lambda k: int(k[6:]))
    order = []
    for k in METRIC_ORDER:
        order += decays if k == "decay_*" else ([k] if k in names else [])
    return order + sorted(names - set(order))


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(int(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return str(v)


def table(spec: SweepSpec, rows: Sequence[dict]) -> tuple[list[str], list[list]]:
    """Header and rows of samples.csv: ``index, seed, status, <parameters>, <metrics>, message``."""
    pnames = [p.name for p in spec.parameters]
    mnames = metric_names(rows)
    header = ["index", "seed", "status", *pnames, *mnames, "message"]
    body = []
    for r in sorted(rows, key=lambda r: r["index"]):
        m = r.get("metrics", {})
        body.append([r["index"], r["seed"], r["status"], *(float(r["params"][p]) for p in pnames),
                     *(m.get(k, math.nan) for k in mnames), r.get("message", "")])
    return header, body


def write_table(path: Path, header: list[str], body: list[list]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(header)
        for row in body:
            w.writerow([_fmt(v) for v in row])


def write_parquet(path: Path, header: list[str], body: list[list]) -> bool:
    """samples.parquet through pyarrow; False when pyarrow is not importable."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = {h: [row[j] for row in body] for j, h in enumerate(header)}
    pq.write_table(pa.table(cols), path)
    return True


def percentile(values: Sequence[float], q: float) -> float:
    """The *q*-th percentile (linear interpolation between closest ranks, numpy's default) of non-NaN
    *values*, which may hold +-inf (inf when the interpolation touches an infinite value)."""
    v = sorted(values)
    if not v:
        return math.nan
    h = (len(v) - 1) * q / 100.0
    lo, hi = math.floor(h), math.ceil(h)
    if v[lo] == v[hi]:
        return float(v[lo])
    if math.isinf(v[lo]) or math.isinf(v[hi]):
        return v[hi] if math.isinf(v[hi]) else v[lo]
    return float(v[lo] + (h - lo) * (v[hi] - v[lo]))


def _json_num(v: float):
    return None if not math.isfinite(v) else v


def column_stats(values: Sequence[float]) -> dict:
    """Counts, min / percentiles / max over the non-NaN values (+inf kept: null in JSON), mean and
    std over the finite ones."""
    vals = [float(v) for v in values]
    real = [v for v in vals if not math.isnan(v)]
    fin = [v for v in real if math.isfinite(v)]
    out = {"n": len(vals), "finite": len(fin), "inf": sum(1 for v in real if math.isinf(v)),
           "nan": len(vals) - len(real)}
    out["min"] = _json_num(min(real)) if real else None
    for q in PERCENTILES:
        out[f"p{q}"] = _json_num(percentile(real, q)) if real else None
    out["max"] = _json_num(max(real)) if real else None
    out["mean"] = float(np.mean(fin)) if fin else None
    out["std"] = float(np.std(fin)) if fin else None
    return out


_SEVERITY = {"diverged": 2, "care_failed": 1, "ok": 0}


def _metric(r: dict, name: str) -> float:
    m = r.get("metrics", {})
    if name == "decay_max":
        vals = [float(v) for k, v in m.items() if re.fullmatch(r"decay_\d+", k)]
        v = max(vals) if vals else math.nan
    else:
        v = float(m.get(name, math.nan))
    return math.inf if math.isnan(v) else v


def rank_key(r: dict, rank_by: str) -> tuple:
    """The ordering of the module docstring (without the index tie-break)."""
    return (_SEVERITY[r["status"]], _metric(r, rank_by), _metric(r, "decay_max"), _metric(r, "peak_torque"))


def worst_and_median(rows: Sequence[dict], rank_by: str) -> tuple[dict | None, dict | None]:
    """The worst sample (largest key, lower index on ties) and the lower median of the ok samples."""
    ran = [r for r in rows if r["status"] in _SEVERITY]
    worst = max(ran, key=lambda r: (*rank_key(r, rank_by), -r["index"])) if ran else None
    ok = sorted((r for r in rows if r["status"] == "ok"), key=lambda r: (*rank_key(r, rank_by), r["index"]))
    median = ok[(len(ok) - 1) // 2] if ok else None
    return worst, median


def summarise(spec: SweepSpec, rows: Sequence[dict]) -> dict:
    """The summary.json document (without the run's timing)."""
    header, body = table(spec, rows)
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}
    cf = [float(r.get("metrics", {}).get("care_failures", math.nan)) for r in rows]
    pnames = [p.name for p in spec.parameters]
    mnames = header[3 + len(pnames):-1]
    col = {h: [row[j] for row in body] for j, h in enumerate(header)}
    return {
        "spec_hash": spec.hash,
        "samples": len(rows),
        "counts": counts,
        "failures": {"diverged": counts["diverged"], "care_failed": counts["care_failed"],
                     "invalid_params": counts["invalid_params"], "error": counts["error"],
                     "samples_with_care_failures": sum(1 for v in cf if v > 0),
                     "care_failures_total": float(sum(v for v in cf if math.isfinite(v)))},
        "metrics": {k: column_stats(col[k]) for k in mnames},
        "parameters": {k: column_stats(col[k]) for k in pnames},
        "percentiles": list(PERCENTILES),
        "notes": ("null in min/p*/max means +inf (not settled / not decayed within the run); NaN values are "
                  "excluded and counted in 'nan'; mean and std are over the finite values"),
    }


def state_names(model_dir: Path, n: int) -> list[str]:
    try:
        names = json.loads((Path(model_dir) / "model.json").read_text()).get("state_names")
    except (OSError, ValueError, AttributeError):
        names = None
    return list(names) if isinstance(names, list) and len(names) == n else [f"x{k}" for k in range(n)]


def write_trajectory(path: Path, traj: dict, names: list[str]) -> None:
    t = np.asarray(traj["t"], dtype=float)
    x = np.asarray(traj["x"], dtype=float).reshape(len(t), -1)
    cols, head = [t[:, None], np.asarray(traj["u"], dtype=float).reshape(-1, 1), x], ["t", "u", *names]
    if traj.get("xhat") is not None:
        cols.append(np.asarray(traj["xhat"], dtype=float).reshape(len(t), -1))
        head += [f"{n}_hat" for n in names]
    np.savetxt(path, np.hstack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.10g")


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the folder, the summary, and the samples computed / reused."""

    out: Path
    summary: dict
    computed: int
    reused: int
    state: str


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
              client=None, chunk_size: int | None = None, figures: bool = True, restart: bool = False,
              progress: Callable[[int, int, tuple | None], None] | None = None,
              notice: Callable[[str], None] | None = None) -> SweepResult:
    """Run (or resume) *spec* into the folder *out*; see the module docstring.

    Parameters
    ----------
    spec : SweepSpec
    out : path
    workers : int, optional
        Local worker processes (default: the CPUs, at most the number of chunks).
    scheduler : str, optional
        Address of an existing Dask scheduler (its workers must see *spec.model_dir*).
    client : distributed.Client, optional
        An existing client to use (e.g. on a test cluster); overrides *workers* and *scheduler*.
    chunk_size : int, optional
        Samples per task (default :func:`default_chunk_size`), 1 .. 100000.
    figures : bool
    restart : bool
        Discard a sweep of another spec in *out* instead of refusing.
    progress : callable(done, total, chunk), optional
        Called with ``(0, total, None)`` before and ``(done, total, (start, stop))`` after each chunk;
        *done* and *total* count the samples of this run.
    notice : callable(str), optional
        Receives one-line notices (resuming, starting the cluster).

    Returns
    -------
    SweepResult
    """
    require_dask()
    for what, value, high in (("--workers", workers, 1024), ("--chunk-size", chunk_size, MAX_CHUNK_SIZE)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Integral)
                                  or not 1 <= value <= high):
            raise ParameterError(f"{what} must be an integer in [1, {high}], got {value!r}")
    if workers is not None and scheduler is not None:
        raise ParameterError("give either --workers or --scheduler, not both")
    say = notice or (lambda msg: None)
    out = Path(out)
    state = prepare_folder(spec, out, restart)
    rows = load_chunks(spec, out)
    reused = len(rows)
    missing = [i for i in range(spec.samples) if i not in rows]
    if state == "resumed":
        say(f"resuming the sweep in {out}: {reused} of {spec.samples} samples done, {len(missing)} to compute")
    elif state == "restarted":
        say(f"the sweep in {out} had another spec: discarded, starting over")
    computed = 0
    wall0 = time.perf_counter()
    n_workers = None
    if missing:
        chunks = plan_chunks(missing, chunk_size or default_chunk_size(spec.samples))
        if client is not None:
            computed = compute_chunks(spec, out, chunks, client, progress)
        else:
            n_workers = workers or min(cpu_count(), len(chunks))
            if scheduler is None:
                say(f"starting a local Dask cluster of {n_workers} worker process(es) for {len(missing)} samples "
                    f"in {len(chunks)} chunks")
            with dask_client(n_workers if scheduler is None else None, scheduler) as cl:
                computed = compute_chunks(spec, out, chunks, cl, progress)
        rows = load_chunks(spec, out)
    compute_wall = time.perf_counter() - wall0
    missing = [i for i in range(spec.samples) if i not in rows]
    if missing:
        raise FlmgenError(f"the sweep lacks {len(missing)} sample(s) after running (first {missing[0]}); rerun it")
    return _assemble(spec, out, [rows[i] for i in range(spec.samples)], figures, computed, reused, compute_wall,
                     n_workers, state)


def _assemble(spec, out, rows, figures, computed, reused, compute_wall, n_workers, state) -> SweepResult:
    from flmgen.atomic import atomic_folder

    summary = summarise(spec, rows)
    worst, median = worst_and_median(rows, spec.rank_by)
    trajs = {}
    from flmgen import paramloop

    loop = None
    if worst or median:
        try:
            loop = paramloop.load(spec.model_dir)
        except Exception as exc:  # noqa: BLE001 - the table is complete; only the trajectories are lost
            summary["trajectory_error"] = f"cannot load the model here: {type(exc).__name__}: {exc}"
    for label, r in (("worst", worst), ("median", median)):
        if r is None:
            summary[label] = None
            continue
        again = (run_sample(loop, r["index"], r["params"], r["seed"], spec.run_options(), keep_trajectory=True)
                 if loop is not None else {"status": "error", "metrics": {}, "trajectory": None})
        trajs[label] = again.get("trajectory")
        summary[label] = {"index": r["index"], "seed": r["seed"], "status": r["status"], "params": r["params"],
                          "metrics": {k: _json_num(v) if isinstance(v, float) else v for k, v in r["metrics"].items()},
                          "rerun_reproduced": again["status"] == r["status"] and _same(again["metrics"], r["metrics"]),
                          "trajectory": f"{label}.csv" if trajs[label] is not None else None}
    summary["ranking"] = (f"worst = largest (severity, {spec.rank_by}, decay_max, peak_torque) among samples that "
                          "ran (severity: diverged 2, care_failed 1, ok 0; NaN = +inf; ties: lower index); "
                          "median = lower median of the ok samples in that order")
    summary["run"] = {"computed_this_run": computed, "reused_from_chunks": reused, "compute_wall_s": compute_wall,
                      "workers": n_workers, "state": state}
    header, body = table(spec, rows)
    with atomic_folder(out, WHAT) as tmp:
        (tmp / "chunks").mkdir()
        for p in sorted((Path(out) / "chunks").iterdir()):
            if _CHUNK_RE.match(p.name):
                _link_or_copy(p, tmp / "chunks" / p.name)
        (tmp / "sweep.json").write_text(json.dumps(spec.as_dict(), indent=2, sort_keys=True) + "\n")
        write_table(tmp / "samples.csv", header, body)
        write_parquet(tmp / "samples.parquet", header, body)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        for label, traj in trajs.items():
            if traj is not None:
                n = np.asarray(traj["x"]).reshape(len(np.asarray(traj["t"])), -1).shape[1]
                write_trajectory(tmp / f"{label}.csv", traj, state_names(spec.model_dir, n))
        if figures:
            from flmgen.sweep_figures import write_sweep_figures

            write_sweep_figures(tmp, spec, header, body, trajs)
    return SweepResult(out=Path(out), summary=summary, computed=computed, reused=reused, state=state)


def _same(a: dict, b: dict) -> bool:
    a, b = _clean_metrics(a), _clean_metrics(b)
    if a.keys() != b.keys():
        return False
    return all((math.isnan(a[k]) and math.isnan(b[k])) if isinstance(a[k], float) and math.isnan(a[k])
               else a[k] == b[k] for k in a)
