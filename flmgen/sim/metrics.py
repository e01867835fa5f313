"""Performance metrics of a recorded run (the ``metrics.json`` entries).

All metrics are computed on the recorded trajectory of a :class:`flmgen.sim.loops.Run`
(resolution ``1 / record_rate_hz``).
"""

from __future__ import annotations

import numpy as np

from flmgen.model.validity import deflection_ratio


def settling_time(t: np.ndarray, y: np.ndarray, target: float, band: float = 0.02) -> float:
    """First time after which ``|y - target| <= band * |target|`` holds to the end (s).

    Returns ``inf`` if the signal is outside the band at the last sample.
    """
    tol = band * abs(target) if target != 0 else band
    outside = np.nonzero(np.abs(y - target) > tol)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("inf")
    return float(t[outside[-1] + 1])


def overshoot_pct(y: np.ndarray, start: float, target: float) -> float:
    """Overshoot beyond *target* in percent of the step ``target - start`` (>= 0)."""
    step = target - start
    if step == 0:
        return 0.0
    beyond = (y - target) / step
    return float(max(0.0, beyond.max()) * 100.0)


#: Defaults of :func:`decay_time`: 2 % of the peak, 5 x the steady-state RMS,
#: the steady state measured over the last quarter of the record.
DECAY_FRACTION = 0.02
DECAY_NOISE_MULTIPLE = 5.0
DECAY_TAIL = 0.25


