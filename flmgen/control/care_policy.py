"""CARE solves for the SDRE regulator and filter: validation, fallback policy and counters.

One policy for the Python reference path and the compiled embedded step
(``NAME_sdre.c``), written down here once.

Validation
    Every solution is checked before use (:func:`check_care`): finite,
    symmetric, relative residual (:func:`flmgen.control.riccati.relative_residual`,
    the one residual definition of the project) below ``rtol``, and a Hurwitz
    closed loop (certified by Lyapunov's argument when a lower bound of Q is
    known, else by an eigenvalue computation). A failure never leaks a NaN.

Solvers
    ``"scipy"`` (:func:`scipy.linalg.solve_continuous_are`), ``"fast"`` (the
    certified C solver, warm-started from the previous solution) or
    ``"auto"``: the fast solver, and a solve it cannot certify is retried with
    scipy (counted as ``retried``); without a C compiler ``auto`` is scipy,
    said once on stderr. A callable ``(a, b, q, r, p0) -> P`` may be given
    instead of a name (tests inject failures this way).

Fallback when the CARE at the current state has no valid solution
    ``"hold"`` keeps the last accepted gain; ``"regularize"`` first retries
    with ``Q + eps max|Q| I`` for eps = 1e-8, 1e-6, 1e-4, then holds;
    ``"raise"`` raises :class:`flmgen.errors.RiccatiError`.

First-step policy (both paths)
    If the first solve of a run fails (after the retry) and no gain has been
    accepted yet, the CARE of the origin linearisation (A(0), B(0) with the
    same weights; for the filter F(0)^T, H^T, the process noise at 0 and V) is
    solved and its gain used (counted as ``initial``). If that fails too there
    is no gain: :class:`RiccatiError` here, status ``NO_GAIN`` with u = 0 in
    the embedded step; both closed loops stop with
    :class:`flmgen.errors.SimulationError`.

Counters (``metrics.json``; the same keys from both paths)
    Per equation E in {``sdre``, ``filter``}: ``E_care_solves`` (solves at
    the current state), ``E_care_failures`` (of those, failed or not
    certified), ``E_care_held``, ``E_care_initial``, ``E_care_regularized``,
    ``E_care_retried``, ``E_care_cold_restarts`` (warm start rejected and the
    cold start used; fast solver only), ``E_care_worst_residual`` (largest
    relative residual of an accepted solution); totals ``care_solves``,
    ``care_failures`` and ``care_fallbacks`` (held + initial + regularized +
    retried of both equations).

A :class:`CarePolicy` is immutable (a design); each run owns a
:class:`CareState` (warm start, last solution, counters), in the spirit of
pinocchio's Model / Data.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from flmgen.control.care_residual import care_residual
from flmgen.control.riccati import CareSolver, solve_care
from flmgen.errors import CompilerError, ParameterError, RiccatiError

FALLBACKS = ("hold", "regularize", "raise")
SOLVERS = ("auto", "scipy", "fast")
#: the regularisation steps of the "regularize" fallback (relative to max|Q|)
REGULARIZATION = (1e-8, 1e-6, 1e-4)

SolveFn = Callable[..., np.ndarray]


@dataclass(frozen=True)
class CareCheck:
    """Outcome of validating a CARE solution (see :func:`check_care`)."""

    ok: bool
    residual: float
    max_real_closed_loop: float
    reason: str = ""


def check_care(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray, p: np.ndarray | None,
               rtol: float = 1e-6, q_min: float | None = None, r_inv: np.ndarray | None = None) -> CareCheck:
    """Validate ``P`` as the stabilising solution of ``A^T P + P A - P B R^-1 B^T P + Q = 0``.

    Parameters
    ----------
    a : (n, n); b : (n, m); q : (n, n); r : (m, m); p : (n, n) or None
    rtol : float
        Largest accepted relative residual (Frobenius, see
        :func:`flmgen.control.riccati.relative_residual`).
    q_min : float, optional
        A lower bound of the eigenvalues of ``Q`` (> 0) if known. Then the
        closed loop is certified Hurwitz without an eigenvalue computation:
        ``Acl^T P + P Acl = -(Q + P B R^-1 B^T P) + E`` with ``E`` the residual
        is negative definite when ``||E||_2 < q_min``, and ``P > 0``
        (Cholesky) proves ``Acl`` Hurwitz (Lyapunov).
    r_inv : ndarray (m, m), optional
        ``R^-1`` if the caller has it.
    """
    if p is None or not np.all(np.isfinite(p)):
        return CareCheck(False, np.inf, np.inf, "non-finite solution")
    scale_p = np.abs(p).max() + 1e-300
    if np.abs(p - p.T).max() > 1e-8 * scale_p:
        return CareCheck(False, np.inf, np.inf, "non-symmetric solution")
    r_inv = r_inv if r_inv is not None else np.linalg.inv(r)
    rel, kt, res = care_residual(a, b, q, r_inv, p)
    if not rel <= rtol:
        return CareCheck(False, rel, np.inf, f"residual {rel:.1e} > {rtol:.0e}")
    if q_min is not None and q_min > 0 and np.linalg.norm(res) < q_min:
        try:
            np.linalg.cholesky(p)
            return CareCheck(True, rel, -0.0)  # certified; max Re not computed
        except np.linalg.LinAlgError:
            pass
    mre = float(np.linalg.eigvals(a - b @ kt).real.max())
    if not mre < 0:
        return CareCheck(False, rel, mre, f"closed loop not Hurwitz (max Re = {mre:.3g})")
    return CareCheck(True, rel, mre)


_NOTICE_SAID: set[str] = set()


def _notice_once(key: str, text: str) -> None:
    if key not in _NOTICE_SAID:
        _NOTICE_SAID.add(key)
        print(f"notice: {text}", file=sys.stderr)


_FAST_OK: list[bool] = []


def fast_solver_available() -> bool:
    """True when the C CARE solver builds and solves a trivial problem; says once on stderr why not
    (the answer is kept for the process)."""
    if not _FAST_OK:
        _FAST_OK.append(_probe_fast())
    return _FAST_OK[0]


def _probe_fast() -> bool:
    try:
        _, status = solve_care(-np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(1))
        if int(status) == 0:
            return True
        _notice_once("fast", f"the C CARE solver does not solve a test problem (status {int(status)}); using scipy")
    except (ImportError, CompilerError, OSError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _notice_once("fast", f"the C CARE solver is not available ({first}); using scipy for every CARE")
    return False


def resolve_solver(solver: str) -> str:
    """``"auto"`` -> ``"auto"`` (fast + scipy retry) if the C solver works, else ``"scipy"``."""
    if solver not in SOLVERS:
        raise ParameterError(f"unknown CARE solver {solver!r}; use one of {', '.join(SOLVERS)}")
    if solver == "auto" and not fast_solver_available():
        return "scipy"
    return solver


def _scipy(a, b, q, r, p0=None):
    return scipy.linalg.solve_continuous_are(a, b, q, r)


@dataclass
class CareStats:
    """Counters of one equation over one run (keys: see the module docstring)."""

    solves: int = 0
    failures: int = 0
    held: int = 0
    initial: int = 0
    regularized: int = 0
    retried: int = 0
    cold_restarts: int = 0
    worst_residual: float = 0.0
    last_failure: str = ""

    @property
    def fallbacks(self) -> int:
        """Solves that used a fallback: held + initial + regularised + retried."""
        return self.held + self.initial + self.regularized + self.retried

    def as_dict(self, prefix: str) -> dict:
        """The counters under ``<prefix>_care_<name>`` keys."""
        keys = ("solves", "failures", "held", "initial", "regularized", "retried", "cold_restarts", "worst_residual")
        return {f"{prefix}_care_{k}": getattr(self, k) for k in keys}


def care_totals(stats: dict[str, CareStats]) -> dict:
    """The metrics of several equations (``{"sdre": ..., "filter": ...}``): per-equation keys and totals."""
    out: dict = {}
    for prefix, st in stats.items():
        out.update(st.as_dict(prefix))
    out["care_solves"] = sum(s.solves for s in stats.values())
    out["care_failures"] = sum(s.failures for s in stats.values())
    out["care_fallbacks"] = sum(s.fallbacks for s in stats.values())
    last = next((s.last_failure for s in stats.values() if s.last_failure), "")
    if last:
        out["care_last_failure"] = last
    return out


@dataclass(frozen=True)
class CarePolicy:
    """How CAREs are solved, validated and what happens on failure (immutable).

    Parameters
    ----------
    solver : {"auto", "scipy", "fast"} or callable
        See the module docstring; a callable ``(a, b, q, r, p0) -> P`` is used as is.
    fallback : {"hold", "regularize", "raise"}
    rtol : float
        Relative CARE residual accepted by :func:`check_care`.
    """

    solver: str | SolveFn = "scipy"
    fallback: str = "hold"
    rtol: float = 1e-6

    def __post_init__(self) -> None:
        if self.fallback not in FALLBACKS:
            raise ParameterError(f"unknown fallback {self.fallback!r}; use one of {', '.join(FALLBACKS)}")
        if not callable(self.solver) and self.solver not in SOLVERS:
            raise ParameterError(f"unknown CARE solver {self.solver!r}; use one of {', '.join(SOLVERS)}")
        if not (isinstance(self.rtol, float | int) and 0 < self.rtol < 1):
            raise ParameterError(f"rtol must be in (0, 1), got {self.rtol!r}")

    @property
    def solver_name(self) -> str:
        """The solver's name ("scipy", "fast", "auto", or a callable's ``__name__``)."""
        return self.solver if isinstance(self.solver, str) else getattr(self.solver, "__name__", "custom")

    def new_state(self, warm_start: bool = True) -> CareState:
        """A fresh per-run state (own solver workspace, no solution yet)."""
        return CareState(self, warm_start)


@dataclass
class CareState:
    """Per-run state of one equation: solver workspace, last solution, counters.

    *warm_start* passes the last solution to the fast solver; the continuous
    loop turns it off (an adaptive integrator needs a right-hand side that is
    a function of the state, not of the solve history).
    """

    policy: CarePolicy
    warm_start: bool = True
    stats: CareStats = field(default_factory=CareStats)
    last_p: np.ndarray | None = None

    def __post_init__(self) -> None:
        solver = self.policy.solver
        self._primary: SolveFn
        self._retry: SolveFn | None = None
        self._fast = None
        if callable(solver):
            self._primary = solver
            return
        name = resolve_solver(solver)
        if name == "scipy":
            self._primary = _scipy
            return
        self._fast = CareSolver()  # compiled on first use
        self._primary = self._solve_fast
        if name == "auto":
            self._retry = _scipy

    def _solve_fast(self, a, b, q, r, p0=None):
        p, status, info = self._fast.solve(a, b, q, r, p0, return_info=True)
        if info.fallback and p is not None:
            self.stats.cold_restarts += 1
        if p is None:  # OK and INACCURATE return P (validated below); the rest fail
            raise RiccatiError(f"fast CARE solver failed (status {int(status)}: {status.name})")
        return p

    def _attempt(self, fn, a, b, q, r, q_min=None, r_inv=None):
        try:
            p = fn(a, b, q, r, self.last_p if self.warm_start else None)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
            return None, f"{type(exc).__name__}: {exc}"
        chk = check_care(a, b, q, r, p, self.policy.rtol, q_min, r_inv)
        if not chk.ok:
            return None, chk.reason
        self.stats.worst_residual = max(self.stats.worst_residual, chk.residual)
        return p, ""

    def solve(self, a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray,
              initial: Callable[[], tuple] | None = None, q_min: float | None = None,
              r_inv: np.ndarray | None = None) -> tuple[np.ndarray, str]:
        """Stabilising ``P`` of the CARE at this state, or the policy's fallback (never NaN).

        *initial* returns ``(a, b, q, r)`` of the origin linearisation's CARE
        (the first-step policy).

        Returns
        -------
        p : ndarray (n, n)
        how : {"solved", "retried", "regularized", "held", "initial"}
            "held" means *p* is not a solution here: the caller keeps its last gain.

        Raises
        ------
        RiccatiError
            With ``fallback="raise"`` at the first failure, or when no gain exists at all.
        """
        st = self.stats
        st.solves += 1
        p, why = self._attempt(self._primary, a, b, q, r, q_min, r_inv)
        if p is not None:
            self.last_p = p
            return p, "solved"
        st.failures += 1
        st.last_failure = why
        if self._retry is not None:
            p, why2 = self._attempt(self._retry, a, b, q, r, q_min, r_inv)
            if p is not None:
                st.retried += 1
                self.last_p = p
                return p, "retried"
            st.last_failure = f"{why}; scipy retry: {why2}"
        if self.policy.fallback == "raise":
            raise RiccatiError(f"CARE failed: {why} (fallback='raise'; use 'hold' or 'regularize')")
        if self.policy.fallback == "regularize":
            qn = np.abs(q).max()
            for eps in REGULARIZATION:
                p, _ = self._attempt(self._primary, a, b, q + eps * qn * np.eye(q.shape[0]), r)
                if p is not None:
                    st.regularized += 1
                    self.last_p = p
                    return p, "regularized"
        if self.last_p is not None:
            st.held += 1
            return self.last_p, "held"
        if initial is not None:
            p, why0 = self._attempt(self._primary, *initial())
            if p is None and self._retry is not None:
                p, why0 = self._attempt(self._retry, *initial())
            if p is not None:
                st.initial += 1
                self.last_p = p
                return p, "initial"
            why = f"{why}; origin linearisation: {why0}"
        raise RiccatiError(f"CARE failed ({why}) and there is no gain to hold")
