"""The per-sample compiled closed loop of a parametric model, for parameter sweeps.

A parametric model (``flmgen derive --parametric``) takes its physical parameters at run
time. :func:`load` compiles its closed loop once per process (the model's ``NAME.c`` and
``NAME_sdre.c`` with the driver of :mod:`flmgen.sim.compiled_loop`) and returns a
:class:`ParamLoop`; :meth:`ParamLoop.run` runs one case of the paper's Section 6 scenario
(:mod:`flmgen.sim.scenario`, metrics from :mod:`flmgen.sim.metrics`) at one parameter set, entirely
in compiled code: the embedded step's config carries the parameters (``NAME_params``,
validated on every call) and the plant integrates on the constants it built from them.
A sample that diverges, whose CARE fails with no gain to hold, whose state leaves the
model's validity region (the mass matrix M(q) is not positive definite: the compiled loop's
stop of :mod:`flmgen.sim.compiled_loop`) or whose parameters are invalid returns a status; it never
raises.

A distributed sweep ships the model folder's *path* to its workers and calls
``load(path).run(params, ...)`` there (the cache is per process, keyed by the folder and
a hash of its files), never a ctypes handle::

    from flmgen.sim.parametric_loop import load
    res = load(Path("models/flm2p")).run({"link1.length": 1.1, "link1.youngs_modulus": 68e9}, case="kf-full")
    res["status"], res["metrics"]["settling_time"]
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from flmgen.errors import ModelError, ModelValidityError, ParameterError, SimulationError
from flmgen.model.bound import bind
from flmgen.model.loader import Model
from flmgen.model.numpy_import import import_numpy_module
from flmgen.sim.compiled_loop import _library
from flmgen.sim.metrics import run_metrics
from flmgen.sim.scenario import CASES, Scenario, run_case

#: statuses of :meth:`ParamLoop.run`
STATUSES = ("ok", "diverged", "care_failed", "left_validity", "invalid_params")
_LOOPS: dict[tuple[str, str], ParamLoop] = {}


def _files_hash(folder: Path, name: str) -> str:
    digest = hashlib.sha256()
    for fname in ("model.json", f"{name}.py", f"{name}.h", f"{name}.c", f"{name}_sdre.h", f"{name}_sdre.c",
                  f"{name}_care.h", f"{name}_care.c"):
        path = folder / fname
        if not path.is_file():
            raise ModelError(f"{folder} lacks {fname}: not a generated model folder (flmgen derive --parametric)")
        digest.update(fname.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def load(model_dir: str | Path) -> ParamLoop:
    """The compiled closed loop of the parametric model in *model_dir* (cached per process).

    Parameters
    ----------
    model_dir : path
        A folder written by ``flmgen derive --parametric`` (``NAME/`` with NAME.py, NAME.c, ...).

    Returns
    -------
    ParamLoop
        The same object for the same folder and file contents (a regenerated model is loaded anew).

    Raises
    ------
    ModelError
        Not a model folder, or a model that is not parametric.
    """
    folder = Path(model_dir).resolve()
    if not folder.is_dir():
        raise ModelError(f"model folder {folder} does not exist")
    key = (str(folder), _files_hash(folder, folder.name))
    if key not in _LOOPS:
        _LOOPS[key] = ParamLoop(folder, key[1])
    return _LOOPS[key]


def _empty_metrics(n_modes: int, diverged: bool) -> dict:
    return {"settling_time": math.nan, "overshoot": math.nan, "peak_torque": math.nan,
            **{f"decay_{k}": math.nan for k in range(1, n_modes + 1)},
            "estimation_rms": math.nan, "care_failures": None, "diverged": diverged}


class ParamLoop:
    """The compiled Section 6 closed loop of one parametric model; use :func:`load`.

    Attributes
    ----------
    folder : Path
    name : str
    module : module
        The model's parametric NumPy module (``PARAMS`` are the defaults).
    files_hash : str
        SHA-256 of the model's files (the cache key with the folder).
    """

    def __init__(self, folder: Path, files_hash: str):
        self.folder = Path(folder)
        self.name = self.folder.name
        self.files_hash = files_hash
        self.module = import_numpy_module(self.folder, self.name)
        if not hasattr(self.module, "resolve_params"):
            raise ModelError(f"model {self.name!r} in {self.folder} is not parametric: derive it with "
                             "flmgen derive --parametric")
        _library(self.folder, self.name, int(self.module.N_INPUTS))  # compile (or load the cached build) once

    @property
    def params(self) -> dict:
        """The default run-time parameters (the derivation's, keys of the module's ``PARAM_DEFAULTS``), a copy."""
        return dict(self.module.PARAM_DEFAULTS)

    def model(self, params: dict | None = None) -> Model:
        """A :class:`flmgen.model.loader.Model` of this model at *params* (validated; ParameterError if invalid),
        on the compiled path (backend "c": :func:`flmgen.sim.scenario.run_case` runs it in C)."""
        merged = self.module.resolve_params(dict(params or {}))
        return Model.from_module(bind(self.module, merged), name=self.name, folder=self.folder, backend="c")

    def run(self, params: dict[str, float], *, case: str = "kf-full", duration: float = 2.0,
            reference: float | tuple[float, ...] = math.pi / 2, seed: int = 0, keep_trajectory: bool = False) -> dict:
        """One case of the paper's Section 6 scenario at the parameters *params*, compiled.

        Parameters
        ----------
        params : dict
            Overrides of the model's run-time parameters (SI; keys of its ``PARAM_DEFAULTS`` such as
            ``{"link1.length": 1.1, "payload.mass": 0.2}``, or their ``PARAM_ALIASES``; ``{}`` the defaults).
        case : {"sdre", "kf-hub", "kf-full"}
        duration : float
            Simulated time (s), 10 kHz sampled loop.
        reference : float or tuple of float
            Joint-angle step (rad): a number for one joint, one per joint for a chain.
        seed : int
            Noise seed (the scenario's: case c draws from ``default_rng([seed, index of c])``).
        keep_trajectory : bool
            Return the recorded trajectory (500 Hz) too.

        Returns
        -------
        dict
            ``status``: "ok", "diverged" (state or estimate left the envelope or became non-finite),
            "care_failed" (a CARE failed with no gain to hold), "left_validity" (the state left the
            model's validity region: M(q) not positive definite) or "invalid_params"; ``message``: ""
            or why ("the state left the model's validity region at t = ... s (...)" for
            "left_validity"); ``stop``: None, or for a stopped run ``{"t": s or None, "state": NS
            values or None}``; ``metrics``: ``settling_time`` (s, 2 % band; inf if never),
            ``overshoot`` (%), ``peak_torque`` (N m), ``decay_<k>`` (s, mode k = 1..N; inf if it does
            not decay within the run), ``estimation_rms`` (rad, hub-angle estimate; NaN in the sdre
            case), ``care_failures`` (int; None when the run stopped), ``diverged`` (bool); NaN where a
            stopped run has no value; ``trajectory``: ``{"t" (K,), "x" (K, NS), "u" (K,), "xhat" (K, NS)
            or None}`` or None (``u`` (K, NU)); for a stopped run the rows recorded up to the stop.

        Raises
        ------
        ParameterError
            Only for arguments that are not sample parameters (unknown case, bad duration, reference or
            seed); a bad parameter set is the status "invalid_params".
        """
        if case not in CASES:
            raise ParameterError(f"unknown case {case!r}; use one of {', '.join(CASES)}")
        if not isinstance(keep_trajectory, bool):
            raise ParameterError(f"keep_trajectory must be True or False, got {keep_trajectory!r}")
        scenario = Scenario(reference=reference, duration=duration, seed=seed, solver="auto")
        n = int(self.module.N_MODES)
        if not isinstance(params, dict):
            return {"status": "invalid_params", "message": f"params must be a dict, got {type(params).__name__}",
                    "metrics": _empty_metrics(n, False), "trajectory": None, "stop": None}
        try:
            model = self.model(params)
        except ParameterError as exc:
            return {"status": "invalid_params", "message": str(exc), "metrics": _empty_metrics(n, False),
                    "trajectory": None, "stop": None}
        try:
            with np.errstate(all="ignore"):
                run = run_case(model, case, scenario)
        except ModelValidityError as exc:
            return {"status": "left_validity", "message": _validity_message(exc), "metrics": _empty_metrics(n, False),
                    "trajectory": _trajectory(exc.partial) if keep_trajectory else None, "stop": _stop(exc)}
        except SimulationError as exc:
            kind = getattr(exc, "kind", "diverged")
            return {"status": kind, "message": str(exc), "metrics": _empty_metrics(n, kind == "diverged"),
                    "trajectory": _trajectory(exc.partial) if keep_trajectory else None, "stop": _stop(exc)}
        except ParameterError as exc:  # the compiled step rejected its configuration (BAD_CONFIG)
            return {"status": "invalid_params", "message": str(exc), "metrics": _empty_metrics(n, False),
                    "trajectory": None, "stop": None}
        m = run_metrics(run, model)
        decay = list(m["vibration_decay_s"].values())
        est = m.get("estimation_rms", {}).get(model.layout.joint_names[0], math.nan)
        metrics = {"settling_time": float(m["settling_time_s"]), "overshoot": float(m["overshoot_pct"]),
                   "peak_torque": float(m["peak_torque_Nm"]),
                   **{f"decay_{k + 1}": float(v) for k, v in enumerate(decay)},
                   "estimation_rms": float(est), "care_failures": int(m["care_failures"]), "diverged": False}
        return {"status": "ok", "message": "", "metrics": metrics,
                "trajectory": _trajectory(run) if keep_trajectory else None, "stop": None}


def _trajectory(run) -> dict | None:
    """The trajectory dict of :meth:`ParamLoop.run` from a Run (None for None)."""
    if run is None:
        return None
    return {"t": run.t.copy(), "x": run.x.copy(), "u": run.u.copy(), "xhat": None if run.xhat is None else run.xhat.copy()}


def _stop(exc: SimulationError) -> dict:
    """``{"t", "state"}`` of a stopped run (None where the loop does not know them)."""
    t = getattr(exc, "t", None)
    if t is None and getattr(exc, "partial", None) is not None:
        t = exc.partial.stats.get("stopped_at_s")
    state = getattr(exc, "state", None)
    return {"t": None if t is None else float(t), "state": None if state is None else [float(v) for v in state]}


def _validity_message(exc: ModelValidityError) -> str:
    """The message of a run stopped outside the model's validity region, with its time when the error has one."""
    text = str(exc)
    if text.startswith("the state left the model's validity region") or exc.t is None:
        return text
    return f"the state left the model's validity region at t = {exc.t:.6g} s ({text})"

