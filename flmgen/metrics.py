"""Performance metrics of a recorded run (the ``metrics.json`` entries).

All metrics are computed on the recorded trajectory of a :class:`flmgen.loops.Run`
(resolution ``1 / record_rate_hz``).
"""

from __future__ import annotations

import numpy as np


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


def decay_time(t: np.ndarray, d: np.ndarray, fraction: float = 0.02) -> float:
    """Time after which ``|d|`` stays below *fraction* of its peak (s)."""
    mag = np.abs(d)
    peak = mag.max()
    if peak == 0:
        return 0.0
    above = np.nonzero(mag > fraction * peak)[0]
    if above[-1] == len(t) - 1:
        return float("inf")
    return float(t[above[-1] + 1])


def rms(e: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(e), axis=axis))


def run_metrics(run, model=None) -> dict:
    """Metrics of *run* (a :class:`flmgen.loops.Run`) as a JSON-ready dict.

    Keys: ``settling_time_s`` (2 % band of the reference hub angle),
    ``overshoot_pct``, ``peak_torque_Nm``, ``peak_delta_m`` and
    ``vibration_decay_s`` (per mode: time after which ``|delta_i|`` stays below
    2 % of its peak), ``peak_tip_deflection_m`` (if *model* given), and in the
    filter cases ``estimation_rms`` (per state) and ``measurement_rms`` (raw
    sensor error per measured state), plus the run's CARE counters, pointwise
    check results and ``wall_s``. For a model with gravity (``symmetry == "none"``) the
    vibration decay is measured about the static equilibrium of the reference
    (``delta_i - delta_i_eq``: the beam settles to its sag, not to zero), and
    ``equilibrium`` records that sag and the holding torque.
    """
    t, x = run.t, run.x
    theta_ref = float(run.x_ref[0])
    names = run.state_names
    n_modes = (len(names) - 2) // 2
    out: dict = {
        "loop": run.loop,
        "settling_time_s": settling_time(t, x[:, 0], theta_ref),
        "overshoot_pct": overshoot_pct(x[:, 0], float(x[0, 0]), theta_ref),
        "final_theta_rad": float(x[-1, 0]),
        "peak_torque_Nm": float(np.abs(run.u).max()),
        "peak_delta_m": {names[2 + 2 * i]: float(np.abs(x[:, 2 + 2 * i]).max()) for i in range(n_modes)},
        "vibration_decay_s": {names[2 + 2 * i]: decay_time(t, x[:, 2 + 2 * i]) for i in range(n_modes)},
    }
    if model is not None and getattr(model, "symmetry", "rotation") == "none":
        x_eq, u_eq = model.equilibrium(theta_ref)
        out["equilibrium"] = {"u_eq_Nm": float(u_eq),
                              **{names[2 + 2 * i]: float(x_eq[2 + 2 * i]) for i in range(n_modes)}}
        out["vibration_decay_s"] = {names[2 + 2 * i]: decay_time(t, x[:, 2 + 2 * i] - x_eq[2 + 2 * i])
                                    for i in range(n_modes)}
    if model is not None:
        out["peak_tip_deflection_m"] = float(np.abs(model.tip_deflection(x.T)).max())
    if run.xhat is not None:
        err = rms(run.xhat - x)
        out["estimation_rms"] = {n: float(e) for n, e in zip(names, err)}
        meas = rms(run.y - x[:, list(run.measured)])
        out["measurement_rms"] = {names[i]: float(e) for i, e in zip(run.measured, meas)}
    out.update(run.stats)
    out["wall_s"] = float(run.wall_s)
    return out
