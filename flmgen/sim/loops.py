"""Closed-loop simulation: a sampled (zero-order-hold) loop and a continuous loop.

Sampled loop (:func:`run_sampled`, the default)
    At each control instant ``t_k = k / rate`` the sensors are read (plus
    seeded noise), the SDRE gain (eq. 15-16) and, in the filter cases, the
    Kalman gain (eq. 20-21) are computed at the current estimate; the torque
    is held over ``[t_k, t_k+1)`` while the plant and the filter ODE (eq. 20,
    the measurement held too) are integrated by ``substeps`` classical RK4
    steps. The paper's weights put a closed-loop pole near -1e3 rad/s at
    rest, and the state-dependent weights push it to about -4.6e3 rad/s in
    the first milliseconds of the step (the hub, light next to the beam,
    spins up at once). On the default model (sdre case, ``bench/bench_sampling.py``)
    the ZOH loop diverges at 2 and 3 kHz, is bounded but off by up to 4.6 N m
    at 4 kHz and 0.11 N m at 5 kHz; the default is 10 kHz with one RK4 step
    per sample (``|lambda h| < 0.5``, torque within ~4e-3 N m of the continuous
    loop).

Continuous loop (:func:`run_continuous`)
    The control (and filter gain) are evaluated inside the integrator's
    right-hand side; scipy's LSODA (stiffness-switching, finite-difference
    Jacobian) integrates the stiff closed loop; CARE warm starts are turned
    off there (the right-hand side must be a function of the state alone).
    Noise-free only (white noise has no meaning inside an adaptive ODE
    solver): the reference the sampled loop is validated against, and the
    default for the noise-free ``sdre`` case (8 s in ~3 s with the C CARE).

The torques are a vector (NU,) for every model (``Run.u`` (K, NU)), the torque disturbance is drawn
per joint (NU values per sample, after the sensor values), and the envelope covers every joint
angle and every link's modes (the model's :class:`flmgen.model.layout.Layout`).

A run whose state leaves a sane envelope (non-finite, a joint-angle error above
``max_angle_error``, a modal coordinate above ``max_delta_fraction`` of the
shortest link's length) stops with :class:`flmgen.errors.SimulationError` saying when,
and what to change (a control rate computed from the loop's linearisation,
:mod:`flmgen.sim.rate_advice`). A run whose state leaves the model's validity
region (the mass matrix M(q) not positive definite) stops with
:class:`flmgen.errors.ModelValidityError`. Either error carries the rows
recorded up to the stop as ``partial`` (a :class:`Run`).

The continuous loop has an evaluation budget: it may evaluate its right-hand
side at most :data:`EVALUATIONS_PER_SAMPLE` times per control sample of the
sampled loop at the same ``--control-rate`` (what that loop's RK4 would use),
and at least :data:`MIN_EVALUATIONS` times; and it stalls when its last
:data:`STALL_WINDOW` steps advanced less than that many times
:data:`STALL_FRACTION` of a control period. A closed loop the adaptive solver
cannot make progress on (steps shrinking to nothing: stiff, non-smooth, or
outside the model's validity region) stops with a SimulationError naming the
step size it reached, instead of running for ever.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, Radau
from threadpoolctl import threadpool_limits

from flmgen.control.care_policy import care_totals
from flmgen.control.checks import PointwiseChecks
from flmgen.control.kalman import NO_NOISE, SDREKalmanFilter, TrueNoise
from flmgen.control.sdre import SDRERegulator
from flmgen.errors import FlmgenError, ModelValidityError, ParameterError, SimulationError
from flmgen.model.validity import DEFLECTION_WARN_RATIO, deflection_ratio, validity_message
from flmgen.sim.rate_advice import divergence_advice, loop_pieces

Progress = Callable[[float], None]


@dataclass(frozen=True)
class LoopOptions:
    """Integration and sampling settings.

    Parameters
    ----------
    control_rate_hz : float
        ZOH rate of the sampled loop (and the sensor / noise rate), Hz.
    substeps : int
        RK4 steps per control interval in the sampled loop.
    record_rate_hz : float
        Rate of the recorded trajectory (CSV, figures, metrics), Hz.
    gain_every : int
        Recompute the SDRE and Kalman gains every this many control samples
        (1 = every sample, the paper's law; larger trades accuracy for speed).
    u_max : float or None
        Input saturation, ``|u_i| <= u_max`` in each input's own unit (N m for a torque, V for a motor's
        armature voltage; ``flmgen simulate --limit``); None = none (the paper has none).
    method, rtol, atol : continuous loop's solve_ivp settings.
    check_every_s : float
        Period of the pointwise controllability / observability checks, s.
    max_angle_error, max_delta_fraction : divergence envelope (rad, fraction of L).
    """

    control_rate_hz: float = 10000.0
    substeps: int = 1
    record_rate_hz: float = 500.0
    gain_every: int = 1
    u_max: float | None = None
    method: str = "LSODA"
    rtol: float = 1e-6
    atol: float = 1e-9
    check_every_s: float = 0.05
    max_angle_error: float = 10.0
    max_delta_fraction: float = 0.5

    def __post_init__(self) -> None:
        _real("control rate (--control-rate)", self.control_rate_hz, 0.0, MAX_CONTROL_RATE_HZ, "Hz")
        _real("record rate (--record-rate)", self.record_rate_hz, 0.0, MAX_CONTROL_RATE_HZ, "Hz")
        _integer("substeps (--substeps)", self.substeps, 1, MAX_SUBSTEPS)
        _integer("gain_every", self.gain_every, 1, None)
        if self.record_rate_hz > self.control_rate_hz:
            raise ParameterError(f"record rate (--record-rate) {self.record_rate_hz:g} Hz cannot exceed the control "
                                 f"rate (--control-rate) {self.control_rate_hz:g} Hz")
        if self.u_max is not None:
            _real("input limit (--limit)", self.u_max, 0.0, None, "")
        if not isinstance(self.method, str):
            raise ParameterError(f"method must be a solve_ivp method name, got {self.method!r}")
        for what, value in (("rtol", self.rtol), ("atol", self.atol), ("check_every_s", self.check_every_s),
                            ("max_angle_error", self.max_angle_error),
                            ("max_delta_fraction", self.max_delta_fraction)):
            _real(what, value, 0.0, None, "")


#: highest accepted control (and record) rate, Hz
MAX_CONTROL_RATE_HZ = 1e7
#: most RK4 steps per control sample
MAX_SUBSTEPS = 1000
#: longest accepted simulated time, s
MAX_DURATION_S = 1e6
#: most recorded samples of a run (the recorded arrays are held in memory)
MAX_RECORDED = 2_000_000
#: the continuous loop's right-hand-side budget per control sample of the sampled loop at the
#: same rate (its RK4 uses 4 per substep); the paper's scenario needs ~0.06 at 10 kHz
EVALUATIONS_PER_SAMPLE = 4
#: the continuous loop's budget is at least this many right-hand-side evaluations
MIN_EVALUATIONS = 20_000
#: the continuous loop stalls when its last STALL_WINDOW steps advanced less than STALL_WINDOW times
#: STALL_FRACTION of the control period (the paper's scenario: its mean step is ~27 control periods)
STALL_WINDOW = 1000
STALL_FRACTION = 1e-3


def _real(what: str, value: object, low: float, high: float | None, unit: str) -> float:
    """*value* as a finite float with low < value <= high, else a ParameterError naming *what*."""
    unit = f" {unit}" if unit else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{what} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{what} must be finite, got {v!r}")
    if not v > low:
        raise ParameterError(f"{what} must be > {low:g}{unit}, got {v:g}")
    if high is not None and v > high:
        raise ParameterError(f"{what} must be at most {high:g}{unit}, got {v:g}")
    return v


def _integer(what: str, value: object, low: int, high: int | None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ParameterError(f"{what} must be an integer, got {value!r}")
    if value < low or (high is not None and value > high):
        bound = f"between {low} and {high}" if high is not None else f"at least {low}"
        raise ParameterError(f"{what} must be {bound}, got {value}")
    return int(value)


def check_duration(duration: object, options: LoopOptions) -> float:
    """Validate a run's *duration* (s) against *options*; return it as a float.

    The duration must be finite, positive and at most :data:`MAX_DURATION_S`;
    it must hold at least one control sample and give at least two recorded
    samples (in both loops), and no more than :data:`MAX_RECORDED`.

    Raises
    ------
    ParameterError
        Naming the option (``--duration``, ``--control-rate``, ``--record-rate``).
    """
    d = _real("duration (--duration)", duration, 0.0, MAX_DURATION_S, "s")
    steps = int(round(d * options.control_rate_hz))
    if steps < 1:
        raise ParameterError(f"duration (--duration) {d:g} s holds no control sample at --control-rate "
                             f"{options.control_rate_hz:g} Hz; lengthen the run or raise the rate")
    rec_every = max(1, int(round(options.control_rate_hz / options.record_rate_hz)))
    recorded = min(steps // rec_every, int(round(d * options.record_rate_hz))) + 1
    if recorded < 2:
        raise ParameterError(f"duration (--duration) {d:g} s gives fewer than 2 recorded samples at --record-rate "
                             f"{options.record_rate_hz:g} Hz; lengthen the run or raise --record-rate")
    if max(steps // rec_every, int(round(d * options.record_rate_hz))) + 1 > MAX_RECORDED:
        raise ParameterError(f"duration (--duration) {d:g} s at --record-rate {options.record_rate_hz:g} Hz records "
                             f"more than {MAX_RECORDED} samples; lower --record-rate or shorten the run")
    return d


@dataclass
class Run:
    """A recorded closed-loop run. Arrays are indexed by record sample ``k``."""

    case: str
    loop: str
    t: np.ndarray  # (K,) s
    u: np.ndarray  # (K, n_inputs) N m
    x: np.ndarray  # (K, n_states) true state
    x_ref: np.ndarray  # (n_states,)
    state_names: tuple[str, ...]
    xhat: np.ndarray | None = None  # (K, n_states) estimate
    y: np.ndarray | None = None  # (K, n_y) measurement incl. noise
    measured: tuple[int, ...] = ()
    stats: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def head(self, n: int) -> Run:
        """The first *n* recorded samples of this run (a new Run; the arrays are views)."""
        cut = (lambda a: None if a is None else a[:n])
        return Run(case=self.case, loop=self.loop, t=self.t[:n], u=self.u[:n], x=self.x[:n], x_ref=self.x_ref,
                   state_names=self.state_names, xhat=cut(self.xhat), y=cut(self.y), measured=self.measured,
                   stats=dict(self.stats), wall_s=self.wall_s)


def _stopped(exc: SimulationError, t: float, partial: Run) -> SimulationError:
    """*exc* as the error a loop raises: a validity failure reworded with its time, the rows recorded
    so far attached as ``partial``."""
    if isinstance(exc, ModelValidityError) and exc.t is None:
        return ModelValidityError(validity_message(t, exc), state=exc.state, t=t, partial=partial)
    exc.partial = partial
    return exc


def _check_envelope(model, x, x_ref, t, opts: LoopOptions, what: str, advice: Callable[[], str]) -> None:
    lay = model.layout
    joints, modes = list(lay.joint_states), list(lay.mode_states)
    bad = None
    if not np.all(np.isfinite(x)):
        bad = "the state became non-finite"
    elif np.abs(x[joints] - x_ref[joints]).max() > opts.max_angle_error:
        bad = f"the joint angle error reached {np.abs(x[joints] - x_ref[joints]).max():.3g} rad"
    elif modes and np.abs(x[modes]).max() > opts.max_delta_fraction * lay.shortest_link:
        bad = f"a modal coordinate reached {np.abs(x[modes]).max():.3g} m"
    if bad:
        raise SimulationError(f"{what} diverged at t = {t:.4g} s: {bad}. {advice()}")


def _rk4(fun, z, h):
    k1 = fun(z)
    k2 = fun(z + 0.5 * h * k1)
    k3 = fun(z + 0.5 * h * k2)
    k4 = fun(z + h * k3)
    return z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _collect_stats(reg_data, est_data, checks) -> dict:
    """The run's CARE counters (schema of :mod:`flmgen.control.care_policy`) and pointwise checks."""
    stats = {"sdre": reg_data.stats}
    if est_data is not None:
        stats["filter"] = est_data.stats
    st = care_totals(stats)
    st.update(checks.as_dict())
    return st


