"""The paper's Section 6 scenario: a 0 -> 1.57 rad hub step under SDRE control.

Cases
-----
``sdre``
    full-state SDRE feedback (Section 6.1, Figures 2-5), noise-free;
``kf-hub``
    SDRE on the SDRE-Kalman estimate from the hub angle alone (Section 6.2 (i));
``kf-full``
    the same with the hub angle and the modal coordinates measured (6.2 (ii)).

Defaults (validated on the derived 2-mode model ``flm2``): Q on the tracking
error (:func:`flmgen.control.design.paper_weights`), ``R = 2``; the ``sdre`` case in the
continuous loop (LSODA), the filter cases in the sampled loop at 10 kHz (the
closed-loop poles reach ~4.6e3 rad/s in the first milliseconds; 3 kHz
diverges, 5 kHz is off by ~0.1 N m in torque, see ``bench/bench_sampling.py``);
filter design W = 0.5,
V = diag(0.1, 0.3, 1.5); true noise :class:`flmgen.control.kalman.TrueNoise`; seed 0.

With a model loaded with ``backend="c"`` and ``solver="fast"`` (or ``"auto"``) every case runs
in the sampled loop entirely in compiled code (:mod:`flmgen.sim.compiled_loop`), which
agrees with the Python sampled loop to rounding.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flmgen.atomic import atomic_folder
from flmgen.control.care_policy import resolve_solver
from flmgen.control.design import Weights, paper_design, paper_weights
from flmgen.control.kalman import NO_NOISE, SDREKalmanFilter, TrueNoise
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import ModelValidityError, ParameterError, SimulationError
from flmgen.model.identity import model_identity
from flmgen.model.layout import torque_columns
from flmgen.sim.loops import LoopOptions, Run, check_duration, run_continuous, run_sampled
from flmgen.sim.metrics import run_metrics

CASES = ("sdre", "kf-hub", "kf-full")
LOOPS = ("auto", "sampled", "continuous")
#: largest accepted hub-angle step, rad (about 16 turns)
MAX_REFERENCE_RAD = 100.0


@dataclass(frozen=True)
class Scenario:
    """Settings of a scenario run (see the module docstring for the defaults).

    Parameters
    ----------
    reference : float or tuple of float
        Hub-angle step, rad (paper: 1.57); for a model with several joints
        (:mod:`flmgen.model.layout`) one step per joint angle, in joint order
        (:meth:`reference_for`).
    duration : float
        Simulated time, s.
    seed : int
        Seed of the noise generator; case ``c`` uses ``default_rng([seed, index of c])``.
    weights_on : {"error", "state"}
        Where Section 6.1's betas are evaluated.
    solver : {"auto", "scipy", "fast"}
        CARE solver; "auto" = the C solver with a scipy retry of any solve it
        cannot certify, or scipy alone (said once on stderr) without a compiler.
    fallback : {"hold", "regularize", "raise"}
        CARE failure handling (:mod:`flmgen.control.care_policy`).
    loop : {"auto", "sampled", "continuous"}
        "auto": continuous for "sdre", sampled for the filter cases (noise
        needs sensor samples). "continuous" runs the filter cases noise-free.
    options : LoopOptions
    noise : TrueNoise
    filter_w : float
        The filter's design process-noise intensity W (paper 0.5).
    noise_input : {"input", "identity"}
        The paper's K in eq. 17 (see :class:`flmgen.control.design.FilterDesign`).
    weights : flmgen.control.design.Weights, optional
        The SDRE weights ``Q(z)``, ``R``; default (None) Section 6.1's,
        ``paper_weights(model.layout, on=weights_on)`` (:meth:`weights_for`).
    """

    reference: float | tuple[float, ...] = 1.57
    duration: float = 8.0
    seed: int = 0
    weights_on: str = "error"
    solver: str = "auto"
    fallback: str = "hold"
    loop: str = "auto"
    options: LoopOptions = field(default_factory=lambda: LoopOptions(control_rate_hz=10000.0, substeps=1))
    noise: TrueNoise = field(default_factory=TrueNoise)
    filter_w: float = 0.5
    noise_input: str = "input"
    weights: Weights | None = None

    def weights_for(self, model) -> Weights:
        """The SDRE weights of this scenario on *model* (ParameterError if their size does not fit)."""
        w = self.weights if self.weights is not None else paper_weights(model.layout, on=self.weights_on)
        if len(w.base) != model.n_states or len(w.gain) != model.n_states:
            raise ParameterError(f"the weights have {len(w.base)} states, model {model.name!r} has {model.n_states}")
        return w

    def __post_init__(self) -> None:
        for what, value, allowed in (("loop (--loop)", self.loop, LOOPS),
                                     ("solver (--solver)", self.solver, ("auto", "scipy", "fast")),
                                     ("weights_on (--weights-on)", self.weights_on, ("error", "state")),
                                     ("fallback (--fallback)", self.fallback, ("hold", "regularize", "raise")),
                                     ("noise_input", self.noise_input, ("input", "identity"))):
            if value not in allowed:
                raise ParameterError(f"{what} must be one of {', '.join(allowed)}, got {value!r}")
        if not isinstance(self.options, LoopOptions):
            raise ParameterError(f"options must be a LoopOptions, got {type(self.options).__name__}")
        check_duration(self.duration, self.options)
        refs = self.reference if isinstance(self.reference, (tuple, list)) else (self.reference,)
        if isinstance(self.reference, list):
            object.__setattr__(self, "reference", tuple(self.reference))
        if not refs:
            raise ParameterError("reference (--reference) needs at least one angle")
        for ref in refs:
            if isinstance(ref, bool) or not isinstance(ref, numbers.Real) or not math.isfinite(ref):
                raise ParameterError(f"reference (--reference) must be a finite hub angle in rad, got {ref!r}")
            if abs(ref) > MAX_REFERENCE_RAD:
                raise ParameterError(f"reference (--reference) must be at most {MAX_REFERENCE_RAD:g} rad in size, "
                                     f"got {ref:g}")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ParameterError(f"seed (--seed) must be a non-negative integer, got {seed!r}")
        w = self.filter_w
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not math.isfinite(w) or w < 0:
            raise ParameterError(f"filter_w must be a finite non-negative intensity, got {w!r}")

    def reference_for(self, model) -> tuple[float, ...]:
        """One reference angle per joint of *model* (rad); a single value fits a single joint only.

        Raises
        ------
        ParameterError
            Naming ``--reference`` when the count differs from the model's joints.
        """
        refs = self.reference if isinstance(self.reference, tuple) else (self.reference,)
        joints = model.layout.joint_states
        if len(refs) != len(joints):
            raise ParameterError(f"reference (--reference) needs {len(joints)} angle(s), one per joint of model "
                                 f"{model.name!r}, got {len(refs)}")
        return tuple(float(r) for r in refs)

    def x_ref_for(self, model) -> np.ndarray:
        """The reference state: the joint angles of :meth:`reference_for` (and the rotor angles of the elastic
        joints equal to them: the springs unloaded), every other state 0."""
        lay = model.layout
        x_ref = np.zeros(model.n_states)
        x_ref[list(lay.joint_states)] = self.reference_for(model)
        x_ref[list(lay.encoder_states)] = self.reference_for(model)
        return x_ref

    def as_dict(self) -> dict:
        """The settings as a JSON-ready dict (the ``scenario`` entry of ``metrics.json``)."""
        d = dataclasses.asdict(self)
        d["noise"] = {k: float(v) for k, v in d["noise"].items()}
        w = self.weights
        d["weights"] = None if w is None else {"r": float(w.r) if isinstance(w.r, float) else [float(v) for v in w.r],
                                               "on": w.on, "q0": [float(v) for v in w.base],
                                               "q2": [float(v) for v in w.gain]}
        return d


def expand_cases(case: str) -> tuple[str, ...]:
    """``"all"`` -> every case; otherwise validate one case name."""
    if case == "all":
        return CASES
    if case not in CASES:
        raise ParameterError(f"unknown case {case!r}; use one of {', '.join(CASES)} or all")
    return (case,)


def run_case(model, case: str, scenario: Scenario = Scenario(), progress: Callable[[float], None] | None = None) -> Run:
    """Run one case of the scenario on *model* and return the recorded :class:`Run`."""
    expand_cases(case)
    solver = resolve_solver(scenario.solver)
    weights = scenario.weights_for(model)
    x_ref = scenario.x_ref_for(model)
    reg = SDRERegulator(model, weights, solver=solver, fallback=scenario.fallback)
    est = None
    if case != "sdre":
        design = paper_design(model.layout, case, w=scenario.filter_w, noise_input=scenario.noise_input)
        est = SDREKalmanFilter(model, case, design, solver=solver, fallback=scenario.fallback)
    loop = scenario.loop
    compiled = getattr(model, "backend", "numpy") == "c" and solver in ("fast", "auto")
    if loop == "auto":
        # The compiled path runs every case in the sampled loop, entirely in C.
        loop = "sampled" if compiled or case != "sdre" else "continuous"
    if loop == "continuous":
        run = run_continuous(model, reg, x_ref, scenario.duration, estimator=est, options=scenario.options,
                             progress=progress, case=case)
    else:
        extra = {}
        if compiled:
            from flmgen.sim.compiled_loop import run_sampled_fast as sampled

            extra["scipy_retry"] = solver == "auto"
        else:
            sampled = run_sampled
        run = sampled(model, reg, x_ref, scenario.duration, estimator=est,
                      noise=scenario.noise if est is not None else NO_NOISE,
                      rng=np.random.default_rng([scenario.seed, CASES.index(case)]),
                      options=scenario.options, progress=progress, case=case, **extra)
    run.stats["solver"] = solver
    return run


# --- output ----------------------------------------------------------------------
def run_table(run: Run) -> tuple[list[str], np.ndarray]:
    """CSV header and rows of *run*: ``t, <torques>, <states>, [<state>_hat ...]``, the torque columns
    :func:`flmgen.model.layout.torque_columns` (``u``; ``u1, .., uNU``)."""
    u = np.asarray(run.u).reshape(len(run.t), -1)
    header = ["t", *torque_columns(u.shape[1]), *run.state_names]
    cols = [run.t[:, None], u.reshape(len(run.t), -1), run.x]
    if run.xhat is not None:
        header += [f"{n}_hat" for n in run.state_names]
        cols.append(run.xhat)
    return header, np.hstack(cols)


def write_csv(run: Run, path: Path) -> None:
    """*run* as ``<case>.csv`` (:func:`run_table`), 10 significant digits."""
    header, rows = run_table(run)
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.10g")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None  # inf: never settled within the run
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _layout_keys(model) -> dict:
    """``n_inputs``, ``joint_states``, ``link_mode_states`` of the model."""
    lay = model.layout
    return {"n_inputs": lay.n_inputs, "joint_states": list(lay.joint_states),
            "link_mode_states": [list(v) for v in lay.link_mode_states]}


def scenario_metrics(model, runs: dict[str, Run], scenario: Scenario) -> dict:
    """The ``metrics.json`` document: model, settings, the SDRE weights used, and :func:`run_metrics` per case.

    The ``model`` entry identifies the model that produced the run: its name, its
    folder (``path``, absolute; None for the built-in ``paper`` preset) and
    description hash (``description_hash``, the ``content_hash`` of its
    ``model.json``; :func:`flmgen.model.identity.model_identity`), its module's
    ``source_hash``; ``flmgen animate`` draws with the model found there only if
    it still is that model.
    """
    from flmgen.control.weights_file import weights_to_dict

    return _jsonable(
        {
            "model": {
                "name": model.name,
                **model_identity(model),
                "n_modes": model.n_modes,
                "source_hash": model.source_hash,
                "backend": model.backend,
                "natural_frequencies_hz": list(model.natural_frequencies_hz),
                **_layout_keys(model),
            },
            "scenario": scenario.as_dict(),
            "weights": weights_to_dict(scenario.weights_for(model), model.state_names),
            "cases": {case: run_metrics(run, model) for case, run in runs.items()},
        }
    )


def write_outputs(model, runs: dict[str, Run], scenario: Scenario, out: Path, figures: bool = True,
                  what: str = "flmgen simulate", stopped: dict[str, SimulationError] | None = None) -> dict:
    """Write ``<case>.csv``, ``metrics.json`` and the figures into *out* atomically.

    Everything is written into a temporary folder next to *out* and moved into
    place at the end (an existing *out* is replaced), so a failed or
    interrupted run never leaves a half-written folder. Returns the metrics.
    An existing *out* not written by flmgen is refused (:mod:`flmgen.atomic`);
    *what* names the writer in the folder's marker file.

    *stopped* maps a case whose run stopped early to its error; ``runs[case]`` is then the
    error's ``partial`` run (the rows up to the stop), and the case is marked in
    ``metrics.json``: ``"incomplete": true`` and ``"stopped": {"t_s", "reason", "kind"}``
    (kind ``"validity"`` for :class:`flmgen.errors.ModelValidityError`, else ``"stopped"``),
    plus the top-level ``"incomplete"``: the list of such cases.
    """
    stopped = stopped or {}
    with atomic_folder(out, what) as tmp:
        for case, run in runs.items():
            write_csv(run, tmp / f"{case}.csv")
        metrics = scenario_metrics(model, runs, scenario)
        if stopped:
            metrics["incomplete"] = list(stopped)
            for case, exc in stopped.items():
                metrics["cases"][case]["incomplete"] = True
                metrics["cases"][case]["stopped"] = {
                    "t_s": float(runs[case].t[-1]) if getattr(exc, "t", None) is None else float(exc.t),
                    "reason": str(exc), "kind": "validity" if isinstance(exc, ModelValidityError) else "stopped"}
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        if figures:
            from flmgen.plots.figures import write_figures

            write_figures(runs, tmp, model)
    return metrics


def run_scenario(
    model,
    cases: tuple[str, ...] = CASES,
    scenario: Scenario = Scenario(),
    progress: Callable[[str, float], None] | None = None,
) -> dict[str, Run]:
    """Run *cases* in order; *progress(case, fraction)* is called along the way."""
    runs: dict[str, Run] = {}
    for case in cases:
        cb = (lambda frac, c=case: progress(c, frac)) if progress is not None else None
        try:
            runs[case] = run_case(model, case, scenario, cb)
        except SimulationError as exc:
            exc.args = (f"case {case}: {exc}",)  # the same error (kind, partial rows), named by its case
            raise
    return runs


def format_table(metrics: dict) -> str:
    """A short plain-text table of the headline metrics per case."""
    rows = [
        ("case", "settle s", "overshoot %", "peak u Nm", "decay s (modes)", "est. rms theta", "CARE fail", "wall s")
    ]
    for case, m in metrics["cases"].items():
        decay = "/".join("-" if v is None else f"{v:.2f}" for v in m["vibration_decay_s"].values())
        est_rms = m.get("estimation_rms", {})
        est = est_rms.get(next(iter(m["joints"])))
        settle = m["settling_time_s"]
        rows.append(
            (
                case,
                "-" if settle is None else f"{settle:.2f}",
                f"{m['overshoot_pct']:.2f}",
                f"{m['peak_torque_Nm']:.3f}",
                decay,
                "-" if est is None else f"{est:.2e}",
                f"{m['care_failures']}/{m['care_solves']}",
                f"{m['wall_s']:.1f}",
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    table = "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows)
    return table + "\n" + TABLE_NOTE


#: Printed under :func:`format_table`.
TABLE_NOTE = ("decay s: time after which |delta_i| stays within the larger of 2 % of its peak and 5 x its "
              "steady-state rms;\n'-' = never settled / does not decay within the run (null in metrics.json).")
