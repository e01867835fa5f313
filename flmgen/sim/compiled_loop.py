"""The fast path: the whole sampled closed loop (plant, SDRE controller, SDRE Kalman filter) in C.

:func:`run_sampled_fast` takes the same arguments as
:func:`flmgen.sim.loops.run_sampled` and returns the same :class:`flmgen.sim.loops.Run`.
It is a thin C driver (``flmgen/csrc/fastloop.c``, compiled with
``-DFL_PREFIX=NAME``) around the model's generated embedded steps, compiled
together with ``NAME.c`` and ``NAME_sdre.c``: per sample it calls
``NAME_sdre_control`` at the estimate (``NAME_sdre_control_held`` between
gain updates when ``gain_every > 1``), integrates the plant by RK4 with the
torque held, and advances the estimate by ``NAME_kf_step`` (one filter CARE
at the estimate, the gain, torque and measurement held over the RK4 stages;
``NAME_kf_propagate`` for further substeps). So what this path measures is
exactly the code a user embeds. Noise is drawn in Python from the same
generator in the same order as the Python loop, so both paths see identical
noise; they differ only by the Riccati solver's rounding and tolerances.

CARE failures follow the one policy of ``NAME_sdre.h`` (and
:mod:`flmgen.control.sdre`): optional retry hook (``scipy_retry=True``: scipy's
solver, certified by the C solver, counted as ``retried``), then the
fallback -- ``"hold"`` (the last accepted gain; at the first step the gain of
the CARE at the origin linearisation), ``"regularize"`` (``Q + eps*max|Q|*I``,
eps in 1e-8, 1e-6, 1e-4, then hold) or ``"raise"`` (the run stops with
:class:`flmgen.errors.SimulationError` at the first failure). A failure with
no gain to hold stops the run with SimulationError ("... failed at t = ... s
and there is no gain to hold").

Metrics (``Run.stats``, the same keys as the Python loop): per equation
E in {sdre, filter}: ``E_care_solves``, ``E_care_failures``, ``E_care_held``,
``E_care_initial``, ``E_care_regularized``, ``E_care_retried``,
``E_care_cold_restarts``, ``E_care_worst_residual``; totals ``care_solves``,
``care_failures``, ``care_fallbacks`` (held + initial + regularized + retried).

The driver is compiled with ``-DFL_NU=NU`` (the model's inputs): torques, saturation, torque noise
(NU values per sample, after the sensor values, as the Python loop draws them) and ``Run.u`` (K, NU)
are per joint, and the envelope covers every joint angle and every link's modes (the model's
:class:`flmgen.model.layout.Layout`).

A stage of the plant's RK4 where ``NAME_f`` reports that M(q) is not positive definite, or a
controller or filter step returning ``MASS_NOT_PD``, stops the run with
:class:`flmgen.errors.ModelValidityError` ("the state left the model's validity region at
t = ... s (...)"), with ``.t`` (s), ``.state`` (the failing RK4 stage; for a step the state or
estimate it was given) and ``.partial``. Every stop (divergence, CARE failure, validity) carries
``.partial``: the :class:`flmgen.sim.loops.Run` of the rows recorded up to the stop (the same fields
as a full run, truncated; ``stats`` holds the counters and ``stopped_at_s``, no pointwise checks).

Pointwise controllability / observability checks are evaluated afterwards in
Python on the recorded estimates (every ``check_every_s``), not inside the loop;
their gains come from the same embedded step on a fresh workspace, outside the
run's counts.
"""

from __future__ import annotations

import ctypes
import json
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np

from flmgen.control.checks import PointwiseChecks
from flmgen.control.embedded import STATUS, STATUS_NAMES, EmbeddedSDRE, load_library
from flmgen.control.kalman import NO_NOISE
from flmgen.errors import ModelError, ModelValidityError, ParameterError, SimulationError
from flmgen.model.compiled import mass_cause, state_text
from flmgen.sim.loops import LoopOptions, Run, sampled_divergence_advice

_D = ctypes.c_double
_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)


