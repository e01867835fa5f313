"""What to tell a user whose sampled closed loop diverged: a control rate computed, not guessed.

The sampled loop holds the torque ``u_k = u(x_k)`` of the SDRE law over one control
period ``T = 1 / rate`` while the plant is integrated by ``m`` classical RK4 steps of
``h = T / m``. Linearised about a state x (``A = df/dx``, ``B = df/du`` at ``(x, u(x))``
and ``G = du/dx``, the law's own derivative, which with state-dependent weights and
gains is far from ``-K(x)`` during a large step), one RK4 step of ``x' = A x + B u``
with ``u`` held is ``x+ = R(hA) x + h S(hA) B u`` with
``R(Z) = I + Z + Z^2/2 + Z^3/6 + Z^4/24`` and ``S(Z) = I + Z/2 + Z^2/6 + Z^3/24``;
over the period

    Phi = R^m,   Gamma = (I + R + ... + R^(m-1)) h S B,   dx_(k+1) = (Phi + Gamma G) dx_k.

All three derivatives are central differences (every model has f and the law; no
emitted Jacobian is needed). The loop is stable near that state when the spectral
radius of ``Phi + Gamma G`` is below one. :func:`stable_rate` finds the lowest rate at which it is, at every given
state; :func:`divergence_advice` turns that into the message a stopped run prints,
and says when no rate will help (the continuous closed loop is itself unstable there).
"""

from __future__ import annotations

import numpy as np

#: a rate is stable at a state when the spectral radius of its map is below this
STABLE_RADIUS = 1.0
#: a named rate is this many times the lowest stable one (margin for accuracy and for
#: states between the sampled ones)
RATE_MARGIN = 2.0
#: rates are searched up to this (Hz): :data:`flmgen.sim.loops.MAX_CONTROL_RATE_HZ`
MAX_RATE_HZ = 1e7


def sampled_map(piece: tuple[np.ndarray, np.ndarray, np.ndarray], rate_hz: float, substeps: int) -> np.ndarray:
    """``Phi + Gamma G`` of the ZOH + RK4 loop for ``(A (n, n), B (n, nu), G (nu, n))`` at *rate_hz*."""
    a, b, g = piece
    n = a.shape[0]
    h = 1.0 / (rate_hz * substeps)
    z = h * a
    eye = np.eye(n)
    z2 = z @ z
    z3 = z2 @ z
    r = eye + z + z2 / 2.0 + z3 / 6.0 + (z3 @ z) / 24.0
    s = eye + z / 2.0 + z2 / 6.0 + z3 / 24.0
    phi, acc = eye, np.zeros((n, n))
    for _ in range(substeps):
        acc = acc + phi
        phi = r @ phi
    return phi + acc @ (h * s @ b) @ g


def spectral_radius(m: np.ndarray) -> float:
    """Largest eigenvalue modulus of *m*; ``inf`` when *m* is not finite."""
    if not np.all(np.isfinite(m)):
        return float("inf")
    return float(np.abs(np.linalg.eigvals(m)).max())


def stable_rate(pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray]], substeps: int,
                start_hz: float) -> float | None:
    """The lowest control rate (Hz, on a grid of ratio 2^(1/4) from *start_hz* upwards) at which
    the sampled loop's linearisation is stable at every state in *pieces*; None when none up to
    :data:`MAX_RATE_HZ` is."""
    rate = float(start_hz)
    while rate <= MAX_RATE_HZ:
        if all(spectral_radius(sampled_map(p, rate, substeps)) < STABLE_RADIUS for p in pieces):
            return rate
        rate *= 2.0 ** 0.25
    return None


