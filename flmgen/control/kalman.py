"""SDRE Kalman filter (paper Section 4, eqs. 17-22), the Python reference implementation.

The estimate follows eq. 20,
``xhat' = F(xhat) xhat + G(xhat) u + k_f(xhat) (y - H xhat)``, with
``k_f = Gamma H^T V^-1`` and ``Gamma`` the stabilising solution of the filter
Riccati equation (21) ``F Gamma + Gamma F^T - Gamma H^T V^-1 H Gamma + K W K^T = 0``,
solved as the CARE ``(F^T, H^T, K W K^T, V)`` with the validation, fallback
and first-step policies of :mod:`flmgen.control.care_policy`.

Integration (the same in the compiled step ``NAME_kf_step``): at each sample
the gain is computed once at the estimate and held, with the measurement,
over the stages of the integrator (one classical RK4 step per sample in
:func:`flmgen.sim.loops.run_sampled`), so one filter CARE is solved per sample.

The measurement cases and the design covariances are in :mod:`flmgen.control.design`;
the noise actually injected into the simulated plant and sensors is
:class:`TrueNoise`. The filter is an immutable design; each run owns a
:class:`FilterData` (:meth:`SDREKalmanFilter.new_data`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flmgen.control.care_policy import CarePolicy, CareState, SolveFn
from flmgen.control.design import CASES, FilterDesign, measured_indices, paper_design, selection_matrix
from flmgen.control.sdre import finite_vector
from flmgen.errors import ParameterError

__all__ = ["CASES", "NO_NOISE", "FilterData", "SDREKalmanFilter", "TrueNoise", "measured_indices", "paper_design"]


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
        vals = (self.torque_psd, self.hub_angle_std, self.delta_std)
        if not all(np.isfinite(v) and v >= 0 for v in vals):
            raise ParameterError(f"noise levels must be finite and >= 0, got {vals}")

    def sensor_std(self, indices: tuple[int, ...], angle_states: tuple[int, ...] = (0,)) -> np.ndarray:
        """Per-sample standard deviation of each measured state; *angle_states* are the encoders'
        states (the joint angles, or the rotor angles of elastic joints: :attr:`flmgen.model.layout.Layout.encoder_states`),
        the rest strain gauges."""
        return np.array([self.hub_angle_std if i in angle_states else self.delta_std for i in indices])


NO_NOISE = TrueNoise(0.0, 0.0, 0.0)


@dataclass
class FilterData:
    """Per-run state of an :class:`SDREKalmanFilter`: the CARE state and the held gain."""

    care: CareState
    gain: np.ndarray | None = None
    last_how: str = ""

    @property
    def stats(self):
        """The CARE counters of this run (:class:`flmgen.control.care_policy.CareStats`)."""
        return self.care.stats


@dataclass(frozen=True, eq=False)
class SDREKalmanFilter:
    """The SDRE Kalman filter of eqs. 20-21 for a measurement case (immutable design).

    Parameters
    ----------
    model : flmgen.model.loader.Model
    case : {"kf-hub", "kf-full"}
        kf-hub measures every joint angle, kf-full also every link's modal displacements
        (:func:`flmgen.control.design.measured_indices`); the process noise enters with the joint
        torques, ``K = G(xhat)`` (NS, NU), ``K W K^T = w G G^T``.
    design : FilterDesign, optional
        Default :func:`flmgen.control.design.paper_design`.
    solver, fallback : see :mod:`flmgen.control.care_policy`.
    alpha : float
        SDC parameterisation for ``F(xhat)``.
    """

    model: object
    case: str
    design: FilterDesign | None = None
    solver: str | SolveFn = "scipy"
    fallback: str = "hold"
    alpha: float = 1.0
    indices: tuple = field(init=False)
    h: np.ndarray = field(init=False, repr=False)
    v: np.ndarray = field(init=False, repr=False)
    v_inv: np.ndarray = field(init=False, repr=False)
    policy: CarePolicy = field(init=False, repr=False)

    def __post_init__(self) -> None:
        model = self.model
        indices = measured_indices(model.layout, self.case)
        design = self.design if self.design is not None else paper_design(model.layout, self.case)
        if len(design.v) != len(indices):
            raise ParameterError(f"V has {len(design.v)} entries, case {self.case} measures {len(indices)}")
        if not np.isfinite(self.alpha):
            raise ParameterError(f"alpha must be finite, got {self.alpha!r}")
        h = selection_matrix(model.n_states, indices)
        v = np.diag(np.asarray(design.v, dtype=float))
        for name, value in (("indices", indices), ("design", design), ("h", h), ("v", v),
                            ("v_inv", np.diag(1.0 / np.asarray(design.v, dtype=float))),
                            ("policy", CarePolicy(self.solver, self.fallback))):
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    def new_data(self, warm_start: bool = True) -> FilterData:
        """A fresh per-run workspace (no gain yet, zero counters)."""
        return FilterData(self.policy.new_state(warm_start))

    def process_cov(self, xhat: np.ndarray) -> np.ndarray:
        """``K W K^T`` at *xhat* (n_states, n_states)."""
        if self.design.noise_input == "identity":
            return self.design.w * np.eye(self.model.n_states)
        k = np.asarray(self.model.g(xhat), dtype=float)
        return self.design.w * (k @ k.T)

    def gain(self, xhat: np.ndarray, data: FilterData | None = None) -> np.ndarray:
        """Filter gain ``k_f(xhat) = Gamma H^T V^-1`` (n_states, n_y), eq. 20-21.

        Without *data* the gain is computed from scratch (a fresh workspace).
        """
        xhat = finite_vector(xhat, self.model.n_states, "the estimate xhat")
        data = data if data is not None else self.new_data(warm_start=False)
        f, _ = self.model.sdc(xhat, self.alpha)
        qf = self.process_cov(xhat)
        ht = self.h.T

        def initial():
            f0 = self.model.linearize()[0]
            return np.asarray(f0).T, ht, self.process_cov(np.zeros(self.model.n_states)), self.v

        gamma, how = data.care.solve(np.asarray(f).T, ht, qf, self.v, initial, r_inv=self.v_inv)
        data.last_how = how
        if how == "held" and data.gain is not None:
            return data.gain
        data.gain = gamma @ ht @ self.v_inv
        return data.gain

    def derivative(self, xhat: np.ndarray, u: np.ndarray, y: np.ndarray, kf: np.ndarray) -> np.ndarray:
        """Right-hand side of eq. 20 with the gain *kf* (held over a sample) and the torques *u* (NU,)."""
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
            raise ParameterError(f"the filter got a non-finite torque or measurement (u = {u!r}, y = {y!r})")
        return self.model.f(xhat, u) + kf @ (y - xhat[list(self.indices)])
