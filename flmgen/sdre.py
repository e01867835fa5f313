"""SDRE regulator (paper Section 3, eqs. 12-16) with validated CARE solves.

The control law is ``u = -R^-1 B(x)^T P(x) (x - x_ref)`` where ``P(x)`` solves
the state-dependent CARE (16) ``P A + A^T P - P B R^-1 B^T P + Q = 0`` at each
evaluation, with ``(A, B) = model.sdc(x)``. Tracking by regulating
``x - x_ref`` is exact because theta does not enter the dynamics (checked on
the model by :meth:`flmgen.model.Model.require_theta_free`).

Every CARE solution is validated (finite, symmetric, small relative residual,
Hurwitz closed loop) before use. A failure never leaks a NaN: it is counted and
handled by the configured fallback:

``"hold"``
    keep the last valid gain (at the first evaluation: the gain of the
    linearisation at the origin);
``"regularize"``
    retry with ``Q + eps*||Q||*I`` for growing ``eps`` (1e-8 .. 1e-4), then hold;
``"raise"``
    raise :class:`flmgen.errors.RiccatiError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flmgen.checks import pbh_margin
from flmgen.errors import ParameterError, RiccatiError

FALLBACKS = ("hold", "regularize", "raise")
SOLVERS = ("scipy", "fast")
WEIGHT_ON = ("error", "state")


# --- weights -------------------------------------------------------------------
@dataclass(frozen=True)
class Weights:
    """State-dependent weights of eq. 12: ``Q(z) = diag(base + gain * z**2)``, ``R`` scalar.

    Parameters
    ----------
    base, gain : ndarray, shape (n_states,)
        ``beta_i = base_i + gain_i * z_i**2`` (Section 6.1: base 1, gain 10 for
        angles/rates, 100 for modal displacements).
    r : float
        Input weight ``R`` (1/(N m)^2; Section 6.1: 2).
    on : {"error", "state"}
        What ``z`` is: the tracking error ``x - x_ref`` or the state ``x``.
        The paper does not say; see :func:`paper_weights` for the default.
    """

    base: np.ndarray
    gain: np.ndarray
    r: float = 2.0
    on: str = "error"

    def __post_init__(self) -> None:
        if self.on not in WEIGHT_ON:
            raise ParameterError(f"weights 'on' must be one of {WEIGHT_ON}, got {self.on!r}")
        if not self.r > 0:
            raise ParameterError(f"R must be positive, got {self.r}")
        if np.any(np.asarray(self.base) <= 0) or np.any(np.asarray(self.gain) < 0):
            raise ParameterError("Q weights need base > 0 and gain >= 0")

    def q_diag(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """Diagonal of ``Q`` at state *x* (shape (n_states,))."""
        z = x - x_ref if self.on == "error" else x
        return self.base + self.gain * z * z


def paper_weights(n_modes: int, on: str = "error", r: float = 2.0) -> Weights:
    """Section 6.1's ``Q(x)``, ``R`` extended to *n_modes* modes.

    ``beta = 1 + 10 z^2`` for theta, theta_dot and every delta_i_dot,
    ``beta = 1 + 100 z^2`` for every delta_i; ``R = 2``.

    The default ``on="error"`` evaluates the betas on the tracking error: it is
    the reading that reproduces Figure 3 (1.57 rad in about 4 s, no overshoot)
    on the derived model; ``on="state"`` (betas on the raw state) makes the
    theta weight grow as the hub approaches 1.57 rad.
    """
    ns = 2 * n_modes + 2
    gain = np.full(ns, 10.0)
    gain[2::2] = 100.0
    return Weights(base=np.ones(ns), gain=gain, r=r, on=on)


# --- CARE ----------------------------------------------------------------------
@dataclass(frozen=True)
class CareCheck:
    """Outcome of validating a CARE solution (see :func:`check_care`)."""

    ok: bool
    residual: float
    max_real_closed_loop: float
    reason: str = ""


def check_care(
    a: np.ndarray,
    b: np.ndarray,
    q: np.ndarray,
    r: np.ndarray,
    p: np.ndarray,
    rtol: float = 1e-6,
    q_min: float | None = None,
    r_inv: np.ndarray | None = None,
) -> CareCheck:
    """Validate ``P`` as the stabilising solution of ``A^T P + P A - P B R^-1 B^T P + Q = 0``.

    Parameters
    ----------
    a : (n, n); b : (n, m); q : (n, n); r : (m, m); p : (n, n)

    q_min : float, optional
        A lower bound of the eigenvalues of ``Q`` (> 0) if known. Then the
        closed loop is certified Hurwitz without an eigenvalue computation by
        Lyapunov's argument: ``Acl^T P + P Acl = -(Q + P B R^-1 B^T P) + E``
        with ``E`` the residual, negative definite when ``||E||_2 < q_min``;
        with ``P > 0`` (Cholesky) this proves ``Acl`` Hurwitz.
    r_inv : ndarray (m, m), optional
        ``R^-1`` if the caller has it (saves a solve per check).

    Returns
    -------
    CareCheck
        ``ok`` when P is finite, symmetric, the residual relative to the size of
        the terms is below *rtol*, and ``A - B R^-1 B^T P`` is Hurwitz.
    """
    if p is None or not np.all(np.isfinite(p)):
        return CareCheck(False, np.inf, np.inf, "non-finite solution")
    scale_p = np.abs(p).max() + 1e-300
    if np.abs(p - p.T).max() > 1e-8 * scale_p:
        return CareCheck(False, np.inf, np.inf, "non-symmetric solution")
    pa = p @ a
    pb = p @ b
    kt = (r_inv if r_inv is not None else np.linalg.inv(r)) @ pb.T  # R^-1 B^T P, (m, n)
    pbk = pb @ kt
    res = pa + pa.T - pbk + q
    size = np.abs(pa).max() * 2 + np.abs(pbk).max() + np.abs(q).max()
    rel = float(np.abs(res).max() / size)
    if not rel <= rtol:
        return CareCheck(False, rel, np.inf, f"residual {rel:.1e} > {rtol:.0e}")
    if q_min is not None and q_min > 0 and a.shape[0] * np.abs(res).max() < q_min:
        try:
            np.linalg.cholesky(p)
            return CareCheck(True, rel, -0.0)  # certified; max Re not computed
        except np.linalg.LinAlgError:
            pass
    mre = float(np.linalg.eigvals(a - b @ kt).real.max())
    if not mre < 0:
        return CareCheck(False, rel, mre, f"closed loop not Hurwitz (max Re = {mre:.3g})")
    return CareCheck(True, rel, mre)


def _scipy_care(a, b, q, r, p0=None):
    return scipy.linalg.solve_continuous_are(a, b, q, r)


def _fast_care_factory() -> Callable:
    """A fast-solver function with its own workspace (its stored factorisation
    is reused across the calls of one equation, so controller and filter do not
    evict each other's)."""
    from flmgen.riccati import CareSolver  # lazy: optional C solver (compiled on first use)

    solver = CareSolver()

    def solve(a, b, q, r, p0=None):
        p, status = solver.solve(a, b, q, r, p0)
        if p is None:  # OK and INACCURATE return P (validated by check_care below); the rest fail
            raise RiccatiError(f"fast CARE solver failed (status {int(status)}: {getattr(status, 'name', status)})")
        return p

    return solve


def care_solver(name: str) -> Callable:
    """A CARE solver function ``(a, b, q, r, p0=None) -> P`` for *name* in :data:`SOLVERS`.

    Each call returns a new function for "fast" (one workspace per equation).
    """
    if name == "scipy":
        return _scipy_care
    if name == "fast":
        return _fast_care_factory()
    raise ParameterError(f"unknown CARE solver {name!r}; use one of {SOLVERS}")


@dataclass
class CareStats:
    """Counters reported in ``metrics.json`` (mutable, one per controller/filter)."""

    solves: int = 0
    failures: int = 0
    regularized: int = 0
    held: int = 0
    worst_residual: float = 0.0
    last_failure: str = ""

    def as_dict(self, prefix: str) -> dict:
        return {
            f"{prefix}_solves": self.solves,
            f"{prefix}_failures": self.failures,
            f"{prefix}_regularized": self.regularized,
            f"{prefix}_held": self.held,
            f"{prefix}_worst_residual": self.worst_residual,
        }


class CareGain:
    """Solve-validate-fallback machinery shared by the regulator and the filter.

    Parameters
    ----------
    solver : {"scipy", "fast"}
    fallback : {"hold", "regularize", "raise"}
    rtol : float
        Relative CARE residual accepted by :func:`check_care`.
    warm_start : bool
        Pass the last solution to the solver as a starting point (used by the
        "fast" solver). The continuous loop turns it off: an adaptive
        integrator needs a right-hand side that is a deterministic function of
        the state, not of the solve history.
    """

    def __init__(
        self, solver: str = "scipy", fallback: str = "hold", rtol: float = 1e-6, warm_start: bool = True
    ) -> None:
        if fallback not in FALLBACKS:
            raise ParameterError(f"unknown fallback {fallback!r}; use one of {FALLBACKS}")
        self.solve_fn = care_solver(solver)
        self.solver = solver
        self.fallback = fallback
        self.rtol = rtol
        self.warm_start = warm_start
        self.stats = CareStats()
        self.last_p: np.ndarray | None = None

    def _attempt(self, a, b, q, r, q_min=None, r_inv=None):
        try:
            p = self.solve_fn(a, b, q, r, self.last_p if self.warm_start else None)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
            return None, f"{type(exc).__name__}: {exc}"
        chk = check_care(a, b, q, r, p, self.rtol, q_min, r_inv)
        if not chk.ok:
            return None, chk.reason
        self.stats.worst_residual = max(self.stats.worst_residual, chk.residual)
        return p, ""

    def solve(
        self,
        a: np.ndarray,
        b: np.ndarray,
        q: np.ndarray,
        r: np.ndarray,
        initial: Callable | None = None,
        q_min: float | None = None,
        r_inv: np.ndarray | None = None,
    ):
        """Stabilising ``P`` of the CARE, or the fallback's (never NaN).

        *initial* returns ``(a, b, q, r)`` of a problem to solve when a failure
        happens before any valid solution exists ("hold" at the first step).
        *q_min* and *r_inv* are passed to :func:`check_care`.

        Returns
        -------
        p : ndarray (n, n)
        held : bool
            True when *p* is not a solution at this point (the caller then
            holds its last gain, if it has one).
        """
        self.stats.solves += 1
        p, why = self._attempt(a, b, q, r, q_min, r_inv)
        if p is not None:
            self.last_p = p
            return p, False
        self.stats.failures += 1
        self.stats.last_failure = why
        if self.fallback == "raise":
            raise RiccatiError(f"CARE failed: {why} (fallback='raise'; use 'hold' or 'regularize')")
        if self.fallback == "regularize":
            qn = np.abs(q).max()
            for eps in (1e-8, 1e-6, 1e-4):
                p, _ = self._attempt(a, b, q + eps * qn * np.eye(q.shape[0]), r)
                if p is not None:
                    self.stats.regularized += 1
                    self.last_p = p
                    return p, False
        self.stats.held += 1
        if self.last_p is None and initial is not None:
            p, why0 = self._attempt(*initial())
            if p is not None:
                self.last_p = p
        if self.last_p is None:
            raise RiccatiError(f"CARE failed ({why}) and there is no earlier gain to hold")
        return self.last_p, True


# --- regulator -----------------------------------------------------------------
class SDRERegulator:
    """The SDRE state-feedback law of eqs. 15-16, ``u = -K(x) (x - x_ref)``.

    Parameters
    ----------
    model : flmgen.model.Model
    weights : Weights, optional
        Default :func:`paper_weights` for the model's mode count.
    solver, fallback : see :class:`CareGain`.
    alpha : float
        SDC parameterisation passed to ``model.sdc`` (1 = Christoffel).
    check_theta : bool
        Verify once that theta does not enter the dynamics.
    """

    def __init__(
        self,
        model,
        weights: Weights | None = None,
        solver: str = "scipy",
        fallback: str = "hold",
        alpha: float = 1.0,
        check_theta: bool = True,
    ) -> None:
        if check_theta:
            model.require_theta_free()
        self.model = model
        self.weights = weights if weights is not None else paper_weights(model.n_modes)
        if len(self.weights.base) != model.n_states:
            raise ParameterError(f"weights have {len(self.weights.base)} entries, model has {model.n_states} states")
        self.alpha = alpha
        self.care = CareGain(solver, fallback)
        self._r = np.array([[float(self.weights.r)]])
        self._r_inv = 1.0 / self._r
        self._last_gain: np.ndarray | None = None

    @property
    def stats(self) -> CareStats:
        return self.care.stats

    def gain(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """Feedback gain ``K(x) = R^-1 B^T P`` (shape (n_states,)), P from eq. 16 at *x*."""
        a, b = self.model.sdc(x, self.alpha)
        b = b.reshape(-1, 1)
        qd = self.weights.q_diag(x, x_ref)
        q = np.diag(qd)

        def initial():
            a0, b0 = self.model.linearize()
            return a0, b0.reshape(-1, 1), q, self._r

        p, held = self.care.solve(a, b, q, self._r, initial, q_min=float(qd.min()), r_inv=self._r_inv)
        if held and self._last_gain is not None:
            return self._last_gain
        self._last_gain = (b.T @ p).ravel() / self.weights.r
        return self._last_gain

    def control(self, x: np.ndarray, x_ref: np.ndarray) -> float:
        """Hub torque ``u = -K(x)(x - x_ref)`` (N m), eq. 15."""
        return -float(self.gain(x, x_ref) @ (x - x_ref))


# --- pointwise checks ----------------------------------------------------------
@dataclass
class PointwiseChecks:
    """Worst pointwise margins seen along a run (sampled every ``check_every_s``).

    At the state the controller uses (the estimate in the filter cases):
    controllability of ``(A(x), B(x))`` and observability of ``(F(x), H)`` by
    :func:`pbh_margin`, and the fastest closed-loop pole ``|eig(A - B K)|``.
    """

    ctrb_min_margin: float = np.inf
    obsv_min_margin: float = np.inf
    fastest_pole: float = 0.0
    samples: int = 0

    def update(self, model, x: np.ndarray, alpha: float = 1.0, gain: np.ndarray | None = None,
               h: np.ndarray | None = None) -> None:
        a, b = model.sdc(x, alpha)
        self.ctrb_min_margin = min(self.ctrb_min_margin, pbh_margin(a, b))
        if h is not None:
            self.obsv_min_margin = min(self.obsv_min_margin, pbh_margin(a, h, dual=True))
        if gain is not None:
            pole = float(np.abs(np.linalg.eigvals(a - np.outer(b, gain))).max())
            self.fastest_pole = max(self.fastest_pole, pole)
        self.samples += 1

    def as_dict(self) -> dict:
        out = {"ctrb_worst_condition": _inv(self.ctrb_min_margin), "pointwise_samples": self.samples}
        if np.isfinite(self.obsv_min_margin):
            out["obsv_worst_condition"] = _inv(self.obsv_min_margin)
        if self.fastest_pole > 0:
            out["fastest_closed_loop_pole_rad_s"] = self.fastest_pole
        return out


def _inv(m: float) -> float:
    return float(1.0 / m) if m > 0 else float("inf")
