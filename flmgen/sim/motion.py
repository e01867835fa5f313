"""Joint motions for :func:`flmgen.sim.prescribed.prescribed`: built-in profiles and tabulated angles.

A motion is a callable ``motion(t) -> (angles, rates, accelerations)``, three arrays (NJ,) (rad, rad/s,
rad/s^2), one entry per joint. :func:`parse_motion` builds one from the command line's text:

``spinup:rate=OMEGA,ramp=T``
    The spin-up of Kane, Ryan and Banerjee (1987): ``theta = (Omega/T) [t^2/2 + (T/2 pi)^2 (cos(2 pi t/T) - 1)]``
    for ``t < T``, then ``Omega (t - T/2)``: the rate rises from 0 to Omega (rad/s) in T (s) with a
    continuous acceleration.
``step:angle=A,rise=T``
    A rest-to-rest move by A (rad) in T (s, default 1), cycloidal: ``theta = A (t/T - sin(2 pi t/T)/(2 pi))``
    for ``t < T``, then A; rate and acceleration continuous, zero at both ends.
``csv:PATH``
    A CSV file of the time (s, first column, from 0, increasing) and one column of angles (rad) per
    joint, with an optional header row; rates and accelerations by a cubic spline through the samples
    (not-a-knot ends), so the samples should be smooth and dense enough for two derivatives.

A profile parameter is one number or one number per joint joined by ``/`` (``step:angle=1.0/0.5,rise=2``);
one angle or rate is joint 1's (the other joints held at 0), one duration every joint's.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import ParameterError

#: The built-in profiles: name -> (required parameters, defaults of the optional ones).
PROFILES: dict[str, tuple[tuple[str, ...], dict[str, float]]] = {
    "spinup": (("rate", "ramp"), {}),
    "step": (("angle",), {"rise": 1.0}),
}

#: Parameters that are durations (s, finite and > 0); the others are finite numbers.
_DURATIONS = ("ramp", "rise")


@dataclass(frozen=True)
class Motion:
    """A joint motion: ``motion(t) -> (angles, rates, accelerations)``, each (NJ,) (rad, rad/s, rad/s^2).

    Attributes
    ----------
    text : str
        How it was given (``"spinup:rate=6,ramp=15"``).
    n_joints : int
        NJ.
    t_max : float
        The last time it is defined at (s; ``inf`` for a built-in profile).
    """

    text: str
    n_joints: int
    t_max: float
    evaluate: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.evaluate(float(t))


def spinup(t: float, rate: np.ndarray, ramp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The spin-up profile at *t* (s) for each joint's *rate* Omega (rad/s) and *ramp* T (s): (angle, rate, accel)."""
    w = 2.0 * math.pi / ramp
    if t < 0.0:
        z = np.zeros_like(rate)
        return z, z.copy(), z.copy()
    on = t < ramp
    angle = np.where(on, rate / ramp * (0.5 * t * t + (np.cos(w * t) - 1.0) / (w * w)), rate * (t - 0.5 * ramp))
    speed = np.where(on, rate / ramp * (t - np.sin(w * t) / w), rate)
    accel = np.where(on, rate / ramp * (1.0 - np.cos(w * t)), 0.0)
    return angle, speed, accel