class _Config(ctypes.Structure):
    _fields_ = [("n_steps", ctypes.c_int), ("substeps", ctypes.c_int), ("rec_every", ctypes.c_int),
                ("gain_every", ctypes.c_int), ("dt", _D), ("x_ref", _DP), ("x0", _DP), ("xhat0", _DP),
                ("has_umax", ctypes.c_int), ("u_max", _D), ("has_filter", ctypes.c_int), ("p", ctypes.c_int),
                ("idx", _IP), ("noise", _DP), ("has_torque_noise", ctypes.c_int), ("max_angle_error", _D),
                ("max_delta", _D), ("n_joints", ctypes.c_int), ("n_modes", ctypes.c_int), ("joints", _IP),
                ("modes", _IP)]


class _Output(ctypes.Structure):
    _fields_ = [("t", _DP), ("u", _DP), ("x", _DP), ("xhat", _DP), ("y", _DP), ("stop_x", _DP), ("step_x", _DP),
                ("stop", ctypes.c_int), ("step_status", ctypes.c_int), ("stop_at", _D), ("n_recorded", ctypes.c_int)]


#: stop codes of fl_run (flmgen/csrc/fastloop.c)
STOP_DIVERGED, STOP_ESTIMATE_DIVERGED, STOP_CONTROLLER, STOP_FILTER, STOP_MASS_NOT_PD = 1, 2, 3, 4, 5


_LOOPS: dict = {}


def _library(folder: Path, name: str, n_inputs: int):
    """The compiled loop (driver + NAME.c + NAME_sdre.c) of this model, cached by the
    library's content hash (a regenerated model gets a new library)."""
    if not (folder / f"{name}.c").is_file():
        raise ModelError(f"{folder} has no C source {name}.c; the fast path needs a generated model")
    driver = Path(str(resources.files("flmgen.csrc"))) / "fastloop.c"
    flags = (f"-DFL_PREFIX={name}", f"-DFL_UPREFIX={name.upper()}", f'-DFL_MODEL_H="{name}.h"',
             f'-DFL_SDRE_H="{name}_sdre.h"', f"-DFL_NU={int(n_inputs)}")
    if "parametric" in json.loads((folder / "model.json").read_text()):  # the plant runs on the step's constants
        flags += ("-DFL_PARAMETRIC",)
    lib = load_library(folder, extra_sources=[driver], extra_flags=flags, stem="fastloop", extra_symbols=("fl_run",))
    key = id(lib.lib)
    if key not in _LOOPS:
        fn = lib.lib.fl_run
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.POINTER(_Config), ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                       ctypes.c_void_p, ctypes.POINTER(_Output)]
        _LOOPS[key] = lib
    return _LOOPS[key]


def _p(a: np.ndarray, kind=_DP):
    return a.ctypes.data_as(kind)


def draw_noise(rng: np.random.Generator, n_steps: int, sensor_std: np.ndarray, torque_std: float,
               n_inputs: int) -> np.ndarray:
    """Pre-scaled noise in the order :func:`flmgen.sim.loops.run_sampled` draws it.

    Per step k < n_steps: the sensor values (if any), then the torque values (one per input,
    if torque_std > 0); at k = n_steps the sensor values only.
    """
    p = len(sensor_std)
    has_w = torque_std > 0
    per = p + n_inputs * int(has_w)
    z = rng.standard_normal(n_steps * per + p)
    scale = np.concatenate([sensor_std, [torque_std] * n_inputs if has_w else []])
    block = (z[: n_steps * per].reshape(n_steps, per) * scale).ravel()
    return np.ascontiguousarray(np.concatenate([block, z[n_steps * per:] * sensor_std]))


def _pointwise_checks(model, emb: EmbeddedSDRE, scfg, alpha: float, h, states, x_ref, t,
                      opts: LoopOptions) -> dict:
    """PBH margins and the fastest closed-loop pole at recorded states every ``check_every_s``.

    The gain at each checked state is that of the embedded controller step (a
    fresh workspace, so the run's counters are untouched)."""
    checks = PointwiseChecks()
    step = max(1, int(round(opts.check_every_s / max(t[1] - t[0], 1e-300)))) if len(t) > 1 else 1
    emb.reset()
    for k in range(0, len(t), step):
        xk = states[k]
        emb.control(scfg, xk, x_ref)
        checks.update(model, xk, alpha, emb.gain(), h)
    return checks.as_dict()


