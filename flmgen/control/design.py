"""Controller and filter designs: the weights of eq. 12 and the covariances of eq. 22.

The paper's Section 6.1 weights (:func:`paper_weights`) and Section 6.2 filter
design (:func:`paper_design`) live here side by side, with the measurement
cases they refer to. All designs are immutable.

The paper's design (one link, two modes) is applied joint by joint and link by link to every
model, read off its :class:`flmgen.model.layout.Layout`:

Weights
    ``1 + 10 z^2`` on every joint angle theta_i, joint rate and modal rate, ``1 + 100 z^2`` on every
    modal displacement delta_ik, ``R = r I`` (r = 2 on every joint torque; a vector r gives
    ``R = diag(r)``).
Measurement cases (``H`` selects states, so ``h(x) = H x`` exactly)
    ``kf-hub``: one encoder per joint angle (V = 0.1 each); ``kf-full``: also strain gauges calibrated
    to every link's modal coordinates (per link V = 0.3 for its first mode, 1.5 for the others), ordered
    joints first, then link 1's modes, link 2's, ... For the paper's model this is (theta, delta1,
    delta2) with its V = diag(0.1, 0.3, 1.5).
Process noise
    W = w I on the joint torques, K = G(xhat) (NS, NU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flmgen.errors import ParameterError
from flmgen.model.layout import Layout

WEIGHT_ON = ("error", "state")
CASES = ("kf-hub", "kf-full")
NOISE_INPUTS = ("input", "identity")


# --- regulator weights (Section 6.1) ------------------------------------------------
@dataclass(frozen=True)
class Weights:
    """State-dependent weights of eq. 12: ``Q(z) = diag(base + gain * z**2)``, ``R`` diagonal.

    Parameters
    ----------
    base, gain : ndarray, shape (n_states,)
        ``beta_i = base_i + gain_i * z_i**2`` (Section 6.1: base 1, gain 10 for
        angles/rates, 100 for modal displacements).
    r : float or sequence of float
        Input weight ``R`` (1/(N m)^2; Section 6.1: 2). A float is ``R = r I``
        for any number of inputs (kept a float); a sequence (one value per
        input) is ``R = diag(r)`` (kept a read-only array).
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
        try:
            r_arr = np.array(self.r, dtype=float)
            base = np.array(self.base, dtype=float)
            gain = np.array(self.gain, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"weights must be real numbers: {exc}") from None
        if r_arr.ndim > 1 or r_arr.size == 0 or not (np.all(np.isfinite(r_arr)) and np.all(r_arr > 0)):
            raise ParameterError(f"R must be positive and finite (a number or one per input), got {self.r!r}")
        if r_arr.ndim == 0:
            r = float(r_arr)
        else:
            r = r_arr
            r.flags.writeable = False
        if base.ndim != 1 or base.shape != gain.shape or base.size == 0:
            raise ParameterError(f"Q weights base and gain must be 1-D of one length, got {base.shape} and {gain.shape}")
        if not (np.all(np.isfinite(base)) and np.all(np.isfinite(gain))):
            raise ParameterError("Q weights must be finite")
        if np.any(base <= 0) or np.any(gain < 0):
            raise ParameterError("Q weights need base > 0 and gain >= 0")
        base.flags.writeable = False
        gain.flags.writeable = False
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "gain", gain)
        object.__setattr__(self, "r", r)

    def r_vector(self, n_inputs: int) -> np.ndarray:
        """The diagonal of ``R`` for *n_inputs* inputs, shape (n_inputs,).

        Raises
        ------
        ParameterError
            When a per-input ``r`` has another length.
        """
        if isinstance(self.r, float):
            return np.full(n_inputs, self.r)
        if len(self.r) != n_inputs:
            raise ParameterError(f"R has {len(self.r)} entries, the model has {n_inputs} inputs")
        return np.array(self.r, dtype=float)

    def q_diag(self, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """Diagonal of ``Q`` at state *x* (shape (n_states,))."""
        z = x - x_ref if self.on == "error" else x
        return self.base + self.gain * z * z


def paper_weights(layout: Layout, on: str = "error", r: float = 2.0) -> Weights:
    """Section 6.1's ``Q(x)``, ``R`` on the model of *layout*.

    ``beta = 1 + 10 z^2`` for every joint angle, joint rate and modal rate, ``beta = 1 + 100 z^2`` for
    every modal displacement of every link; ``R = r I``.

    The default ``on="error"`` evaluates the betas on the tracking error: it is
    the reading that reproduces Figure 3 (1.57 rad in about 4 s, no overshoot)
    on the derived model; ``on="state"`` (betas on the raw state) makes the
    theta weight grow as the hub approaches 1.57 rad.
    """
    gain = np.full(layout.n_states, 10.0)
    gain[list(layout.mode_states)] = 100.0
    return Weights(base=np.ones(layout.n_states), gain=gain, r=r, on=on)


# --- filter design (Section 6.2) -----------------------------------------------------
def measured_indices(layout: Layout, case: str) -> tuple[int, ...]:
    """State indices measured in *case* (see the module docstring): the joint encoders (kf-hub; the motor
    side, theta_m, of an elastic joint), then every link's modal displacements (kf-full)."""
    if case not in CASES:
        raise ParameterError(f"unknown measurement case {case!r}; use one of {CASES}")
    return layout.encoder_states + (layout.mode_states if case == "kf-full" else ())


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
        try:
            w = float(self.w)
            v = np.array(self.v, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"filter design covariances must be real numbers: {exc}") from None
        if not (np.isfinite(w) and w > 0) or v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ParameterError("filter design covariances W and V must be positive and finite")
        v.flags.writeable = False
        object.__setattr__(self, "w", w)
        object.__setattr__(self, "v", v)


def paper_design(layout: Layout, case: str, w: float = 0.5, noise_input: str = "input") -> FilterDesign:
    """Section 6.2's W = 0.5 and V on the model of *layout*: V = 0.1 per joint encoder and, in kf-full,
    per link 0.3 for its first mode and 1.5 for the others (the paper's V = diag(0.1, 0.3, 1.5))."""
    measured_indices(layout, case)  # validates the case
    v = [0.1] * len(layout.joint_states)
    if case == "kf-full":
        v += [0.3 if k == 0 else 1.5 for link in layout.link_mode_states for k in range(len(link))]
    return FilterDesign(w=w, v=np.array(v), noise_input=noise_input)
