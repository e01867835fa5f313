"""Pointwise controllability and observability of an SDC model (paper Section 3, ref. [5], [17]).

At each sample state x the pair (A(x), B(x)) is tested with the PBH test: it
is controllable iff sigma_min([A - lambda I, B]) > 0 for every eigenvalue lambda
of A. The *PBH margin* reported is the smallest such sigma_min over the
eigenvalues, divided by ||[A, B]||_2, a scale-free conditioning measure (the
plain Krylov matrix [B, AB, ...] of a stiff flexible model has a condition
number near 1e20 and says little). Observability of (A(x), H) is the dual.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from flmgen.errors import ParameterError
from flmgen.model.layout import closed_loop_matrix

MEASUREMENTS = ("hub", "hub-modes", "output", "tip")
#: A pair is called controllable / observable when the PBH margin exceeds this.
PBH_TOL = 1e-10
#: most sample states of one check (each costs a few SVDs; the states are held in memory)
MAX_SAMPLES = 100_000


def validate_check_inputs(samples: object, seed: object, alpha: object) -> tuple[int, int, float]:
    """Validate the settings of :func:`check_model`; return them as (int, int, float).

    *samples* must be an integer in 1..:data:`MAX_SAMPLES`, *seed* a
    non-negative integer, *alpha* a finite number (the SDC blend; values
    outside [0, 1] are still exact factorisations).

    Raises
    ------
    ParameterError
        Naming the option (``--samples``, ``--seed``, ``--alpha``).
    """
    if isinstance(samples, bool) or not isinstance(samples, numbers.Integral) or not 1 <= samples <= MAX_SAMPLES:
        raise ParameterError(f"sample count (--samples) must be an integer between 1 and {MAX_SAMPLES}, "
                             f"got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ParameterError(f"seed (--seed) must be a non-negative integer, got {seed!r}")
    if isinstance(alpha, bool) or not isinstance(alpha, numbers.Real) or not math.isfinite(alpha):
        raise ParameterError(f"SDC blend alpha (--alpha) must be a finite number, got {alpha!r}")
    return int(samples), int(seed), float(alpha)


def pbh_margin(A: np.ndarray, B: np.ndarray, dual: bool = False) -> float:
    """min over eigenvalues lambda of A of sigma_min([A - lambda I, B]) / ||[A, B]||_2.

    Zero means (A, B) is uncontrollable at this point. With ``dual=True``, *B*
    is an output matrix C (p, n) and the observability margin of (A, C) is
    returned (the same test on (A^T, C^T)).

    Parameters
    ----------
    A : ndarray, (n, n)
    B : ndarray, (n,) or (n, m); (p, n) or (n,) with ``dual``
    """
    A = np.asarray(A, dtype=float)
    if dual:
        A, B = A.T, np.atleast_2d(np.asarray(B, dtype=float)).T
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    scale = np.linalg.norm(np.hstack([A, B]), 2)
    eye = np.eye(A.shape[0])
    worst = np.inf
    for lam in np.linalg.eigvals(A):
        s = np.linalg.svd(np.hstack([A - lam * eye, B]), compute_uv=False)
        worst = min(worst, s[-1])
    return float(worst / scale) if scale > 0 else 0.0


def measurement_matrix(model, which: str) -> np.ndarray:
    """Output matrix H, (p, N_STATES), for a named measurement set.

    ``hub``: every joint angle. ``hub-modes``: the joint angles and every link's modal displacements
    (paper Section 6.2 case (ii)). ``output``: y_i = alpha_i + v_i(L_i)/L_i (eq. 9), one row per link.
    ``tip``: v_i(L_i), one row per link. The linear maps are read off the model at unit states.
    """
    ns = model.n_states
    lay = model.layout
    if which in ("hub", "hub-modes"):
        idx = lay.encoder_states + (lay.mode_states if which == "hub-modes" else ())
        H = np.zeros((len(idx), ns))
        H[np.arange(len(idx)), idx] = 1.0
        return H
    if which in ("output", "tip"):
        fun = model.output if which == "output" else model.tip_deflection
        return np.asarray(fun(np.eye(ns)), dtype=float).reshape(-1, ns)
    raise ParameterError(f"unknown measurement set {which!r} (choose from {', '.join(MEASUREMENTS)})")


def sample_states(model, count: int, seed: int = 0) -> np.ndarray:
    """The origin plus *count* - 1 seeded random states, (N_STATES, count).

    Box: theta_i in [-pi, pi] rad, theta_i_dot in [-5, 5] rad/s, delta_ik in
    [-0.02, 0.02] m, delta_i_dot in [-0.02, 0.02] * 2 pi f_i m/s (f_i the i-th
    natural frequency; every joint angle and rate, and the modes in state order).
    """
    count, seed, _ = validate_check_inputs(count, seed, 0.0)
    rng = np.random.default_rng(seed)
    lay = model.layout
    hi = np.zeros(model.n_states)
    hi[list(lay.joint_states + lay.rotor_states)] = np.pi
    hi[[i + 1 for i in lay.joint_states + lay.rotor_states]] = 5.0
    freqs = tuple(model.natural_frequencies_hz)
    for k, i in enumerate(lay.mode_states):
        f = freqs[k] if k < len(freqs) else (freqs[-1] if freqs else 0.0)
        hi[i], hi[i + 1] = 0.02, 0.02 * 2 * np.pi * f
    X = rng.uniform(-1.0, 1.0, size=(count, model.n_states)) * hi
    X[0] = 0.0
    return X.T


@dataclass(frozen=True)
class CheckReport:
    """Worst-case PBH margins over the sample states."""

    samples: int
    alpha: float
    controllability_margin: float
    controllable_everywhere: bool
    observability_margin: dict
    observable_everywhere: dict

    def as_dict(self) -> dict:
        """The report as a JSON-ready dict."""
        return {
            "samples": self.samples,
            "alpha": self.alpha,
            "controllability": {"min_pbh_margin": self.controllability_margin,
                                "all_controllable": self.controllable_everywhere},
            "observability": {k: {"min_pbh_margin": self.observability_margin[k],
                                  "all_observable": self.observable_everywhere[k]}
                              for k in self.observability_margin},
            "pbh_tolerance": PBH_TOL,
        }


def check_model(model, samples: int = 100, seed: int = 0, alpha: float = 1.0,
                measurements: tuple[str, ...] = MEASUREMENTS) -> CheckReport:
    """PBH controllability of (A(x), B(x)) and observability of (A(x), H) at sample states.

    Raises
    ------
    ParameterError
        Invalid *samples*, *seed* or *alpha* (:func:`validate_check_inputs`) or measurement set.
    """
    samples, seed, alpha = validate_check_inputs(samples, seed, alpha)
    X = sample_states(model, samples, seed)
    Hs = {m: measurement_matrix(model, m) for m in measurements}
    ctrl = np.inf
    obs = {m: np.inf for m in measurements}
    for k in range(X.shape[1]):
        A, B = model.sdc(X[:, k], alpha)
        ctrl = min(ctrl, pbh_margin(A, B))
        for m, H in Hs.items():
            obs[m] = min(obs[m], pbh_margin(A, H, dual=True))
    return CheckReport(samples, float(alpha), float(ctrl), bool(ctrl > PBH_TOL),
                       {m: float(v) for m, v in obs.items()},
                       {m: bool(v > PBH_TOL) for m, v in obs.items()})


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
        """Fold in the checks at one state.

        Parameters
        ----------
        model : flmgen.model.loader.Model
        x : ndarray, shape (NS,)
            The state (rad, rad/s, m, m/s).
        alpha : float
            The SDC blend of ``model.sdc``.
        gain : ndarray, shape (NU, NS), optional
            The regulator gain at *x*: the fastest closed-loop pole of ``A - B gain`` is recorded (rad/s).
        h : ndarray, shape (p, NS), optional
            The measurement matrix: the observability margin of ``(A, h)`` is recorded.
        """
        a, b = model.sdc(x, alpha)
        self.ctrb_min_margin = min(self.ctrb_min_margin, pbh_margin(a, b))
        if h is not None:
            self.obsv_min_margin = min(self.obsv_min_margin, pbh_margin(a, h, dual=True))
        if gain is not None:
            pole = float(np.abs(np.linalg.eigvals(closed_loop_matrix(a, b, gain))).max())
            self.fastest_pole = max(self.fastest_pole, pole)
        self.samples += 1

    def as_dict(self) -> dict:
        """The worst conditions seen so far, JSON-ready (the ``checks`` entry of ``metrics.json``)."""
        out = {"ctrb_worst_condition": _inv(self.ctrb_min_margin), "pointwise_samples": self.samples}
        if np.isfinite(self.obsv_min_margin):
            out["obsv_worst_condition"] = _inv(self.obsv_min_margin)
        if self.fastest_pole > 0:
            out["fastest_closed_loop_pole_rad_s"] = self.fastest_pole
        return out


def _inv(m: float) -> float:
    return float(1.0 / m) if m > 0 else float("inf")