def noise_floor(d: np.ndarray, tail: float = DECAY_TAIL) -> tuple[float, bool]:
    """Steady-state RMS of *d* over the last *tail* fraction of the record.

    Parameters
    ----------
    d : ndarray, shape (K,)
        A recorded signal (e.g. a modal coordinate, m).
    tail : float
        Fraction of the record (at its end) taken as the steady state, in (0, 1).

    Returns
    -------
    (rms, steady) : (float, bool)
        The RMS of the tail (units of *d*), and whether the tail looks steady:
        the RMS of its first half is at most 1.5 times that of its second half
        (a signal still decaying faster than that within the tail has not
        reached its floor yet).
    """
    n = len(d)
    k = max(4, int(round(tail * n)))
    if n < k:
        return 0.0, False
    seg = np.asarray(d[n - k:], dtype=float)
    first, second = seg[: k // 2], seg[k // 2:]
    r1, r2 = float(np.sqrt(np.mean(first**2))), float(np.sqrt(np.mean(second**2)))
    return float(np.sqrt(np.mean(seg**2))), r1 <= 1.5 * r2


def decay_band(d: np.ndarray, fraction: float = DECAY_FRACTION, noise_multiple: float = DECAY_NOISE_MULTIPLE,
               tail: float = DECAY_TAIL) -> float:
    """Half-width of the band that :func:`decay_time` waits for ``|d|`` to stay in (units of *d*).

    ``max(fraction * peak, noise_multiple * floor)`` with ``floor`` the
    steady-state RMS of :func:`noise_floor` when the tail is steady, else
    ``fraction * peak``. ``inf`` when that noise band exceeds 10 % of the peak
    (the transient is not clearly above its steady level: an oscillation that
    does not decay within the record, or noise with no transient above it).
    """
    peak = float(np.abs(d).max()) if len(d) else 0.0
    band = fraction * peak
    floor, steady = noise_floor(d, tail)
    if steady and noise_multiple * floor > band:
        if noise_multiple * floor > 0.1 * peak:
            return float("inf")
        band = noise_multiple * floor
    return band


def decay_time(t: np.ndarray, d: np.ndarray, fraction: float = DECAY_FRACTION,
               noise_multiple: float = DECAY_NOISE_MULTIPLE, tail: float = DECAY_TAIL) -> float:
    """Time after which ``|d|`` stays inside the decay band to the end of the record (s).

    The band (:func:`decay_band`) is the larger of *fraction* of the peak of
    ``|d|`` and *noise_multiple* times the steady-state RMS measured over the
    last *tail* of the record, so measurement/process noise that keeps a
    decayed mode jittering (the filter cases) does not count as vibration:
    a 2 % band alone is crossed by the noise long after the transient died out.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times, s.
    d : ndarray, shape (K,)
        The signal (e.g. a modal coordinate delta_i, m).
    fraction, noise_multiple, tail : float
        See above (defaults 0.02, 5, 0.25).

    Returns
    -------
    float
        The decay time (s); ``t[0]`` if ``|d|`` never leaves the band, ``0.0``
        for an identically zero signal, and ``inf`` (``null`` in metrics.json,
        ``-`` in the tables) when the signal does not decay within the run: it
        is outside the band at the last sample, or its steady level is not
        clearly below its peak (see :func:`decay_band`).
    """
    mag = np.abs(d)
    peak = mag.max()
    if peak == 0:
        return 0.0
    band = decay_band(d, fraction, noise_multiple, tail)
    if not np.isfinite(band):
        return float("inf")
    above = np.nonzero(mag > band)[0]
    if above.size == 0:
        return float(t[0])
    if above[-1] == len(t) - 1:
        return float("inf")
    return float(t[above[-1] + 1])


def decay_time_2pct(t: np.ndarray, d: np.ndarray, fraction: float = DECAY_FRACTION) -> float:
    """The former definition: time after which ``|d|`` stays below *fraction* of its peak (s).

    Kept for comparison (tests, benchmarks); it counts noise crossings of the
    band as vibration.
    """
    mag = np.abs(d)
    peak = mag.max()
    if peak == 0:
        return 0.0
    above = np.nonzero(mag > fraction * peak)[0]
    if above[-1] == len(t) - 1:
        return float("inf")
    return float(t[above[-1] + 1])


def rms(e: np.ndarray, axis: int = 0) -> np.ndarray:
    """Root mean square of *e* along *axis*.

    Parameters
    ----------
    e : ndarray, shape (K, ...)
        Samples (any unit).
    axis : int

    Returns
    -------
    ndarray
        RMS in the unit of *e*, *axis* removed.
    """
    return np.sqrt(np.mean(np.square(e), axis=axis))


def run_metrics(run, model) -> dict:
    """Metrics of *run* (a :class:`flmgen.sim.loops.Run`) of *model*, JSON-ready, one schema for every model.

    ``joints``
        per joint angle name (``theta``; ``theta1``, ...): ``reference_rad``, ``settling_time_s`` (2 %
        band of its step; inf, ``null`` in JSON, if it never settles), ``overshoot_pct``,
        ``final_theta_rad``, ``peak_torque_Nm`` (of that joint's torque);
    ``links``
        per link (``"1"``, ``"2"``, ...): ``peak_delta_m``, ``vibration_decay_s`` and
        ``vibration_band_m`` per mode of the link (:func:`decay_time`, the time after which ``|delta|``
        stays within the larger of 2 % of its peak and 5 x its steady-state RMS, inf when it does not
        decay within the run; :func:`decay_band`), and ``peak_tip_deflection_m`` (``|v_i(L_i)|``);
    the summary over the joints and links
        ``settling_time_s`` (the slowest joint), ``overshoot_pct`` and ``peak_torque_Nm`` (the
        largest), ``peak_delta_m`` / ``vibration_decay_s`` / ``vibration_band_m`` over every mode by
        state name, ``peak_tip_deflection_m`` (the largest) and ``peak_tip_deflection_ratio`` (the
        largest ``|v_i(L_i)| / L_i``, :func:`flmgen.model.validity.deflection_ratio`; the
        small-deflection model holds to about 0.1; with modes only);

    plus ``loop``, ``estimation_rms`` (per state) and ``measurement_rms`` (raw sensor error per measured
    state) in the filter cases, the run's CARE counters and pointwise checks, and ``wall_s``.

    For a model with gravity (``symmetry == "none"``) the vibration decay is measured about the static
    equilibrium of the reference (``delta - delta_eq``: the links settle to their sag, not to zero),
    and ``equilibrium`` records the holding inputs (``u_eq_Nm``, one per input; V for a motor), the elastic
    joints' rotor angles and the sag (by state name).
    """
    t, x, u = run.t, run.x, np.asarray(run.u).reshape(len(run.t), -1)
    lay = model.layout
    names = run.state_names
    x_eq = np.zeros(x.shape[1])
    joints: dict = {}
    for j, i in enumerate(lay.joint_states):
        ref = float(run.x_ref[i])
        joints[names[i]] = {"reference_rad": ref, "settling_time_s": settling_time(t, x[:, i], ref),
                            "overshoot_pct": overshoot_pct(x[:, i], float(x[0, i]), ref),
                            "final_theta_rad": float(x[-1, i]), "peak_torque_Nm": float(np.abs(u[:, j]).max())}
    out: dict = {"loop": run.loop}
    if model.symmetry == "none":
        x_eq, u_eq = model.equilibrium(np.asarray(run.x_ref)[list(lay.joint_states)])
        held = [*lay.rotor_states, *lay.mode_states]    # the elastic joints' rotors (theta + tau/k) and the sag
        out["equilibrium"] = {"u_eq_Nm": [float(v) for v in u_eq], **{names[i]: float(x_eq[i]) for i in held}}
    tip = np.abs(np.asarray(model.tip_deflection(x.T))).reshape(lay.n_links, -1)
    links: dict = {}
    for k, modes in enumerate(lay.link_mode_states):
        links[str(k + 1)] = {"peak_delta_m": {names[i]: float(np.abs(x[:, i]).max()) for i in modes},
                             "vibration_decay_s": {names[i]: decay_time(t, x[:, i] - x_eq[i]) for i in modes},
                             "vibration_band_m": {names[i]: decay_band(x[:, i]) for i in modes},
                             "peak_tip_deflection_m": float(tip[k].max())}
    out.update({
        "settling_time_s": max(v["settling_time_s"] for v in joints.values()),
        "overshoot_pct": max(v["overshoot_pct"] for v in joints.values()),
        "peak_torque_Nm": max(v["peak_torque_Nm"] for v in joints.values()),
        "peak_delta_m": {k: v for link in links.values() for k, v in link["peak_delta_m"].items()},
        "vibration_decay_s": {k: v for link in links.values() for k, v in link["vibration_decay_s"].items()},
        "vibration_band_m": {k: v for link in links.values() for k, v in link["vibration_band_m"].items()},
        "joints": joints,
        "links": links,
        "peak_tip_deflection_m": float(tip.max()),
    })
    if run.xhat is not None:
        err = rms(run.xhat - x)
        out["estimation_rms"] = {n: float(e) for n, e in zip(names, err)}
        meas = rms(run.y - x[:, list(run.measured)])
        out["measurement_rms"] = {names[i]: float(e) for i, e in zip(run.measured, meas)}
    out.update(run.stats)
    out["wall_s"] = float(run.wall_s)
    if model.n_modes > 0:
        out["peak_tip_deflection_ratio"] = float(np.max(deflection_ratio(model, run.x)))
    return out
