"""The fast path: the whole sampled closed loop (plant, SDRE controller, SDRE Kalman filter) in C.

:func:`run_sampled_fast` takes the same arguments as
:func:`flmgen.loops.run_sampled` and returns the same :class:`flmgen.loops.Run`.
It runs ``flmgen/csrc/fastloop.c`` compiled together with the model's
generated ``NAME.c`` and the certified CARE solver (``care.c``, with
``CARE_NMAX`` set to the model's state count). Noise is drawn in Python from
the same generator in the same order as the Python loop, so both paths see
identical noise; they differ only by the Riccati solver's rounding and
tolerances.

Supported: the "hold" fallback (a failed solve keeps the last gain) and
weights / filter designs of :mod:`flmgen.sdre` and :mod:`flmgen.kalman`.
Pointwise controllability / observability checks are evaluated afterwards in
Python on the recorded estimates (every ``check_every_s``), not inside the loop;
their gains are solved by the regulator's own solver, outside the C counts.
"""

from __future__ import annotations

import ctypes
import time
from importlib import resources
from pathlib import Path

import numpy as np

from flmgen.cbuild import build_shared
from flmgen.checks import PointwiseChecks
from flmgen.errors import ModelError, ParameterError, SimulationError
from flmgen.kalman import NO_NOISE
from flmgen.loops import LoopOptions, Run

_D = ctypes.c_double
_DP = ctypes.POINTER(ctypes.c_double)
_IP = ctypes.POINTER(ctypes.c_int)
F_FN = ctypes.CFUNCTYPE(None, _DP, _D, _DP)
SDC_FN = ctypes.CFUNCTYPE(None, _DP, _D, _DP, _DP)


class _Config(ctypes.Structure):
    _fields_ = [("ns", ctypes.c_int), ("n_steps", ctypes.c_int), ("substeps", ctypes.c_int),
                ("rec_every", ctypes.c_int), ("gain_every", ctypes.c_int), ("dt", _D),
                ("r", _D), ("alpha", _D), ("q0", _DP), ("q2", _DP), ("weights_on_error", ctypes.c_int),
                ("x_ref", _DP), ("x0", _DP), ("has_umax", ctypes.c_int), ("u_max", _D),
                ("has_filter", ctypes.c_int), ("p", ctypes.c_int), ("idx", _IP), ("vdiag", _DP), ("w", _D),
                ("noise_identity", ctypes.c_int), ("xhat0", _DP), ("noise", _DP),
                ("has_torque_noise", ctypes.c_int), ("max_angle_error", _D), ("max_delta", _D)]


class _Output(ctypes.Structure):
    _fields_ = [("t", _DP), ("u", _DP), ("x", _DP), ("xhat", _DP), ("y", _DP),
                ("sdre_solves", ctypes.c_long), ("sdre_failures", ctypes.c_long),
                ("filter_solves", ctypes.c_long), ("filter_failures", ctypes.c_long),
                ("sdre_fallback_methods", ctypes.c_int), ("filter_fallback_methods", ctypes.c_int),
                ("worst_residual", _D), ("diverged", ctypes.c_int), ("diverged_at", _D)]


_LIBS: dict = {}


def _library(folder: Path, name: str, ns: int):
    """The compiled loop for this model, keyed by the library's content hash (a
    regenerated model gets a new library)."""
    csrc = Path(str(resources.files("flmgen.csrc")))
    source = folder / f"{name}.c"
    if not source.is_file():
        raise ModelError(f"{folder} has no C source {source.name}; the fast path needs a generated model")
    path = build_shared([source, csrc / "care.c", csrc / "fastloop.c"], f"{name}_fastloop",
                        flags=("-std=c99", "-O2", f"-DCARE_NMAX={ns}"), include_dirs=[csrc])
    key = str(path)
    if key not in _LIBS:
        lib = ctypes.CDLL(key)
        lib.fl_run_sampled.restype = ctypes.c_int
        lib.fl_run_sampled.argtypes = [ctypes.POINTER(_Config), F_FN, SDC_FN, ctypes.c_void_p,
                                       ctypes.POINTER(_Output)]
        lib.fl_workspace_bytes.restype = ctypes.c_ulong
        f = ctypes.cast(lib[f"{name}_f"], F_FN)
        sdc = ctypes.cast(lib[f"{name}_sdc"], SDC_FN)
        ws = ctypes.create_string_buffer(lib.fl_workspace_bytes())
        _LIBS[key] = (lib, f, sdc, ws)
    return _LIBS[key]