def step(t: float, angle: np.ndarray, rise: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cycloidal step at *t* (s) to *angle* (rad) in *rise* (s) per joint: (angle, rate, accel)."""
    w = 2.0 * math.pi / rise
    tt = np.clip(t, 0.0, rise)
    on = (t > 0.0) & (t < rise)
    theta = angle * (tt / rise - np.sin(w * tt) / (2.0 * math.pi))
    speed = np.where(on, angle / rise * (1.0 - np.cos(w * tt)), 0.0)
    accel = np.where(on, angle / rise * w * np.sin(w * tt), 0.0)
    return theta, speed, accel


def parse_motion(text: str, n_joints: int, source: str = "--motion") -> Motion:
    """The :class:`Motion` that *text* names (see the module docstring), for an arm of *n_joints* joints.

    Raises
    ------
    ParameterError
        Naming *source* and the problem: an unknown profile, a missing, unknown, repeated or non-finite
        parameter, a duration not > 0, the wrong number of per-joint values, an unreadable CSV.
    """
    raw = str(text).strip()
    name, sep, rest = raw.partition(":")
    name = name.strip()
    if name == "csv":
        if not rest.strip():
            raise ParameterError(f"{source} {raw!r}: csv needs a file, csv:PATH")
        return tabulated(Path(rest.strip()), n_joints, raw, source)
    if name not in PROFILES:
        raise ParameterError(f"{source} {raw!r}: unknown profile {name!r}; available: "
                             f"{', '.join((*PROFILES, 'csv:PATH'))}")
    required, defaults = PROFILES[name]
    values = dict(defaults)
    given: set[str] = set()
    for item in (p.strip() for p in rest.split(",")) if sep and rest.strip() else ():
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq:
            raise ParameterError(f"{source} {raw!r}: {item!r} is not NAME=VALUE")
        if key not in (*required, *defaults):
            raise ParameterError(f"{source} {raw!r}: {name} has no parameter {key!r}; its parameters: "
                                 f"{', '.join((*required, *defaults))}")
        if key in given:
            raise ParameterError(f"{source} {raw!r}: parameter {key!r} given twice")
        given.add(key)
        values[key] = _per_joint(value, key, n_joints, raw, source)
    missing = [k for k in required if k not in given]
    if missing:
        raise ParameterError(f"{source} {raw!r}: {name} needs {', '.join(missing)} "
                             f"(e.g. {_example(name)})")
    arrays = {}
    for key, value in values.items():
        arr = _per_joint(str(value), key, n_joints, raw, source) if np.isscalar(value) else value
        if key in _DURATIONS and not np.all(arr > 0.0):
            raise ParameterError(f"{source} {raw!r}: {key} must be > 0 s")
        arrays[key] = arr
    if name == "spinup":
        rate, ramp = arrays["rate"], arrays["ramp"]
        return Motion(raw, n_joints, math.inf, lambda t: spinup(t, rate, ramp))
    angle, rise = arrays["angle"], arrays["rise"]
    return Motion(raw, n_joints, math.inf, lambda t: step(t, angle, rise))


def _example(name: str) -> str:
    return {"spinup": "spinup:rate=6,ramp=15", "step": "step:angle=1.57,rise=1"}[name]


def _per_joint(value: str, key: str, n_joints: int, raw: str, source: str) -> np.ndarray:
    """One number (joint 1's, the others 0; a duration every joint's) or NJ numbers joined by ``/``, as (NJ,)."""
    parts = [p.strip() for p in str(value).split("/")]
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"{source} {raw!r}: {key} = {value!r} is not a number "
                             "(or one number per joint joined by '/')") from None
    if not all(math.isfinite(v) for v in numbers):
        raise ParameterError(f"{source} {raw!r}: {key} = {value!r} must be finite")
    if len(numbers) == 1:
        fill = numbers[0] if key in _DURATIONS else 0.0
        out = np.full(n_joints, fill)
        out[0] = numbers[0]
        return out
    if len(numbers) != n_joints:
        raise ParameterError(f"{source} {raw!r}: {key} has {len(numbers)} values, the arm has {n_joints} joint(s)")
    return np.array(numbers)


def tabulated(path: Path, n_joints: int, raw: str | None = None, source: str = "--motion") -> Motion:
    """The motion of a CSV of ``t, angle_1, ..., angle_NJ`` (see the module docstring), splined.

    Raises
    ------
    ParameterError
        The file is missing or unreadable, a value is not a finite number, a row has the wrong number of
        columns, the times do not start at 0 or do not increase, or there are fewer than 4 rows.
    """
    from scipy.interpolate import CubicSpline

    raw = raw if raw is not None else f"csv:{path}"
    where = f"{source} {raw!r}: {path}"
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except OSError as exc:
        raise ParameterError(f"{where}: cannot read ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ParameterError(f"{where}: not a CSV text file ({exc})") from None
    if rows and not _numeric(rows[0][0]):
        rows = rows[1:]  # a header row
    data = []
    for k, row in enumerate(rows):
        if len(row) != 1 + n_joints:
            raise ParameterError(f"{where}: row {k + 1} of the data has {len(row)} columns, expected "
                                 f"{1 + n_joints} (t and one angle per joint)")
        try:
            values = [float(c) for c in row]
        except ValueError:
            raise ParameterError(f"{where}: row {k + 1} of the data holds a value that is not a number: "
                                 f"{row}") from None
        if not all(math.isfinite(v) for v in values):
            raise ParameterError(f"{where}: row {k + 1} of the data holds a non-finite value")
        data.append(values)
    if len(data) < 4:
        raise ParameterError(f"{where}: {len(data)} data rows; a spline with two derivatives needs at least 4")
    table = np.array(data)
    t = table[:, 0]
    if t[0] != 0.0:
        raise ParameterError(f"{where}: the times must start at 0 s (the first is {t[0]:g})")
    if not np.all(np.diff(t) > 0.0):
        k = int(np.flatnonzero(np.diff(t) <= 0.0)[0])
        raise ParameterError(f"{where}: the times must increase (row {k + 2} of the data: {t[k + 1]:g} after "
                             f"{t[k]:g})")
    spline = CubicSpline(t, table[:, 1:], axis=0)
    d1, d2 = spline.derivative(1), spline.derivative(2)
    return Motion(raw, n_joints, float(t[-1]), lambda tt: (spline(tt), d1(tt), d2(tt)))


def _numeric(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True