def _law(regulator, x: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
    """The law's torque at *x* from a fresh gain, as (NU,)."""
    return np.atleast_1d(np.asarray(regulator.control(x, x_ref), dtype=float))


def linearize_loop(model, regulator, x: np.ndarray, x_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A (n, n), B (n, nu), G (nu, n))``: df/dx, df/du at ``(x, u(x))`` and du/dx of the law, by
    central differences with steps ``1e-6 max(1, |x_i|)`` (and likewise for u)."""
    n = x.size
    u0 = _law(regulator, x, x_ref)
    nu = u0.size

    def f(xx, uu):
        return np.asarray(model.f(xx, uu), dtype=float)

    a, b, g = np.empty((n, n)), np.empty((n, nu)), np.empty((nu, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1e-6 * max(1.0, abs(x[i]))
        a[:, i] = (f(x + e, u0) - f(x - e, u0)) / (2 * e[i])
        g[:, i] = (_law(regulator, x + e, x_ref) - _law(regulator, x - e, x_ref)) / (2 * e[i])
    for j in range(nu):
        e = np.zeros(nu)
        e[j] = 1e-6 * max(1.0, abs(u0[j]))
        b[:, j] = (f(x, u0 + e) - f(x, u0 - e)) / (2 * e[j])
    return a, b, g


def loop_pieces(model, regulator, estimator, states, estimates, x_ref: np.ndarray) -> tuple[list, float]:
    """The linearisations the sampled loop must keep stable: the controlled plant
    (:func:`linearize_loop`) at each of *states*, and with an *estimator* the filter's error
    dynamics ``A - k_f H`` (its gain held over the period, no input) at each of *estimates*; and
    the largest real part (1/s) of the continuous closed loop ``A + B G`` over the states.
    States where the model or a Riccati solve fails are skipped."""
    pieces, worst_re = [], -float("inf")
    for x in states:
        try:
            a, b, g = linearize_loop(model, regulator, np.asarray(x, dtype=float), x_ref)
        except Exception:  # noqa: BLE001 - an unusable state only drops out of the advice
            continue
        if np.all(np.isfinite(a + b @ g)):
            worst_re = max(worst_re, float(np.linalg.eigvals(a + b @ g).real.max()))
            pieces.append((a, b, g))
    if estimator is not None:
        h = np.asarray(estimator.h, dtype=float)
        for xh in estimates:
            try:
                xh = np.asarray(xh, dtype=float)
                a = linearize_loop(model, regulator, xh, x_ref)[0]
                kf = np.asarray(estimator.gain(xh), dtype=float).reshape(a.shape[0], -1)
            except Exception:  # noqa: BLE001
                continue
            n = a.shape[0]
            pieces.append((a - kf @ h, np.zeros((n, 1)), np.zeros((1, n))))
    return pieces, worst_re


def divergence_advice(pieces: list, worst_re: float, rate_hz: float, substeps: int,
                      continuous_failure: str | None = None) -> str:
    """The advice a diverged sampled run prints.

    Parameters
    ----------
    pieces, worst_re
        :func:`loop_pieces` along the continuous loop's trajectory over the same time (the states
        the sampled loop should pass through at a sufficient rate).
    rate_hz : float
        The control rate the run used (Hz).
    substeps : int
        RK4 steps per control period.
    continuous_failure : str, optional
        Why the continuous loop (no sampling at all) stopped over the same time, if it did: then
        no control rate can help.
    """
    if continuous_failure is not None:
        return (f"The loop without sampling fails over the same time too ({continuous_failure}), so no control "
                "rate will help: check the weights, the reference and the model.")
    if not pieces:
        return "No state of the run could be linearised; check the model, the weights and the reference."
    if worst_re > 0:
        return (f"The continuous closed loop is itself unstable along the run (an eigenvalue of its linearisation "
                f"with real part {worst_re:.3g} 1/s), so no control rate will help: check the weights, the reference "
                "and the model.")
    radius = max(spectral_radius(sampled_map(p, rate_hz, substeps)) for p in pieces)
    fastest = max(float(np.abs(np.linalg.eigvals(a + b @ g)).max()) for a, b, g in pieces)
    lowest = stable_rate(pieces, substeps, rate_hz)
    where = (f"Linearised along the loop's trajectory (fastest pole {fastest:.3g} rad/s, controller and filter), "
             f"the sampled loop at {rate_hz:g} Hz with {substeps} RK4 step(s) per sample has spectral radius "
             f"{radius:.6g}")
    if lowest is None:
        return where + f"; no rate up to {MAX_RATE_HZ:g} Hz makes it stable: check the weights and the model."
    if radius < STABLE_RADIUS:
        return (where + ", stable along that trajectory: the run left it (noise, a large state, or the model); "
                        f"raise the control rate (--control-rate {_round_up(RATE_MARGIN * rate_hz)}) or check the "
                        "weights and the model.")
    return where + f"; it is stable from about {lowest:.0f} Hz: use --control-rate {_round_up(RATE_MARGIN * lowest)}."


def _round_up(rate: float) -> str:
    """*rate* rounded up to two significant digits, as text (10091 -> "11000")."""
    digits = 10 ** max(0, int(np.floor(np.log10(rate))) - 1)
    return f"{int(np.ceil(rate / digits) * digits)}"
