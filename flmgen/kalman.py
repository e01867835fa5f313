"""SDRE Kalman filter (paper Section 4, eqs. 17-22) and the measurement cases.

The estimate follows eq. 20,
``xhat' = F(xhat) xhat + G(xhat) u + k_f(xhat) (y - H xhat)``, with
``k_f = Gamma H^T V^-1`` and ``Gamma`` the stabilising solution of the filter
Riccati equation (21) ``F Gamma + Gamma F^T - Gamma H^T V^-1 H Gamma + K W K^T = 0``,
solved as the CARE ``(F^T, H^T, K W K^T, V)`` with the same validation and
fallback as the regulator (:class:`flmgen.sdre.CareGain`).

Measurement cases (``H`` selects states, so ``h(x) = H x`` exactly):

``kf-hub``
    the hub angle theta alone (hub encoder);
``kf-full``
    theta and every modal coordinate delta_1..delta_N (encoder plus strain
    gauges calibrated to modal coordinates). For the paper's 2-mode model
    this is (theta, delta1, delta2) with its V = diag(0.1, 0.3, 1.5); for
    N != 2 modes the design V is 0.1 for theta, 0.3 for delta1 and 1.5 for
    every further delta_i.

These are the filter's *design* covariances; the noise actually injected into
the simulated plant and sensors is :class:`TrueNoise`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flmgen.errors import ParameterError
from flmgen.sdre import CareGain

CASES = ("kf-hub", "kf-full")
NOISE_INPUTS = ("input", "identity")


def measured_indices(n_modes: int, case: str) -> tuple[int, ...]:
    """State indices measured in *case* (see module docstring)."""
    if case == "kf-hub":
        return (0,)
    if case == "kf-full":
        return (0,) + tuple(2 + 2 * i for i in range(n_modes))
    raise ParameterError(f"unknown measurement case {case!r}; use one of {CASES}")


def selection_matrix(n_states: int, indices: tuple[int, ...]) -> np.ndarray:
    """``H`` (len(indices), n_states) picking *indices* out of the state."""
    h = np.zeros((len(indices), n_states))
    h[np.arange(len(indices)), indices] = 1.0
    return h


@dataclass(frozen=True)
class FilterDesign:
    """Design covariances of eq. 22 and the process-noise weight ``K`` of eq. 17.

    Parameters
    ----------
    w : float
        Process-noise intensity ``W`` (paper: 0.5). With ``noise_input="input"``
        the noise is a hub-torque disturbance, units N^2 m^2 s.
    v : ndarray, shape (n_y,)
        Diagonal of the measurement-noise intensity ``V`` (paper: 0.1, 0.3, 1.5;
        rad^2 s for theta, m^2 s for delta_i).
    noise_input : {"input", "identity"}
        The paper's ``K``: ``"input"`` (default) is ``K(xhat) = g(xhat)``, the
        process noise entering where the torque does (eq. 17 with a scalar w);
        ``"identity"`` is ``K = I`` with ``W = w I`` on every state.
    """

    w: float
    v: np.ndarray
    noise_input: str = "input"

    def __post_init__(self) -> None:
        if self.noise_input not in NOISE_INPUTS:
            raise ParameterError(f"noise_input must be one of {NOISE_INPUTS}, got {self.noise_input!r}")
        if not self.w > 0 or np.any(np.asarray(self.v) <= 0):
            raise ParameterError("filter design covariances W and V must be positive")


def paper_design(n_modes: int, case: str, w: float = 0.5, noise_input: str = "input") -> FilterDesign:
    """Section 6.2's W = 0.5 and V = diag(0.1, 0.3, 1.5) restricted/extended to *case*."""
    idx = measured_indices(n_modes, case)
    v = [0.1] + [0.3 if i == 0 else 1.5 for i in range(len(idx) - 1)]
    return FilterDesign(w=w, v=np.array(v), noise_input=noise_input)