def _p(a: np.ndarray, kind=_DP):
    return a.ctypes.data_as(kind)


def draw_noise(rng: np.random.Generator, n_steps: int, sensor_std: np.ndarray, torque_std: float) -> np.ndarray:
    """Pre-scaled noise in the order :func:`flmgen.loops.run_sampled` draws it.

    Per step k < n_steps: the sensor values (if any), then the torque value (if
    torque_std > 0); at k = n_steps the sensor values only.
    """
    p = len(sensor_std)
    has_w = torque_std > 0
    per = p + int(has_w)
    z = rng.standard_normal(n_steps * per + p)
    scale = np.concatenate([sensor_std, [torque_std] if has_w else []])
    block = (z[: n_steps * per].reshape(n_steps, per) * scale).ravel()
    return np.ascontiguousarray(np.concatenate([block, z[n_steps * per:] * sensor_std]))


def _pointwise_checks(model, regulator, estimator, states, x_ref, t, opts: LoopOptions) -> dict:
    """PBH margins and the fastest closed-loop pole at recorded states every ``check_every_s``."""
    checks = PointwiseChecks()
    step = max(1, int(round(opts.check_every_s / max(t[1] - t[0], 1e-300)))) if len(t) > 1 else 1
    for k in range(0, len(t), step):
        xk = states[k]
        checks.update(model, xk, regulator.alpha, regulator.gain(xk, x_ref),
                      estimator.h if estimator is not None else None)
    return checks.as_dict()


