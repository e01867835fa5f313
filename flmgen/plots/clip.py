"""The frames of an animation: their times, the interpolated states and the deflection exaggeration.

Frames are taken at the times

    t_k = t_start + k * speed / fps,  k = 0, 1, ..., n_frames - 1,

(``speed`` simulated seconds per second of playback), the state linearly
interpolated between the CSV rows. The arm's elastic deflection is drawn
multiplied by an exaggeration factor; by default the largest deflection in the
clip is drawn at about a tenth of the arm's reach (:data:`TARGET_FRACTION`), so
the first mode is visible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flmgen.errors import ParameterError
from flmgen.model.geometry import arm_geometry
from flmgen.plots.results import Results

#: Upper bound on the frames of one animation (a guard against fps/speed typos).
MAX_FRAMES = 5000
#: The default exaggeration draws the largest deflection at this fraction of the arm's reach.
TARGET_FRACTION = 0.1


def frame_times(t_start: float, t_end: float, fps: float, speed: float) -> np.ndarray:
    """Frame times ``t_k = t_start + k * speed / fps`` up to *t_end* inclusive, (n_frames,) s.

    Raises
    ------
    ParameterError
        Non-positive fps or speed, an empty window, or more than :data:`MAX_FRAMES` frames.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"--fps must be > 0, got {fps}")
    if not (math.isfinite(speed) and speed > 0):
        raise ParameterError(f"--speed must be > 0, got {speed}")
    if not t_end >= t_start:
        raise ParameterError(f"empty time window [{t_start}, {t_end}] s")
    dt = speed / fps
    n = int(math.floor((t_end - t_start) / dt + 1e-9)) + 1
    if n > MAX_FRAMES:
        raise ParameterError(
            f"{n} frames ({t_end - t_start:g} s at {fps:g} fps, speed {speed:g}) exceed {MAX_FRAMES}; "
            "lower --fps, raise --speed or shorten --duration"
        )
    return t_start + dt * np.arange(n)


@dataclass(frozen=True)
class Clip:
    """What an animation shows, frame by frame.

    Attributes
    ----------
    times : ndarray, (n_frames,)
        Frame times (s).
    states : ndarray, (n_frames, n_states)
        The state at each frame (linear interpolation of the CSV rows).
    torques : ndarray, (n_frames, NU)
        The joint torques at each frame (N m).
    exaggerate : float
        Factor on the drawn deflection.
    fps : float
        Playback frames per second.
    speed : float
        Simulated seconds per second of playback.
    """

    times: np.ndarray
    states: np.ndarray
    torques: np.ndarray
    exaggerate: float
    fps: float
    speed: float


def interpolate(results: Results, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """States ``(n, n_states)`` and torques ``(n, NU)`` at *times* (linear between rows)."""
    states = np.column_stack([np.interp(times, results.t, results.x[:, j]) for j in range(results.x.shape[1])])
    return states, np.column_stack([np.interp(times, results.t, results.u[:, j]) for j in range(results.u.shape[1])])


def _nice_floor(value: float) -> float:
    """The largest 1, 2 or 5 times a power of ten not above *value* (> 0)."""
    p = 10.0 ** math.floor(math.log10(value))
    for m in (5.0, 2.0, 1.0):
        if m * p <= value * (1 + 1e-12):
            return m * p
    return p


def frame_deflections(model, states: np.ndarray, n_points: int = 61) -> tuple[np.ndarray, float]:
    """True-scale deflection of the arm at each of *states* (m, (n,)) and the arm's reach (m).

    The deflection of a link is the largest distance of its polyline from the
    straight line along its root tangent (for one link with ``phi'(0) = 0``,
    ``max_s |v(s)|``); a frame's deflection is the largest over its links. The
    reach is the largest distance of a drawn point from the hub.
    """
    d = np.zeros(len(states))
    reach = 0.0
    for k, x in enumerate(states):
        g = arm_geometry(model, x, n_points, 1.0)
        for p in g.links:
            chord = p[1] - p[0]
            norm = np.hypot(*chord)
            if norm > 0:
                normal = np.array([-chord[1], chord[0]]) / norm
                d[k] = max(d[k], float(np.max(np.abs((p - p[0]) @ normal))))
            reach = max(reach, float(np.max(np.hypot(*(p - g.hub).T))))
    return d, reach


def default_exaggeration(model, states: np.ndarray, n_points: int = 61) -> float:
    """The default deflection factor for a clip of *states*.

    The largest round number (1, 2 or 5 times a power of ten, at least 1) that
    draws the median frame's deflection at no more than :data:`TARGET_FRACTION`
    of the reach and the largest at no more than three times that. The first
    mode dominates the deflection, so it is what becomes visible.
    """
    d, reach = frame_deflections(model, states, n_points)
    med, top = float(np.median(d)), float(np.max(d))
    if top <= 0 or reach <= 0:
        return 1.0
    want = 3 * TARGET_FRACTION * reach / top
    if med > 0:
        want = min(want, TARGET_FRACTION * reach / med)
    return max(1.0, _nice_floor(want))


def make_clip(results: Results, model, fps: float = 20.0, speed: float = 1.0, start: float | None = None,
              duration: float | None = None, exaggerate: float | None = None, n_points: int = 61) -> Clip:
    """Choose the frames of an animation of *results* (see the module docstring).

    Parameters
    ----------
    start : float, optional
        First frame time (s); default the first CSV row.
    duration : float, optional
        Simulated time shown (s); default up to the last row.
    exaggerate : float, optional
        Deflection factor (> 0); default :func:`default_exaggeration` of the
        CSV rows inside the clip's time window.
    """
    t0, t1 = float(results.t[0]), float(results.t[-1])
    start = t0 if start is None else float(start)
    if not (t0 <= start <= t1):
        raise ParameterError(f"--start {start:g} s is outside the run's [{t0:g}, {t1:g}] s")
    end = t1
    if duration is not None:
        if not (math.isfinite(duration) and duration > 0):
            raise ParameterError(f"--duration must be > 0, got {duration}")
        end = min(t1, start + float(duration))
    times = frame_times(start, end, fps, speed)
    states, torques = interpolate(results, times)
    if exaggerate is None:  # from every CSV row in the window, so it does not depend on fps or speed
        rows = (results.t >= times[0] - 1e-12) & (results.t <= times[-1] + 1e-12)
        exaggerate = default_exaggeration(model, np.vstack((results.x[rows], states)), n_points)
    elif not (math.isfinite(exaggerate) and exaggerate > 0):
        raise ParameterError(f"--exaggerate must be > 0, got {exaggerate}")
    return Clip(times=times, states=states, torques=torques, exaggerate=float(exaggerate), fps=float(fps),
                speed=float(speed))