def run_sampled_fast(model, regulator, x_ref, duration: float, x0=None, estimator=None, xhat0=None,
                     noise=NO_NOISE, rng=None, options: LoopOptions = LoopOptions(), progress=None,
                     case: str = "sdre", *, scipy_retry: bool = False) -> Run:
    """Compiled equivalent of :func:`flmgen.sim.loops.run_sampled` (see the module docstring).

    Parameters are those of :func:`flmgen.sim.loops.run_sampled`, plus *scipy_retry*:
    install scipy's CARE solver as the retry hook of both steps (``--solver auto``).

    Raises
    ------
    ModelError
        The model has no generated C folder.
    ParameterError
        A setting the compiled path cannot represent (the message says what to use).
    ModelValidityError
        The state left the model's validity region (M(q) not positive definite): ``.t``, ``.state``,
        ``.partial`` (see the module docstring).
    SimulationError
        Divergence, a CARE failure with fallback "raise", or no gain to hold; ``.partial`` the rows
        recorded up to the stop.
    """
    opts = options
    if model.folder is None:
        raise ModelError(f"model {model.name!r} has no generated folder with C sources; the fast path needs "
                         "one (load it with backend='c', or use the Python loop: --solver scipy)")
    ns = model.n_states
    lay = model.layout
    nu = lay.n_inputs
    lib = _library(Path(model.folder), model.name, nu)
    if lib.ns != ns or lib.nu != nu:
        raise ModelError(f"{model.folder} has {lib.ns} states and {lib.nu} inputs in its C code, the model {ns} and "
                         f"{nu}: regenerate it")
    emb = EmbeddedSDRE(model.folder, library=lib)
    emb.set_scipy_retry(scipy_retry)
    if lib.params_layout:  # a parametric model runs at its bound parameters (flmgen.sim.parametric_loop binds them)
        emb.set_params(getattr(model.module, "PARAM_VALUES", None))
    rng = np.random.default_rng(0) if rng is None else rng
    n_steps = int(round(duration * opts.control_rate_hz))
    rec_every = max(1, int(round(opts.control_rate_hz / opts.record_rate_hz)))
    n_rec = n_steps // rec_every + 1
    has_f = estimator is not None
    w8 = regulator.weights
    scfg = emb.sdre_config(w8.base, w8.gain, w8.r_vector(nu), alpha=float(regulator.alpha), on_error=w8.on == "error",
                           fallback=regulator.fallback)
    if has_f:
        idx = np.array(estimator.indices, dtype=np.intc)
        design = estimator.design
        h = np.asarray(estimator.h, dtype=float)
        expect = np.zeros((len(idx), ns))
        expect[np.arange(len(idx)), idx] = 1.0
        if h.shape != expect.shape or not np.array_equal(h, expect):
            raise ParameterError("the fast path needs H to select the measured states (estimator.indices); "
                                 "use the Python loop (--solver scipy) for another H")
        if design.noise_input == "identity":
            kcfg = emb.kf_config(h, estimator.v, alpha=float(estimator.alpha), KWKt=float(design.w) * np.eye(ns),
                                 fallback=estimator.fallback)
        else:
            kcfg = emb.kf_config(h, estimator.v, alpha=float(estimator.alpha), w=float(design.w),
                                 fallback=estimator.fallback)
    else:
        idx = np.zeros(0, dtype=np.intc)
        kcfg = emb.paper_kf_config(False)  # unused
    sens_std = noise.sensor_std(tuple(int(i) for i in idx), lay.encoder_states) if has_f else np.zeros(0)
    torque_std = float(np.sqrt(noise.torque_psd * opts.control_rate_hz))
    noise_arr = draw_noise(rng, n_steps, np.asarray(sens_std, dtype=float), torque_std, nu)

    x_ref = np.ascontiguousarray(x_ref, dtype=float)
    x0 = np.zeros(ns) if x0 is None else np.ascontiguousarray(x0, dtype=float)
    xhat0 = np.zeros(ns) if xhat0 is None else np.ascontiguousarray(xhat0, dtype=float)
    for nm, arr in (("x_ref", x_ref), ("x0", x0), ("xhat0", xhat0)):
        if arr.shape != (ns,) or not np.all(np.isfinite(arr)):
            raise ParameterError(f"{nm} must be a finite vector of {ns} values, got shape {arr.shape}")
    joints = np.array(lay.joint_states, dtype=np.intc)
    modes = np.array(lay.mode_states if lay.mode_states else (0,), dtype=np.intc)
    keep = (x_ref, x0, xhat0, idx, noise_arr, joints, modes)  # alive during the call

    cfg = _Config(n_steps=n_steps, substeps=opts.substeps, rec_every=rec_every, gain_every=opts.gain_every,
                  dt=1.0 / opts.control_rate_hz, x_ref=_p(x_ref), x0=_p(x0), xhat0=_p(xhat0),
                  has_umax=int(opts.u_max is not None), u_max=float(opts.u_max or 0.0),
                  has_filter=int(has_f), p=len(idx), idx=_p(idx, _IP) if has_f else None, noise=_p(noise_arr),
                  has_torque_noise=int(torque_std > 0), max_angle_error=float(opts.max_angle_error),
                  max_delta=float(opts.max_delta_fraction * lay.shortest_link),
                  n_joints=len(lay.joint_states), n_modes=len(lay.mode_states), joints=_p(joints, _IP),
                  modes=_p(modes, _IP))
    t = np.empty(n_rec)
    u = np.empty((n_rec, nu))
    x = np.empty((n_rec, ns))
    xh = np.empty((n_rec, ns)) if has_f else np.empty((1, ns))
    y = np.empty((n_rec, max(len(idx), 1)))
    stop_x, step_x = np.zeros(ns), np.zeros(ns)
    out = _Output(t=_p(t), u=_p(u), x=_p(x), xhat=_p(xh), y=_p(y), stop_x=_p(stop_x), step_x=_p(step_x))
    wall0 = time.perf_counter()
    code = lib.lib.fl_run(ctypes.byref(cfg), ctypes.byref(scfg), ctypes.byref(kcfg), emb.sdre_ws, emb.kf_ws,
                          ctypes.byref(out))
    wall = time.perf_counter() - wall0
    del keep
    if progress is not None:
        progress(1.0)
    st = emb.stats()
    stats = {k: v for k, v in st.items() if has_f or not k.startswith("filter_")}
    eqs = ("sdre", "filter") if has_f else ("sdre",)
    stats["care_solves"] = sum(st[f"{e}_care_solves"] for e in eqs)
    stats["care_failures"] = sum(st[f"{e}_care_failures"] for e in eqs)
    stats["care_fallbacks"] = sum(st[f"{e}_care_{k}"] for e in eqs for k in ("held", "initial", "regularized",
                                                                              "retried"))
    stats["solver"] = "fast (C closed loop on NAME_sdre.c)" + (" + scipy retry" if scipy_retry else "")
    if code:
        k = int(out.n_recorded)
        partial = Run(case=case, loop="sampled-c", t=t[:k].copy(), u=u[:k].copy(), x=x[:k].copy(), x_ref=x_ref,
                      state_names=tuple(model.state_names), xhat=xh[:k].copy() if has_f else None,
                      y=y[:k, : len(idx)].copy() if has_f else None, measured=tuple(int(i) for i in idx),
                      stats={**stats, "stopped_at_s": float(out.stop_at)}, wall_s=wall)
        _raise_stop(code, out, opts, regulator.fallback if code != STOP_FILTER else estimator.fallback, model,
                    stop_x.copy(), step_x.copy(), partial, has_f,
                    lambda: sampled_divergence_advice(model, regulator, estimator, x0, xhat0, x_ref,
                                                      float(out.stop_at), opts))
    stats.update(_pointwise_checks(model, emb, scfg, float(regulator.alpha),
                                   np.asarray(estimator.h, dtype=float) if has_f else None,
                                   xh if has_f else x, x_ref, t, opts))
    return Run(case=case, loop="sampled-c", t=t, u=u, x=x, x_ref=x_ref, state_names=tuple(model.state_names),
               xhat=xh if has_f else None, y=y[:, : len(idx)] if has_f else None, measured=tuple(int(i) for i in idx),
               stats=stats, wall_s=wall)


