"""Prescribed joint motion (inverse dynamics): the elastic coordinates under a given joint motion, and the torques.

With ``q = [q_J; q_E]`` (joint angles, modal displacements) the model's equations ``M(q) q'' = r(q, q') +
[tau; 0]`` split into joint rows J and modal rows E. With ``q_J(t), q_J'(t), q_J''(t)`` given by the motion,

* the modal rows ``M_EE q_E'' = r_E - M_EJ q_J''`` are integrated for ``q_E`` (from rest), and
* the joint rows give the torques ``tau = M_JJ q_J'' + M_JE q_E'' - r_J``.

``r`` comes from the model's public functions: ``r = M(q) f_qdd(x, u = 0)`` (the accelerations of ``f``
with zero torques, multiplied back by ``M``), so every backend and every arm is handled the same way.

A run stops with :class:`flmgen.errors.SimulationError` (its rows up to the stop as ``partial``) when a
modal coordinate exceeds :data:`MAX_DELTA_FRACTION` of its link's length or the state is not finite (the
deflection diverged), and with :class:`flmgen.errors.ModelValidityError` when M(q) is not positive
definite (:mod:`flmgen.model.validity`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.integrate import DOP853, LSODA
from threadpoolctl import threadpool_limits

from flmgen.errors import ModelError, ModelValidityError, ParameterError, SimulationError
from flmgen.model.validity import validity_message

#: |delta_ik| above this fraction of link i's length stops a run as diverged
MAX_DELTA_FRACTION = 0.5
#: the integrators :func:`prescribed` accepts
METHODS = {"DOP853": DOP853, "LSODA": LSODA}


@dataclass(frozen=True)
class PrescribedRun:
    """A run under a prescribed joint motion.

    Attributes
    ----------
    t : ndarray (K,)
        Times, s.
    x : ndarray (K, NS)
        States, columns ``state_names``; the joint columns are the motion's.
    torque : ndarray (K, NU)
        The joint torques that produce the motion, N m, columns ``input_names``.
    qdd : ndarray (K, NC)
        The accelerations ``q''`` (the joints' the motion's), columns the coordinates ``state_names[0::2]``.
    state_names, input_names : tuple of str
    motion : str
        What the motion was (its text, when it has one).
    """

    t: np.ndarray
    x: np.ndarray
    torque: np.ndarray
    qdd: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    motion: str = ""


class _Split:
    """The joint / modal partition of a model's coordinates and the evaluation of both row blocks."""

    def __init__(self, model):
        model.require_inputs("a prescribed joint motion")
        lay = model.layout
        self.model = model
        self.ns = model.n_states
        self.joint_x = np.array(lay.joint_states, dtype=int)
        self.mode_x = np.array(lay.mode_states, dtype=int)
        self.jq = self.joint_x // 2
        self.eq = self.mode_x // 2
        covered = sorted([*self.jq.tolist(), *self.eq.tolist()])
        if covered != list(range(self.ns // 2)):
            raise ModelError(f"model {model.name!r}: a prescribed motion needs coordinates that are the joint angles "
                             f"and the modal displacements, and its coordinates {model.state_names[0::2]} are not "
                             "only those")
        limits = [MAX_DELTA_FRACTION * lay.link_lengths[lay.link_of_mode(int(i))] for i in self.mode_x]
        self.limits = np.array(limits, dtype=float)

    def state(self, angles, rates, z) -> np.ndarray:
        """The full state (NS,) from the joints' angles and rates and ``z = [q_E, q_E']``."""
        x = np.empty(self.ns)
        ne = self.mode_x.size
        x[self.joint_x], x[self.joint_x + 1] = angles, rates
        x[self.mode_x], x[self.mode_x + 1] = z[:ne], z[ne:]
        return x

    def solve(self, x, accel) -> tuple[np.ndarray, np.ndarray]:
        """``(q'' (NC,), tau (NJ,))`` at the state *x* with the joint accelerations *accel*."""
        model = self.model
        M = np.asarray(model.mass_matrix(x[0::2]), dtype=float)
        r = M @ np.asarray(model.f(x, None), dtype=float)[1::2]
        jq, eq = self.jq, self.eq
        qdd = np.empty(x.size // 2)
        qdd[jq] = accel
        if eq.size:
            qdd[eq] = np.linalg.solve(M[np.ix_(eq, eq)], r[eq] - M[np.ix_(eq, jq)] @ accel)
        tau = M[np.ix_(jq, jq)] @ accel + M[np.ix_(jq, eq)] @ qdd[eq] - r[jq]
        return qdd, tau


def _motion_at(motion, t: float, nj: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = motion(t)
    try:
        angles, rates, accel = (np.asarray(v, dtype=float).reshape(nj) for v in out)
    except (TypeError, ValueError):
        raise ParameterError(f"the motion must return (angles, rates, accelerations), {nj} value(s) each, "
                             f"at t = {t:g} s") from None
    if not (np.all(np.isfinite(angles)) and np.all(np.isfinite(rates)) and np.all(np.isfinite(accel))):
        raise ParameterError(f"the motion is not finite at t = {t:g} s")
    return angles, rates, accel


def prescribed(model, motion, t_end: float, dt: float, method: str = "DOP853", rtol: float = 1e-9,
               atol: float = 1e-12) -> PrescribedRun:
    """Integrate the elastic coordinates of *model* under the joint motion *motion*, from rest.

    Parameters
    ----------
    model : flmgen.model.loader.Model
    motion : callable
        ``motion(t) -> (angles, rates, accelerations)``, each (NJ,) (rad, rad/s, rad/s^2), one entry per joint
        (a :class:`flmgen.sim.motion.Motion`, or any callable). Its ``t_max`` attribute, where present, bounds
        *t_end*.
    t_end : float
        Duration, s (finite, > 0, at most 1e6).
    dt : float
        Output step, s (finite, > 0, at most *t_end*).
    method : {"DOP853", "LSODA"}
        The scipy integrator.
    rtol, atol : float
        Its tolerances (atol in m and m/s).

    Returns
    -------
    PrescribedRun
        Samples at ``0, dt, 2 dt, ...`` up to *t_end*.

    Raises
    ------
    ParameterError
        Bad durations, method, or a motion of the wrong shape or not finite.
    SimulationError
        The deflection diverged (a modal coordinate above :data:`MAX_DELTA_FRACTION` of its link's length,
        or not finite) or the integrator failed; ``partial`` holds the rows up to the stop.
    ModelValidityError
        M(q) is not positive definite along the run (``partial`` likewise).
    """
    if method not in METHODS:
        raise ParameterError(f"method {method!r}: use one of {', '.join(METHODS)}")
    for what, v in (("t_end", t_end), ("dt", dt)):
        if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and v > 0.0):
            raise ParameterError(f"{what} must be a finite number > 0 s, got {v!r}")
    t_end, dt = float(t_end), float(dt)
    if t_end > 1e6:
        raise ParameterError(f"t_end must be at most 1e6 s, got {t_end:g}")
    if dt > t_end:
        raise ParameterError(f"dt = {dt:g} s exceeds t_end = {t_end:g} s")
    t_max = float(getattr(motion, "t_max", math.inf))
    if t_end > t_max * (1.0 + 1e-12):
        raise ParameterError(f"the motion ends at t = {t_max:g} s, before t_end = {t_end:g} s")
    split = _Split(model)
    nj, ne = split.jq.size, split.eq.size
    n_rec = int(math.floor(t_end / dt * (1.0 + 1e-12))) + 1
    t_eval = np.arange(n_rec) * dt
    text = str(getattr(motion, "text", ""))

    def rhs(t, z):
        if not np.all(np.isfinite(z)):
            raise SimulationError(f"the prescribed run diverged at t = {t:.4g} s: the state became non-finite")
        angles, rates, accel = _motion_at(motion, t, nj)
        qdd, _ = split.solve(split.state(angles, rates, z), accel)
        return np.concatenate([z[ne:], qdd[split.eq]])

    z = np.zeros((n_rec, 2 * ne))
    done = 1
    t_now = 0.0
    with threadpool_limits(limits=1):
        try:
            if ne:
                solver = METHODS[method](rhs, 0.0, np.zeros(2 * ne), float(t_eval[-1]), rtol=rtol, atol=atol)
                while solver.status == "running":
                    message = solver.step()
                    t_now = solver.t
                    if solver.status == "failed":
                        raise SimulationError(f"the prescribed run stopped at t = {t_now:.4g} s: {message}")
                    new = int(np.searchsorted(t_eval, t_now, side="right"))
                    if new > done:
                        z[done:new] = solver.dense_output()(t_eval[done:new]).T
                        over = np.abs(z[done:new, :ne]) > split.limits
                        if over.any():
                            row = done + int(np.flatnonzero(over.any(axis=1))[0])
                            k = int(np.flatnonzero(over[row - done])[0])
                            done = row
                            raise SimulationError(
                                f"the prescribed run diverged at t = {t_eval[row]:.4g} s: "
                                f"{model.state_names[split.mode_x[k]]} reached {z[row, k]:.3g} m, above "
                                f"{MAX_DELTA_FRACTION:g} of the link's length")
                        done = new
            run = _record(model, split, motion, t_eval, z, n_rec, text)
        except SimulationError as exc:
            partial = _record(model, split, motion, t_eval, z, done, text, partial=True) if done else None
            if isinstance(exc, ModelValidityError) and exc.t is None:
                raise ModelValidityError(validity_message(t_now, exc), state=exc.state, t=t_now,
                                         partial=partial) from exc
            exc.partial = partial
            raise
    return run


def _record(model, split: _Split, motion, t_eval, z, n: int, text: str, partial: bool = False) -> PrescribedRun | None:
    """The first *n* rows: states, accelerations and torques recomputed at the recorded states (*partial*:
    the rows before the first that fails; None if that is the first)."""
    nj = split.jq.size
    x = np.empty((n, model.n_states))
    qdd = np.empty((n, model.n_states // 2))
    tau = np.empty((n, nj))
    for j in range(n):
        angles, rates, accel = _motion_at(motion, float(t_eval[j]), nj)
        x[j] = split.state(angles, rates, z[j])
        try:
            qdd[j], tau[j] = split.solve(x[j], accel)
        except SimulationError:
            if not partial:
                raise
            n = j
            break
    if n == 0:
        return None
    x, qdd, tau = x[:n], qdd[:n], tau[:n]
    return PrescribedRun(t=t_eval[:n].copy(), x=x, torque=tau, qdd=qdd, state_names=tuple(model.state_names),
                         input_names=tuple(model.input_names), motion=text)
