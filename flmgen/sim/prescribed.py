"""Prescribed joint motion (inverse dynamics): the elastic coordinates under a given joint motion, and the torques.

The motion prescribes each free joint's driven coordinate, where its input acts: the joint angle theta_i,
or for an elastic joint the motor's rotor angle theta_m_i (a real drive commands the motor; the link
angle theta_i then follows through the joint's spring and damper, like the modes). With ``q = [q_J; q_E]``
(the driven coordinates J, every other coordinate E: the link angles of the elastic joints and the modal
displacements) the model's equations ``M(q) q'' = r(q, q') + [tau; 0]`` split into rows J and E. With
``q_J(t), q_J'(t), q_J''(t)`` given by the motion,

* the rows ``M_EE q_E'' = r_E - M_EJ q_J''`` are integrated for ``q_E`` (from rest), and
* the driven rows give the torques ``tau = M_JJ q_J'' + M_JE q_E'' - r_J`` (N m, at the driven
  coordinate: on the rotor of an elastic joint), and the inputs ``u = tau / E_jj`` in their own units: the
  torque itself, or for a DC motor the armature voltage, E_jj = n K_t / R (the back-emf is part of r),
  read from the model as ``E = M(q) g(x)`` on the driven rows.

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

#: ``|delta_ik|`` above this fraction of link i's length stops a run as diverged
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
        States, columns ``state_names``; the driven columns (joint angles, rotor angles of elastic joints)
        are the motion's.
    torque : ndarray (K, NU)
        The torques at the driven coordinates that produce the motion, N m, one column per input.
    qdd : ndarray (K, NC)
        The accelerations ``q''`` (the driven ones the motion's), columns the coordinates ``state_names[0::2]``.
    state_names, input_names : tuple of str
    motion : str
        What the motion was (its text, when it has one).
    u : ndarray (K, NU)
        The inputs that produce the motion in their own units, columns ``input_names``: the torque (N m),
        or a DC motor's armature voltage (V).
    """

    t: np.ndarray
    x: np.ndarray
    torque: np.ndarray
    qdd: np.ndarray
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    motion: str = ""
    u: np.ndarray | None = None


class _Split:
    """The driven / free partition of a model's coordinates and the evaluation of both row blocks."""

    def __init__(self, model):
        model.require_inputs("a prescribed joint motion")
        lay = model.layout
        self.model = model
        self.ns = model.n_states
        self.joint_x = np.array(lay.encoder_states, dtype=int)   # the driven coordinates' states
        modes = set(lay.mode_states)
        links = [i for i in lay.joint_states if i not in lay.encoder_states]   # the elastic joints' link angles
        self.mode_x = np.array(sorted([*links, *modes]), dtype=int)
        self.jq = self.joint_x // 2
        self.eq = self.mode_x // 2
        covered = sorted([*self.jq.tolist(), *self.eq.tolist()])
        if covered != list(range(self.ns // 2)):
            raise ModelError(f"model {model.name!r}: a prescribed motion needs coordinates that are the joint angles "
                             "and the modal displacements (and the rotor angles of elastic joints), and its "
                             f"coordinates {model.state_names[0::2]} are not only those")
        # a modal coordinate diverges above a fraction of its link's length; a link angle has no such bound
        limits = [MAX_DELTA_FRACTION * lay.link_lengths[lay.link_of_mode(int(i))] if i in modes else math.inf
                  for i in self.mode_x]
        self.limits = np.array(limits, dtype=float)
        # d(generalised force)/d(input) on each driven row: 1 for a torque, n K_t / R for a motor's voltage
        gain = np.ones(self.joint_x.size)
        volts = [k for k, unit in enumerate(lay.input_units) if unit != "N m"]
        if volts:
            x0 = np.zeros(self.ns)
            E = np.asarray(model.mass_matrix(x0[0::2]), dtype=float) @ np.asarray(model.g(x0), dtype=float)[1::2]
            gain[volts] = E[self.jq[volts], volts]
        self.gain = gain
        # per elastic joint (its place among the driven coordinates, its link angle's place in z)
        self.followers = tuple((j, int(np.flatnonzero(self.mode_x == i)[0]))
                               for j, i in enumerate(lay.joint_states) if i != lay.encoder_states[j])

    def start(self, angles, rates) -> np.ndarray:
        """``z`` at rest at the start: the modes undeformed, each elastic joint's link angle and rate its
        rotor's (the spring relaxed)."""
        ne = self.mode_x.size
        z = np.zeros(2 * ne)
        for j, k in self.followers:
            z[k], z[ne + k] = angles[j], rates[j]
        return z

    def state(self, angles, rates, z) -> np.ndarray:
        """The full state (NS,) from the driven coordinates' angles and rates and ``z = [q_E, q_E']``."""
        x = np.empty(self.ns)
        ne = self.mode_x.size
        x[self.joint_x], x[self.joint_x + 1] = angles, rates
        x[self.mode_x], x[self.mode_x + 1] = z[:ne], z[ne:]
        return x

    def solve(self, x, accel) -> tuple[np.ndarray, np.ndarray]:
        """``(q'' (NC,), tau (NJ,))`` at the state *x* with the driven coordinates' accelerations *accel*."""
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
    """Integrate the elastic coordinates of *model* under the motion *motion* of its driven coordinates, from
    rest (the modes undeformed, each elastic joint's spring relaxed: its link moving with its rotor).

    Parameters
    ----------
    model : flmgen.model.loader.Model
    motion : callable
        ``motion(t) -> (angles, rates, accelerations)``, each (NJ,) (rad, rad/s, rad/s^2), one entry per free
        joint: its driven coordinate (the rotor angle theta_m of an elastic joint, else the joint angle)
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
    angles0, rates0, _ = _motion_at(motion, 0.0, nj)
    z[0] = split.start(angles0, rates0)
    done = 1
    t_now = 0.0
    with threadpool_limits(limits=1):
        try:
            if ne:
                solver = METHODS[method](rhs, 0.0, z[0].copy(), float(t_eval[-1]), rtol=rtol, atol=atol)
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
                         input_names=tuple(model.input_names), motion=text, u=tau / split.gain)