def _raise_stop(code: int, out, opts: LoopOptions, fallback: str, model, stop_x: np.ndarray, step_x: np.ndarray,
                partial: Run, estimated: bool, advice: Callable[[], str]) -> None:
    """Raise the error of a stopped run with ``.partial``; a SimulationError carries ``kind``: "diverged"
    (the state or estimate left the envelope or became non-finite), "care_failed" (no gain to apply) or
    "left_validity" (:class:`ModelValidityError`, the state left the model's validity region). *advice*
    gives what a diverged run should change (:func:`flmgen.sim.loops.sampled_divergence_advice`)."""
    try:
        _raise_validity(code, out, model, stop_x, step_x, estimated)
        _raise_stop_message(code, out, opts, fallback, advice)
    except SimulationError as exc:
        status = int(out.step_status)
        if isinstance(exc, ModelValidityError):
            exc.kind = "left_validity"
        else:
            exc.kind = "care_failed" if code in (3, 4) and status in (STATUS["NO_GAIN"], STATUS["FAILED"]) \
                else "diverged"
        exc.partial = partial
        raise


def _raise_validity(code: int, out, model, stop_x: np.ndarray, step_x: np.ndarray, estimated: bool) -> None:
    """Raise ModelValidityError for stop 5 (the plant's NAME_f at an RK4 stage *stop_x* of the step from
    *step_x*) and for a step that returned MASS_NOT_PD (the controller's state is the estimate when the
    loop has a filter)."""
    at = float(out.stop_at)
    if code == STOP_MASS_NOT_PD:
        where = "" if np.array_equal(stop_x, step_x) else "an RK4 stage, "
    elif code in (STOP_CONTROLLER, STOP_FILTER) and int(out.step_status) == STATUS["MASS_NOT_PD"]:
        where = "the estimate " if code == STOP_FILTER or estimated else ""
    else:
        return
    cause = mass_cause(model, stop_x, where)
    if cause is None:  # the step failed in a filter RK4 stage, not at the state it was given
        step = "controller" if code == STOP_CONTROLLER else "Kalman filter"
        cause = (f"the SDRE {step} step met a state where the mass matrix M(q) is not positive definite, "
                 f"integrating from {where}{state_text(model.state_names, stop_x)}")
    if code == STOP_MASS_NOT_PD and not np.array_equal(stop_x, step_x):
        cause += f"; the RK4 step started at {state_text(model.state_names, step_x)}"
    raise ModelValidityError(f"the state left the model's validity region at t = {at:.6g} s ({cause})",
                             state=stop_x, t=at)