def run_sampled_fast(model, regulator, x_ref, duration: float, x0=None, estimator=None, xhat0=None,
                     noise=NO_NOISE, rng=None, options: LoopOptions = LoopOptions(), progress=None,
                     case: str = "sdre") -> Run:
    """Compiled equivalent of :func:`flmgen.loops.run_sampled` (see the module docstring)."""
    opts = options
    if model.folder is None:
        raise ModelError(f"model {model.name!r} has no generated folder with C sources; the fast path needs one")
    if regulator.fallback != "hold" or (estimator is not None and estimator.fallback != "hold"):
        raise ParameterError("the fast path supports the 'hold' CARE fallback only")
    if estimator is not None and estimator.alpha != regulator.alpha:
        raise ParameterError("the fast path uses one SDC parameterisation for regulator and filter")
    ns = model.n_states
    lib, f, sdc, ws = _library(Path(model.folder), model.name, ns)
    rng = np.random.default_rng(0) if rng is None else rng
    n_steps = int(round(duration * opts.control_rate_hz))
    rec_every = max(1, int(round(opts.control_rate_hz / opts.record_rate_hz)))
    n_rec = n_steps // rec_every + 1
    has_f = estimator is not None
    idx = np.array(estimator.indices if has_f else [], dtype=np.intc)
    sens_std = noise.sensor_std(tuple(int(i) for i in idx)) if has_f else np.zeros(0)
    torque_std = float(np.sqrt(noise.torque_psd * opts.control_rate_hz))
    noise_arr = draw_noise(rng, n_steps, np.asarray(sens_std, dtype=float), torque_std)

    x_ref = np.ascontiguousarray(x_ref, dtype=float)
    x0 = np.zeros(ns) if x0 is None else np.ascontiguousarray(x0, dtype=float)
    xhat0 = np.zeros(ns) if xhat0 is None else np.ascontiguousarray(xhat0, dtype=float)
    w8 = regulator.weights
    q0 = np.ascontiguousarray(w8.base, dtype=float)
    q2 = np.ascontiguousarray(w8.gain, dtype=float)
    vdiag = np.ascontiguousarray(np.diag(estimator.v) if has_f else np.ones(1), dtype=float)
    keep = (x_ref, x0, xhat0, q0, q2, vdiag, idx, noise_arr)  # alive during the call

    cfg = _Config(ns=ns, n_steps=n_steps, substeps=opts.substeps, rec_every=rec_every,
                  gain_every=opts.gain_every, dt=1.0 / opts.control_rate_hz, r=float(w8.r),
                  alpha=float(regulator.alpha), q0=_p(q0), q2=_p(q2),
                  weights_on_error=int(w8.on == "error"), x_ref=_p(x_ref), x0=_p(x0),
                  has_umax=int(opts.u_max is not None), u_max=float(opts.u_max or 0.0),
                  has_filter=int(has_f), p=len(idx), idx=_p(idx, _IP) if has_f else None, vdiag=_p(vdiag),
                  w=float(estimator.design.w) if has_f else 0.0,
                  noise_identity=int(has_f and estimator.design.noise_input == "identity"),
                  xhat0=_p(xhat0), noise=_p(noise_arr), has_torque_noise=int(torque_std > 0),
                  max_angle_error=float(opts.max_angle_error),
                  max_delta=float(opts.max_delta_fraction * float(model.params.get("length", 1.0))))
    t = np.empty(n_rec)
    u = np.empty(n_rec)
    x = np.empty((n_rec, ns))
    xh = np.empty((n_rec, ns)) if has_f else np.empty((1, ns))
    y = np.empty((n_rec, max(len(idx), 1)))
    out = _Output(t=_p(t), u=_p(u), x=_p(x), xhat=_p(xh), y=_p(y))
    wall0 = time.perf_counter()
    code = lib.fl_run_sampled(ctypes.byref(cfg), f, sdc, ws, ctypes.byref(out))
    wall = time.perf_counter() - wall0
    del keep
    if progress is not None:
        progress(1.0)
    if code:
        what = {1: "the sampled loop", 2: "the filter estimate", 3: "the first Riccati solve"}[code]
        if code == 3:
            raise SimulationError(f"{what} failed at t = {out.diverged_at:.4g} s and there is no gain to hold")
        raise SimulationError(
            f"{what} diverged at t = {out.diverged_at:.4g} s (state non-finite or outside the envelope). "
            f"The sampled loop runs at {opts.control_rate_hz:g} Hz; raise the control rate "
            f"(--control-rate, e.g. {max(10000.0, 2 * opts.control_rate_hz):.0f}).")
    stats = {
        "sdre_care_solves": int(out.sdre_solves), "sdre_care_failures": int(out.sdre_failures),
        "filter_care_solves": int(out.filter_solves), "filter_care_failures": int(out.filter_failures),
        "care_solves": int(out.sdre_solves + out.filter_solves),
        "care_failures": int(out.sdre_failures + out.filter_failures),
        "care_fallbacks": int(out.sdre_failures + out.filter_failures),
        "care_cold_restarts": int(out.sdre_fallback_methods + out.filter_fallback_methods),
        "care_worst_relative_residual": float(out.worst_residual),
        "solver": "fast (C closed loop)",
    }
    stats.update(_pointwise_checks(model, regulator, estimator, xh if has_f else x, x_ref, t, opts))
    return Run(case=case, loop="sampled-c", t=t, u=u, x=x, x_ref=x_ref, state_names=tuple(model.state_names),
               xhat=xh if has_f else None, y=y[:, : len(idx)] if has_f else None, measured=tuple(int(i) for i in idx),
               stats=stats, wall_s=wall)