@dataclass(frozen=True)
class TrueNoise:
    """Noise injected into the simulated plant and sensors (not the filter's design).

    Defaults model a small laboratory rig:

    torque_psd : float
        PSD of a white hub-torque disturbance (servo-amplifier current noise),
        N^2 m^2 s; held over each control interval, so its per-sample standard
        deviation is ``sqrt(torque_psd * rate)``. The default 1e-9 gives 1 mN m
        per sample at 1 kHz (3.2 mN m at 10 kHz), about 0.1 % of the torque the
        scenario needs.
    hub_angle_std : float
        Hub encoder, rad per sample: a 4096-count/rev optical encoder's
        quantisation, ``2 pi / 4096 / sqrt(12)`` = 4.4e-4 rad, taken as Gaussian.
    delta_std : float
        Strain-gauge bridges calibrated to modal coordinates, m per sample:
        5e-5 m, i.e. 0.7 microstrain at the root of the default beam for
        delta1 (4 microstrain for delta2), a typical gauge-amplifier noise floor.
    """

    torque_psd: float = 1e-9
    hub_angle_std: float = 2 * np.pi / 4096 / np.sqrt(12.0)
    delta_std: float = 5e-5

    def __post_init__(self) -> None:
        if min(self.torque_psd, self.hub_angle_std, self.delta_std) < 0:
            raise ParameterError("noise levels must be >= 0")

    def sensor_std(self, indices: tuple[int, ...]) -> np.ndarray:
        """Per-sample standard deviation of each measured state."""
        return np.array([self.hub_angle_std if i == 0 else self.delta_std for i in indices])


NO_NOISE = TrueNoise(0.0, 0.0, 0.0)


class SDREKalmanFilter:
    """The SDRE Kalman filter of eqs. 20-21 for a measurement case.

    Parameters
    ----------
    model : flmgen.model.Model
    case : {"kf-hub", "kf-full"}
    design : FilterDesign, optional
        Default :func:`paper_design`.
    solver, fallback : see :class:`flmgen.sdre.CareGain`.
    alpha : float
        SDC parameterisation for ``F(xhat)``.
    """

    def __init__(
        self,
        model,
        case: str,
        design: FilterDesign | None = None,
        solver: str = "scipy",
        fallback: str = "hold",
        alpha: float = 1.0,
    ) -> None:
        self.model = model
        self.case = case
        self.indices = measured_indices(model.n_modes, case)
        self.h = selection_matrix(model.n_states, self.indices)
        self.design = design if design is not None else paper_design(model.n_modes, case)
        if len(self.design.v) != len(self.indices):
            raise ParameterError(f"V has {len(self.design.v)} entries, case {case} measures {len(self.indices)}")
        self.v = np.diag(np.asarray(self.design.v, dtype=float))
        self.v_inv = np.diag(1.0 / np.asarray(self.design.v, dtype=float))
        self.alpha = alpha
        self.care = CareGain(solver, fallback)
        self._ht = self.h.T.copy()
        self._last_gain: np.ndarray | None = None

    @property
    def stats(self):
        return self.care.stats

    def process_cov(self, xhat: np.ndarray) -> np.ndarray:
        """``K W K^T`` at *xhat* (n_states, n_states)."""
        if self.design.noise_input == "identity":
            return self.design.w * np.eye(self.model.n_states)
        k = self.model.g(xhat)
        return self.design.w * np.outer(k, k)

    def gain(self, xhat: np.ndarray) -> np.ndarray:
        """Filter gain ``k_f(xhat) = Gamma H^T V^-1`` (n_states, n_y), eq. 20-21."""
        f, _ = self.model.sdc(xhat, self.alpha)
        qf = self.process_cov(xhat)

        def initial():
            f0, _ = self.model.linearize()
            return f0.T, self._ht, self.process_cov(np.zeros(self.model.n_states)), self.v

        gamma, held = self.care.solve(f.T, self._ht, qf, self.v, initial, r_inv=self.v_inv)
        if held and self._last_gain is not None:
            return self._last_gain
        self._last_gain = gamma @ self._ht @ self.v_inv
        return self._last_gain

    def derivative(self, xhat: np.ndarray, u: float, y: np.ndarray, kf: np.ndarray) -> np.ndarray:
        """Right-hand side of eq. 20 with the gain *kf* (held over a sample)."""
        return self.model.f(xhat, u) + kf @ (y - xhat[list(self.indices)])