def _raise_stop_message(code: int, out, opts: LoopOptions, fallback: str, advice: Callable[[], str]) -> None:
    at = float(out.stop_at)
    status = int(out.step_status)
    if code in (1, 2):
        what = "the sampled loop" if code == 1 else "the filter estimate"
        raise SimulationError(f"{what} diverged at t = {at:.4g} s (state non-finite or outside the envelope). "
                              + advice())
    what = "the SDRE Riccati solve" if code == 3 else "the filter Riccati solve"
    if status == STATUS["NO_GAIN"]:
        raise SimulationError(f"{what} failed at t = {at:.4g} s and there is no gain to hold")
    if status == STATUS["FAILED"]:
        raise SimulationError(f"{what} failed at t = {at:.4g} s (fallback {fallback!r}; use 'hold' or "
                              "'regularize' to continue with a held or regularised gain)")
    if status in (STATUS["NAN_INPUT"], STATUS["NONFINITE_RESULT"]):
        raise SimulationError(f"{what} met a non-finite value at t = {at:.4g} s "
                              f"({STATUS_NAMES[status]}): the loop diverged. " + advice())
    if status in (STATUS["BAD_CONFIG"], STATUS["BAD_ARGUMENT"]):
        raise ParameterError(f"{what}: the compiled step rejected its configuration ({STATUS_NAMES[status]}): it "
                             "needs R > 0, weights >= 0, finite alpha, V symmetric positive definite, W >= 0 "
                             "(see NAME_sdre.h); fix them, or use the Python loop (--solver scipy)")
    raise SimulationError(f"{what} stopped at t = {at:.4g} s with status {STATUS_NAMES.get(status, status)}")
