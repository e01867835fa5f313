"""SDRE regulator (paper Section 3, eqs. 12-16), the Python reference implementation.

The control law is ``u = -R^-1 B(x)^T P(x) (x - x_ref)`` where ``P(x)`` solves
the state-dependent CARE (16) ``P A + A^T P - P B R^-1 B^T P + Q = 0`` at each
evaluation, with ``(A, B) = model.sdc(x)`` and ``Q = diag(q0 + q2 z^2)``
(:class:`flmgen.control.design.Weights`). Tracking by regulating ``x - x_ref`` is
exact because theta does not enter the dynamics (checked on the model by
:meth:`flmgen.model.loader.Model.require_theta_free`).

``B(x)`` is (NS, NU), ``R = diag(r)`` (NU, NU), the gain ``K = R^-1 B^T P`` is (NU, NS) and the
torque ``u`` (NU,), for every model (NU = 1 for one link). Tracking by regulating ``x - x_ref`` is
exact when the columns of ``A(x)`` of the joint angles vanish (no stiffness or gravity on the
joints; checked once on the model by :func:`check_joint_columns`), since then ``A(x) x_ref = 0`` for
a reference that only sets joint angles.

With gravity (a model declaring ``SYMMETRY = "none"``) the step goes to the static equilibrium
``(x_eq, u_eq) = model.equilibrium(x_ref[joints])`` (the links' sag and the holding torques, cached
per reference in the run's :class:`RegulatorData`): ``(A, B) = model.sdc_about(x, x_eq)`` factors the
error dynamics exactly, ``Q`` is evaluated on ``z = x - x_eq`` and the torque is
``u = u_eq - K(x) (x - x_eq)`` (feed-forward plus feedback).

The regulator is an immutable design; each run owns a :class:`RegulatorData`
(warm start, held gain, counters) made by :meth:`SDRERegulator.new_data`.
CARE validation, the fallback and first-step policies and the counters are
those of :mod:`flmgen.control.care_policy`, shared with the compiled embedded step. A
non-finite state or reference is a :class:`flmgen.errors.ParameterError`,
never a NaN torque.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flmgen.control.care_policy import CarePolicy, CareState, SolveFn
from flmgen.control.design import Weights, paper_weights
from flmgen.errors import ModelError, ModelValidityError, ParameterError


@dataclass
class RegulatorData:
    """Per-run state of an :class:`SDRERegulator`: the CARE state and the held gain."""

    care: CareState
    gain: np.ndarray | None = None
    last_how: str = ""
    #: x_ref (as a tuple) -> (x_eq, u_eq), for models tracking about an equilibrium
    equilibria: dict = field(default_factory=dict)

    @property
    def stats(self):
        """The CARE counters of this run (:class:`flmgen.control.care_policy.CareStats`)."""
        return self.care.stats


def finite_vector(v, size: int, what: str) -> np.ndarray:
    """*v* as a float vector of *size* entries, all finite; :class:`ParameterError` otherwise."""
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{what} must be a real vector of {size} numbers: {exc}") from None
    if arr.shape != (size,):
        raise ParameterError(f"{what} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{what} must be finite, got {arr}")
    return arr


def check_joint_columns(model, alpha: float = 1.0, samples: int = 8, seed: int = 0, rtol: float = 1e-12) -> None:
    """Raise :class:`ModelError` unless the joint-angle columns of ``A(x)`` vanish at seeded sample states.

    That makes ``A(x) (x - x_ref) = A(x) x`` for every reference setting only joint angles, so the
    SDRE law on the tracking error is exact (with :meth:`flmgen.model.loader.Model.require_theta_free`).
    A sample state outside the model's validity region (M(q) not positive definite) is skipped.
    """
    layout = model.layout
    rng = np.random.default_rng(seed)
    scale = np.full(model.n_states, 1.0)
    scale[list(layout.mode_states)] = 0.02
    for _ in range(samples):
        x = rng.uniform(-1.0, 1.0, model.n_states) * scale
        try:
            a, _ = model.sdc(x, alpha)
        except ModelValidityError:  # outside the model's validity region: no evidence either way
            continue
        a = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(a)):
            continue
        cols = a[:, list(layout.joint_states)] + np.where(     # an elastic joint's column with its rotor's
            np.array(layout.encoder_states) != np.array(layout.joint_states), a[:, list(layout.encoder_states)], 0.0)
        if np.abs(cols).max() > rtol * (1.0 + np.abs(a).max()):
            raise ModelError(f"model {model.name!r}: the SDC A(x) has nonzero joint-angle columns, so regulating "
                             "x - x_ref is not exact for a joint-angle reference")


@dataclass(frozen=True, eq=False)
class SDRERegulator:
    """The SDRE state-feedback law of eqs. 15-16, ``u = -K(x) (x - x_ref)`` (immutable design).

    Parameters
    ----------
    model : flmgen.model.loader.Model
    weights : Weights, optional
        Default :func:`flmgen.control.design.paper_weights` on the model's layout.
    solver : {"scipy", "fast", "auto"} or callable
        See :mod:`flmgen.control.care_policy`.
    fallback : {"hold", "regularize", "raise"}
    alpha : float
        SDC parameterisation passed to ``model.sdc`` (1 = Christoffel).
    check_theta : bool
        Verify once that theta does not enter the dynamics.
    """

    model: object
    weights: Weights | None = None
    solver: str | SolveFn = "scipy"
    fallback: str = "hold"
    alpha: float = 1.0
    check_theta: bool = True
    policy: CarePolicy = field(init=False, repr=False)

    def __post_init__(self) -> None:
        layout = self.model.layout
        self.model.require_inputs("SDRE control")
        self.model.require_free_base("SDRE tracking")
        if self.check_theta:
            self.model.require_theta_free()
            if not self.about_equilibrium:
                check_joint_columns(self.model, float(self.alpha) if np.isfinite(self.alpha) else 1.0)
        if self.weights is None:
            object.__setattr__(self, "weights", paper_weights(layout))
        self.weights.r_vector(layout.n_inputs)  # R fits the inputs
        if len(self.weights.base) != self.model.n_states:
            raise ParameterError(f"weights have {len(self.weights.base)} entries, "
                                 f"model has {self.model.n_states} states")
        if not np.isfinite(self.alpha):
            raise ParameterError(f"alpha must be finite, got {self.alpha!r}")
        object.__setattr__(self, "policy", CarePolicy(self.solver, self.fallback))

    @property
    def n_inputs(self) -> int:
        """Number of inputs NU of the model (the length of ``u``)."""
        return self.model.n_inputs

    @property
    def r_matrix(self) -> np.ndarray:
        """``R`` (NU, NU)."""
        return np.diag(self.weights.r_vector(self.n_inputs))

    def new_data(self, warm_start: bool = True) -> RegulatorData:
        """A fresh per-run workspace (no gain yet, zero counters)."""
        return RegulatorData(self.policy.new_state(warm_start))

    def gain(self, x: np.ndarray, x_ref: np.ndarray, data: RegulatorData | None = None) -> np.ndarray:
        """Feedback gain ``K(x) = R^-1 B^T P``, P from eq. 16 at *x*: shape (n_inputs, n_states).

        With *data* (a run's workspace) the solve is warm-started and a failure
        falls back as the policy says; without it the gain is computed from
        scratch (a fresh workspace: the first-step policy applies).
        """
        ns = self.model.n_states
        x = finite_vector(x, ns, "the state x")
        x_ref = finite_vector(x_ref, ns, "the reference x_ref")
        data = data if data is not None else self.new_data(warm_start=False)
        a, b, x_about = self.sdc_at(x, x_ref, data)
        if self.about_equilibrium:
            x_eq, u_eq = self.equilibrium(x_ref, data)
        qd = self.weights.q_diag(x, x_about)
        nu = self.n_inputs
        q = np.diag(qd)
        r = self.r_matrix
        r_inv = np.diag(1.0 / np.diag(r))
        origin = {}

        def initial():
            if self.about_equilibrium:
                a0, b0 = self.model.linearize(x_eq, u_eq)[:2] if self.model.has_jacobian else (a, b)
            else:
                a0, b0 = self.model.linearize()[:2]
            origin["b"] = np.asarray(b0, dtype=float).reshape(-1, nu)
            return a0, origin["b"], q, r

        p, how = data.care.solve(a, b, q, r, initial, q_min=float(qd.min()), r_inv=r_inv)
        data.last_how = how
        if how == "held" and data.gain is not None:
            return data.gain
        bb = origin["b"] if how == "initial" else b
        k = (bb.T @ p) / np.diag(r)[:, None]
        if not np.all(np.isfinite(k)):  # cannot happen for a validated P; never let it through
            raise ParameterError(f"the SDRE gain is not finite at x = {x}")
        data.gain = k
        return k

    def sdc_at(self, x: np.ndarray, x_ref: np.ndarray,
               data: RegulatorData | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The SDC pair the law uses at *x*: ``(A (NS, NS), B (NS, NU), x_about (NS,))``.

        ``x_about`` is the point the law regulates to: *x_ref*, or with gravity the static
        equilibrium of the reference (then ``A, B = model.sdc_about(x, x_eq)``). The closed-loop
        matrix of the law with gain K is ``A - B K``.
        """
        if self.about_equilibrium:
            x_about = self.equilibrium(x_ref, data)[0]
            a, b = self.model.sdc_about(x, x_about, self.alpha)
        else:
            x_about = np.asarray(x_ref, dtype=float)
            a, b = self.model.sdc(x, self.alpha)
        return a, np.asarray(b, dtype=float).reshape(-1, self.n_inputs), x_about

    @property
    def about_equilibrium(self) -> bool:
        """Whether the law works about the model's static equilibrium (gravity: ``SYMMETRY = "none"``)."""
        return self.model.symmetry == "none"

    def equilibrium(self, x_ref: np.ndarray, data: RegulatorData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(x_eq, u_eq (NU,))`` for the reference (``model.equilibrium`` of its joint angles, cached in *data*)."""
        key = tuple(float(v) for v in x_ref)
        cache = data.equilibria if data is not None else {}
        if key not in cache:
            cache[key] = self.model.equilibrium(np.asarray(key)[list(self.model.layout.joint_states)])
        return cache[key]

    def torque(self, k: np.ndarray, x: np.ndarray, x_ref: np.ndarray,
               data: RegulatorData | None = None) -> np.ndarray:
        """The torques of the law with gain *k* (NU, NS) (held or fresh): ``u = -k (x - x_ref)``, or about an
        equilibrium ``u = u_eq - k (x - x_eq)`` (N m), (NU,)."""
        k = np.asarray(k, dtype=float)
        if self.about_equilibrium:
            x_eq, u_eq = self.equilibrium(finite_vector(x_ref, self.model.n_states, "the reference x_ref"), data)
            u = u_eq - k @ (np.asarray(x, dtype=float) - x_eq)
        else:
            u = -(k @ (np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)))
        if not np.all(np.isfinite(u)):
            raise ParameterError(f"the SDRE torque is not finite at x = {x} (state too large for the model)")
        return u

    def control(self, x: np.ndarray, x_ref: np.ndarray, data: RegulatorData | None = None) -> np.ndarray:
        """Joint torques ``u = -K(x)(x - x_ref)`` (N m, (NU,)), eq. 15; about an equilibrium
        ``u = u_eq - K(x)(x - x_eq)``."""
        if data is None:
            data = self.new_data(warm_start=False)
        return self.torque(self.gain(x, x_ref, data), x, x_ref, data)