def run_sampled(
    model,
    regulator: SDRERegulator,
    x_ref: np.ndarray,
    duration: float,
    x0: np.ndarray | None = None,
    estimator: SDREKalmanFilter | None = None,
    xhat0: np.ndarray | None = None,
    noise: TrueNoise = NO_NOISE,
    rng: np.random.Generator | None = None,
    options: LoopOptions = LoopOptions(),
    progress: Progress | None = None,
    case: str = "sdre",
) -> Run:
    """Simulate the ZOH loop (see module docstring).

    Parameters
    ----------
    model : flmgen.model.loader.Model
    regulator : SDRERegulator
    x_ref : ndarray (n_states,)
        Reference state (the paper: theta = 1.57 rad, the rest 0).
    duration : float
        Simulated time, s.
    x0, xhat0 : ndarray (n_states,), optional
        True initial state and initial estimate (default rest at the origin).
    estimator : SDREKalmanFilter, optional
        None = full-state feedback from the true state (the "sdre" case).
    noise : TrueNoise
        Torque disturbance and sensor noise; drawn from *rng*.
    rng : numpy.random.Generator, optional
        Default ``default_rng(0)``.
    progress : callable(fraction), optional

    Returns
    -------
    Run
    """
    opts = options
    check_duration(duration, opts)
    ns = model.n_states
    lay = model.layout
    nu = lay.n_inputs
    joints = np.array(lay.joint_states)
    x_ref = np.asarray(x_ref, dtype=float)
    x = np.zeros(ns) if x0 is None else np.array(x0, dtype=float)
    rng = np.random.default_rng(0) if rng is None else rng
    dt = 1.0 / opts.control_rate_hz
    n_steps = int(round(duration * opts.control_rate_hz))
    rec_every = max(1, int(round(opts.control_rate_hz / opts.record_rate_hz)))
    n_rec = n_steps // rec_every + 1
    check_every = max(1, int(round(opts.check_every_s * opts.control_rate_hz)))
    h = dt / opts.substeps
    has_f = estimator is not None
    idx = list(estimator.indices) if has_f else []
    xhat = (np.zeros(ns) if xhat0 is None else np.array(xhat0, dtype=float)) if has_f else x
    sens_std = noise.sensor_std(tuple(idx), lay.encoder_states) if has_f else np.zeros(0)
    torque_std = float(np.sqrt(noise.torque_psd * opts.control_rate_hz))

    t_rec = np.empty(n_rec)
    u_rec = np.empty((n_rec, nu))
    x_rec = np.empty((n_rec, ns))
    xh_rec = np.empty((n_rec, ns)) if has_f else None
    y_rec = np.empty((n_rec, len(idx))) if has_f else None
    checks = PointwiseChecks()

    def advice():
        return sampled_divergence_advice(model, regulator, estimator, x0, xhat0, x_ref, (k + 1) * dt, opts)

    reg_data = regulator.new_data()
    est_data = estimator.new_data() if has_f else None
    gain = kf = None
    w = np.zeros(nu)
    y = np.zeros(len(idx))
    wall0 = time.perf_counter()
    last_prog = -1

    if has_f:

        def fun(z, u_, w_, y_, kf_):
            xs, xh = z[:ns], z[ns:]
            out = np.empty(2 * ns)
            out[:ns] = model.f(xs, u_ + w_)
            out[ns:] = estimator.derivative(xh, u_, y_, kf_)
            return out

    else:

        def fun(z, u_, w_, y_, kf_):
            return model.f(z, u_ + w_)

    def make_run(n: int, wall_s: float) -> Run:
        run = Run(case=case, loop="sampled", t=t_rec, u=u_rec, x=x_rec, x_ref=x_ref,
                  state_names=tuple(model.state_names), xhat=xh_rec, y=y_rec, measured=tuple(idx),
                  stats=_collect_stats(reg_data, est_data, checks), wall_s=wall_s)
        return run if n == n_rec else run.head(n)

    z = np.concatenate([x, xhat]) if has_f else x.copy()
    with threadpool_limits(limits=1):
        k = 0
        try:
            for k in range(n_steps + 1):
                x = z[:ns]
                xhat = z[ns:] if has_f else x
                if has_f:
                    y = x[idx] + sens_std * rng.standard_normal(len(idx))
                if k % opts.gain_every == 0:
                    gain = regulator.gain(xhat, x_ref, reg_data)
                    if has_f:
                        kf = estimator.gain(xhat, est_data)
                u = regulator.torque(gain, xhat, x_ref, reg_data)
                if opts.u_max is not None:
                    u = np.clip(u, -opts.u_max, opts.u_max)
                if k % check_every == 0:
                    checks.update(model, xhat, regulator.alpha, gain, estimator.h if has_f else None)
                if k % rec_every == 0:
                    j = k // rec_every
                    t_rec[j] = k * dt
                    u_rec[j] = u
                    x_rec[j] = x
                    if has_f:
                        xh_rec[j] = xhat
                        y_rec[j] = y
                if k == n_steps:
                    break
                w = torque_std * rng.standard_normal(nu) if torque_std > 0 else np.zeros(nu)
                for _ in range(opts.substeps):
                    z = _rk4(lambda zz: fun(zz, u, w, y, kf), z, h)
                angle_ok = np.abs(z[joints] - x_ref[joints]).max() <= opts.max_angle_error and (
                    not has_f or np.abs(z[ns + joints] - x_ref[joints]).max() <= opts.max_angle_error)
                if not (np.isfinite(z).all() and angle_ok):
                    _check_envelope(model, z[:ns], x_ref, (k + 1) * dt, opts, "the sampled loop", advice)
                    if has_f:
                        _check_envelope(model, z[ns:], x_ref, (k + 1) * dt, opts, "the filter estimate", advice)
                if k % 64 == 0:  # modal coordinates move slowly; check them every 64 samples
                    _check_envelope(model, z[:ns], x_ref, (k + 1) * dt, opts, "the sampled loop", advice)
                    if has_f:
                        _check_envelope(model, z[ns:], x_ref, (k + 1) * dt, opts, "the filter estimate", advice)
                if progress is not None:
                    pct = (100 * k) // n_steps
                    if pct != last_prog:
                        last_prog = pct
                        progress(k / n_steps)
        except SimulationError as exc:
            partial = make_run(min(n_rec, k // rec_every + 1), time.perf_counter() - wall0)
            err = _stopped(exc, k * dt, partial)
            if err is exc:
                raise
            raise err from exc
    wall = time.perf_counter() - wall0
    if progress is not None:
        progress(1.0)
    return make_run(n_rec, wall)


def run_continuous(
    model,
    regulator: SDRERegulator,
    x_ref: np.ndarray,
    duration: float,
    x0: np.ndarray | None = None,
    estimator: SDREKalmanFilter | None = None,
    xhat0: np.ndarray | None = None,
    options: LoopOptions = LoopOptions(),
    progress: Progress | None = None,
    case: str = "sdre",
) -> Run:
    """Simulate the loop with the control evaluated inside the integrator (noise-free).

    Parameters are those of :func:`run_sampled` (no noise); the trajectory is
    integrated by ``solve_ivp(method=options.method)`` and recorded at
    ``options.record_rate_hz`` (the torque recomputed at the recorded states).
    """
    opts = options
    check_duration(duration, opts)
    ns = model.n_states
    nu = model.n_inputs
    x_ref = np.asarray(x_ref, dtype=float)
    x = np.zeros(ns) if x0 is None else np.array(x0, dtype=float)
    has_f = estimator is not None
    idx = list(estimator.indices) if has_f else []
    xhat = (np.zeros(ns) if xhat0 is None else np.array(xhat0, dtype=float)) if has_f else None
    z0 = np.concatenate([x, xhat]) if has_f else x
    checks = PointwiseChecks()
    # Per-run workspaces without warm starts: an adaptive integrator needs a
    # right-hand side that is a function of the state, not of the solve history.
    reg_data = regulator.new_data(warm_start=False)
    est_data = estimator.new_data(warm_start=False) if has_f else None
    budget = max(MIN_EVALUATIONS, int(EVALUATIONS_PER_SAMPLE * duration * opts.control_rate_hz))
    count = {"rhs": 0}

    def control(zz):
        xs = zz[:ns]
        xh = zz[ns:] if has_f else xs
        u = regulator.control(xh, x_ref, reg_data)
        if opts.u_max is not None:
            u = np.clip(u, -opts.u_max, opts.u_max)
        return u, xs, xh

    def rhs(t, zz):
        count["rhs"] += 1
        if not np.all(np.isfinite(zz)):
            raise SimulationError(f"the continuous loop diverged at t = {t:.4g} s: the state became non-finite")
        u, xs, xh = control(zz)
        if not has_f:
            return model.f(xs, u)
        kf = estimator.gain(xh, est_data)
        return np.concatenate([model.f(xs, u), estimator.derivative(xh, u, xs[idx], kf)])

    n_rec = int(round(duration * opts.record_rate_hz)) + 1
    t_eval = np.linspace(0.0, duration, n_rec)
    z = np.empty((n_rec, z0.size))
    z[0] = z0
    u_rec = np.empty((n_rec, nu))
    done = 1  # recorded rows
    method = _ivp_method(opts.method)
    wall0 = time.perf_counter()

    def make_run(n: int, stats: dict) -> Run:
        x_rec = z[:n, :ns]
        return Run(case=case, loop="continuous", t=t_eval[:n], u=u_rec[:n], x=x_rec.copy(), x_ref=x_ref,
                   state_names=tuple(model.state_names), xhat=z[:n, ns:].copy() if has_f else None,
                   y=x_rec[:, idx].copy() if has_f else None, measured=tuple(idx), stats=stats,
                   wall_s=time.perf_counter() - wall0)

    def record_torques(n: int, partial: bool = False) -> int:
        """Torques of the first *n* rows, with the envelope check; returns the rows done. After the
        integration, on the same workspace, as they were always computed: the solver's workspace
        carries its last factorisation, so interleaving these solves with the integration's would
        change the trajectory in its last digits. *partial*: stop at the first row that fails."""
        for j in range(n):
            try:
                u_rec[j], xs, _ = control(z[j])
                _check_envelope(model, xs, x_ref, t_eval[j], opts, "the continuous loop",
                                lambda: "Check the weights and the model (no sampling rate to raise here).")
            except (SimulationError, ParameterError, ArithmeticError):
                if not partial:
                    raise
                return j
        return n

    t_now = 0.0
    with threadpool_limits(limits=1):
        try:
            solver = method(rhs, 0.0, z0, duration, rtol=opts.rtol, atol=opts.atol)
            history = np.zeros(STALL_WINDOW)  # the times of the last STALL_WINDOW steps, a ring
            stall = STALL_WINDOW * STALL_FRACTION / opts.control_rate_hz
            steps = 0
            while solver.status == "running":
                message = solver.step()
                t_now = solver.t
                if steps >= STALL_WINDOW and t_now - history[steps % STALL_WINDOW] < stall:
                    raise SimulationError(_stall_message(t_now, duration, count["rhs"], solver, opts, model,
                                                         t_now - history[steps % STALL_WINDOW]))
                history[steps % STALL_WINDOW] = t_now
                steps += 1
                if solver.status == "failed":
                    raise SimulationError(
                        f"the continuous loop stopped at t = {t_now:.4g} s: {message}. Try another method (Radau, "
                        "BDF), looser tolerances, or the sampled loop (--loop sampled).")
                new = int(np.searchsorted(t_eval, t_now, side="right"))
                if new > done:  # the recorded times this step passed, interpolated at once as solve_ivp does
                    z[done:new] = solver.dense_output()(t_eval[done:new]).T
                    done = new
                if count["rhs"] > budget:
                    raise SimulationError(_stall_message(t_now, duration, count["rhs"], solver, opts, model))
                if progress is not None:
                    progress(min(t_now / duration, 1.0))
            record_torques(n_rec)
        except SimulationError as exc:
            n = record_torques(done, partial=True)
            err = _stopped(exc, t_now, make_run(n, _collect_stats(reg_data, est_data, checks)) if n else None)
            if err is exc:
                raise
            raise err from exc
        step = max(1, int(round(opts.check_every_s * opts.record_rate_hz)))
        for j in range(0, n_rec, step):
            xc = z[j, ns:] if has_f else z[j, :ns]
            checks.update(model, xc, regulator.alpha, regulator.gain(xc, x_ref), estimator.h if has_f else None)
    if progress is not None:
        progress(1.0)
    stats = _collect_stats(reg_data, est_data, checks)
    stats["rhs_evaluations"] = count["rhs"]
    return make_run(n_rec, stats)


def sampled_divergence_advice(model, regulator: SDRERegulator, estimator: SDREKalmanFilter | None,
                              x0: np.ndarray | None, xhat0: np.ndarray | None, x_ref: np.ndarray, t_stop: float,
                              options: LoopOptions) -> str:
    """What a sampled run that diverged at *t_stop* should change, computed (:mod:`flmgen.sim.rate_advice`).

    The same run without sampling (the continuous loop, noise-free, from the same initial state)
    is integrated up to *t_stop*: if it fails too, no control rate can help; otherwise the sampled
    loop's linearisation along its trajectory (about 40 states, controller and filter) gives the
    lowest stable rate.
    """
    rate = options.control_rate_hz
    duration = max(float(t_stop), 4.0 / rate)
    opts = dataclasses.replace(options, record_rate_hz=min(rate, max(40.0 / duration, 2.0 / duration)))
    try:
        ref = run_continuous(model, regulator, x_ref, duration, x0=x0, estimator=estimator, xhat0=xhat0,
                             options=opts, case="advice")
    except FlmgenError as exc:
        return divergence_advice([], 0.0, rate, options.substeps,
                                 continuous_failure=str(exc).removesuffix(" " + STALL_HINT))
    pieces, worst = loop_pieces(model, regulator, estimator, ref.x, ref.xhat if ref.xhat is not None else (),
                                x_ref)
    return divergence_advice(pieces, worst, rate, options.substeps)


#: the adaptive methods of scipy.integrate the continuous loop accepts, by name
IVP_METHODS = {"LSODA": LSODA, "Radau": Radau, "BDF": BDF, "RK45": RK45, "RK23": RK23, "DOP853": DOP853}


def _ivp_method(name: str):
    try:
        return IVP_METHODS[name]
    except KeyError:
        raise ParameterError(f"method must be one of {', '.join(IVP_METHODS)}, got {name!r}") from None


def _stall_message(t: float, duration: float, evaluations: int, solver, opts: LoopOptions, model,
                   advanced: float | None = None) -> str:
    """Why the continuous loop gave up: its steps stalled (*advanced*: the time its last
    :data:`STALL_WINDOW` steps covered), or it used its evaluation budget before the end; then
    :data:`STALL_HINT`."""
    step = getattr(solver, "step_size", None)
    step_text = f", its last step {step:.2g} s" if step is not None and np.isfinite(step) else ""
    if advanced is not None:
        why = (f"its last {STALL_WINDOW} steps advanced {advanced:.2g} s in all (less than {STALL_FRACTION:g} of a "
               f"control period each at --control-rate {opts.control_rate_hz:g} Hz)")
    else:
        why = (f"it used its budget of {evaluations} right-hand-side evaluations ({EVALUATIONS_PER_SAMPLE} per "
               f"sample at --control-rate {opts.control_rate_hz:g} Hz)")
    x = np.asarray(solver.y[: model.n_states], dtype=float)
    ratio = deflection_ratio(model, x) if model.n_modes and np.all(np.isfinite(x)) else 0.0
    where = (f"; the tip deflection there is {ratio:.2g} of the link length, beyond the small-deflection range "
             f"({DEFLECTION_WARN_RATIO:g})" if ratio > DEFLECTION_WARN_RATIO else "")
    return (f"the continuous loop cannot make progress at t = {t:.4g} s of {duration:g} s: {why}{step_text}, "
            f"after {evaluations} right-hand-side evaluations of {opts.method}: the closed loop is too stiff or "
            f"not smooth there for an adaptive solver{where}. {STALL_HINT}")


#: what a stalled continuous loop suggests
STALL_HINT = "Try the sampled loop (--loop sampled; compiled: --backend c --solver fast)."
