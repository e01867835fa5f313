"""Animations of a recorded run: the deforming arm, its tip trace, the reference and the hub torque.

Input is a folder written by ``flmgen simulate`` (``<case>.csv`` with header
``t,<torques>,<state names>[,<state>_hat...]``, the torque columns ``u`` for one input and
``u1,...,uNU`` for several (:attr:`flmgen.model.layout.Layout.torque_columns`), and ``metrics.json``). Frames
are taken at the times

    t_k = t_start + k * speed / fps,  k = 0, 1, ..., n_frames - 1,

(``speed`` simulated seconds per second of playback), the state linearly
interpolated between the CSV rows. Each frame draws the arm through
:func:`flmgen.model.geometry.arm_geometry`, with the elastic deflection multiplied by
an exaggeration factor (printed on the frame; by default the largest deflection
in the clip is drawn at about a tenth of the arm's reach, so the first mode is
visible). GIF is written with Pillow; MP4 needs an ``ffmpeg`` binary on the PATH.

The model of a run
    ``metrics.json``'s ``model`` entry records the model's folder (``path``,
    absolute; None for the built-in ``paper`` preset) and its description hash
    (``description_hash``, the ``content_hash`` of the folder's ``model.json``),
    besides its name and ``source_hash`` (the module's ``SOURCE_HASH``).
    :func:`results_model` loads the model from that folder and refuses it when
    either hash differs (the model was re-derived or replaced since the run);
    results that record no folder (written by an older flmgen) are drawn with
    the model found by name, which is said in a notice. ``--model`` overrides.

Incomplete runs
    A case marked ``"incomplete": true`` in ``metrics.json`` (a run stopped
    early, with a ``stopped`` entry giving the time and reason) holds only the
    rows up to the stop; it is drawn as far as it goes, with a notice.

Output files
    Every image and video flmgen writes (this module, :mod:`flmgen.plots.mode_plot`)
    carries the comment :func:`owner_comment` inside the file (GIF comment
    extension, PNG ``tEXt`` ``Comment``, MP4 ``(c)cmt`` item (0xA9 'cmt') as
    ``ffmpeg -metadata comment=...`` writes it). An existing ``--out`` is
    replaced only if it carries that comment (:func:`is_flmgen_file`, read
    from the file's content, whatever its name) or with ``force``; anything
    else is refused before any frame is drawn. Writes go through
    :func:`atomic_file`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np

import flmgen
from flmgen.atomic import _PARENT_LOCKS, _fault, _flock
from flmgen.errors import ModelError, ParameterError
from flmgen.model.geometry import arm_geometry, require_drawable, rigid_chain

CASES = ("sdre", "kf-hub", "kf-full")
FORMATS = (".gif", ".mp4")
#: Upper bound on the frames of one animation (a guard against fps/speed typos).
MAX_FRAMES = 5000
#: The default exaggeration draws the largest deflection at this fraction of the arm's reach.
TARGET_FRACTION = 0.1
#: Every image or video flmgen writes carries a comment starting with this (:func:`owner_comment`).
OWNER_PREFIX = "written by flmgen "


@dataclass(frozen=True)
class Results:
    """One case of a ``flmgen simulate`` folder.

    Attributes
    ----------
    folder : Path
    case : str
    t : ndarray, (K,)
        Time (s), increasing.
    u : ndarray, (K, NU)
        The joint torques (N m), one column per input.
    x : ndarray, (K, n_states)
        True state, columns in ``state_names`` order.
    state_names : tuple of str
    metrics : dict
        The parsed ``metrics.json``.
    """

    folder: Path
    case: str
    t: np.ndarray
    u: np.ndarray
    x: np.ndarray
    state_names: tuple
    metrics: dict

    input_names: tuple = ("u",)

    @property
    def joint_references(self) -> tuple[float, ...] | None:
        """The reference angle of every joint (rad), from ``metrics.json``; a scalar reference is ``(ref,)``."""
        ref = self.metrics.get("scenario", {}).get("reference")
        if ref is None:
            return None
        try:
            return tuple(float(r) for r in (ref if isinstance(ref, (list, tuple)) else (ref,)))
        except (TypeError, ValueError):
            return None

    @property
    def incomplete(self) -> bool:
        """Whether ``metrics.json`` marks this case incomplete (the run stopped early)."""
        return bool(_case_entry(self.metrics, self.case).get("incomplete"))

    @property
    def stop(self) -> str:
        """How the run stopped, from the case's ``stopped`` entry: ``"it stopped at t = 0.42 s (reason)"``."""
        return _stop_text(_case_entry(self.metrics, self.case))


def _case_entry(metrics: dict, case: str) -> dict:
    cases = metrics.get("cases")
    entry = cases.get(case) if isinstance(cases, dict) else None
    return entry if isinstance(entry, dict) else {}


def _number(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def _stop_text(entry: dict) -> str:
    """``"it stopped at t = T s (REASON)"`` from a case's ``stopped`` entry (a dict, a time or a reason)."""
    stopped = entry.get("stopped")
    t, reason = None, None
    if isinstance(stopped, dict):
        t = next((_number(stopped[k]) for k in ("t", "t_s", "time", "time_s") if _number(stopped.get(k)) is not None),
                 None)
        reason = next((stopped[k] for k in ("reason", "message", "error") if isinstance(stopped.get(k), str)), None)
    elif _number(stopped) is not None:
        t = _number(stopped)
    elif isinstance(stopped, str):
        reason = stopped
    return ("it stopped" + (f" at t = {t:g} s" if t is not None else "")
            + (f" ({reason.strip()})" if reason and reason.strip() else ""))


def load_results(folder: str | os.PathLike, case: str = "sdre") -> Results:
    """Read ``<case>.csv`` (:func:`read_case_csv`) and ``metrics.json`` from a ``flmgen simulate`` folder.

    Raises
    ------
    ParameterError
        Missing folder, files or columns, unknown case, unreadable or damaged
        CSV (naming the file and line), fewer than two rows.
    """
    folder = Path(folder)
    if case not in CASES:
        raise ParameterError(f"unknown case {case!r}; use one of {', '.join(CASES)}")
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise ParameterError(f"results folder {folder} {what} (write one with `flmgen simulate --out`)")
    mpath = folder / "metrics.json"
    if not mpath.is_file():
        raise ParameterError(f"{folder} has no metrics.json: not a `flmgen simulate` results folder")
    try:
        metrics = json.loads(mpath.read_text())
    except (OSError, ValueError) as exc:
        raise ParameterError(f"cannot read {mpath}: {exc}") from exc
    if not isinstance(metrics, dict) or not isinstance(metrics.get("model"), dict):
        raise ParameterError(f"{mpath} has no 'model' entry: not a `flmgen simulate` results folder")
    cpath = folder / f"{case}.csv"
    if not cpath.is_file():
        have = sorted(c for c in CASES if (folder / f"{c}.csv").is_file())
        raise ParameterError(
            f"{folder} has no {case}.csv (the run did not include case {case!r}); "
            + (f"available: {', '.join(have)}" if have else "it holds no case CSV at all")
        )
    header, data, lines = read_case_csv(cpath)
    if data.shape[0] < 2:
        entry = _case_entry(metrics, case)
        why = f" (the run is incomplete: {_stop_text(entry)})" if entry.get("incomplete") else ""
        raise ParameterError(f"{cpath} has {data.shape[0]} data row: at least 2 are needed to animate{why}")
    t = data[:, 0]
    steps = np.flatnonzero(~(np.diff(t) > 0))
    if steps.size:
        k = int(steps[0])
        raise ParameterError(f"{cpath}, line {lines[k + 1]}: time {t[k + 1]:g} s does not come after "
                             f"{t[k]:g} s on line {lines[k]} (the time column must increase)")
    n_u = _input_columns(header)
    names = tuple(h for h in header[1 + n_u:] if not h.endswith("_hat"))
    cols = [header.index(n) for n in names]
    u = data[:, 1:1 + n_u]
    return Results(folder=folder, case=case, t=t, u=u, x=data[:, cols], state_names=names, metrics=metrics,
                   input_names=tuple(header[1:1 + n_u]))


def _input_columns(header: list) -> int:
    """How many input columns follow ``t``: 1 for ``u``, NU for ``u1..uNU``, 0 for neither (the columns of
    :attr:`flmgen.model.layout.Layout.torque_columns`)."""
    if header[1:2] == ["u"]:
        return 1
    n = 0
    while 1 + n < len(header) and header[1 + n] == f"u{n + 1}":
        n += 1
    return n


def _check_header(path: Path, header: list[str]) -> None:
    """The header of a case CSV: ``t``, the input columns, at least one state, ``<state>_hat`` estimates."""
    if header[0] != "t":
        raise ParameterError(f"{path}: column 1 of the header must be 't' (time, s), got {header[0]!r}; "
                             "not a `flmgen simulate` case CSV")
    for j, h in enumerate(header):
        if not h:
            raise ParameterError(f"{path}: the header has an empty column name (column {j + 1})")
        if header.index(h) != j:
            raise ParameterError(f"{path}: the header names column {h!r} twice (columns {header.index(h) + 1} "
                                 f"and {j + 1})")
    n_u = _input_columns(header)
    if n_u == 0:
        got = f"got {header[1]!r}" if len(header) > 1 else "it has no second column"
        raise ParameterError(f"{path}: the header has no input column after 't' (expected 'u', or 'u1,...,uNU' "
                             f"for several inputs), {got}")
    rest = header[1 + n_u:]
    states = [h for h in rest if not h.endswith("_hat")]
    if not states:
        raise ParameterError(f"{path}: the header has no state columns after the input column(s) "
                             f"{','.join(header[1:1 + n_u])}")
    for h in rest:
        if h.endswith("_hat") and h[:-4] not in states:
            raise ParameterError(f"{path}: header column {h!r} is the estimate of a state the header does not "
                                 f"name ({h[:-4]!r})")


def read_case_csv(path: str | os.PathLike) -> tuple[list[str], np.ndarray, list[int]]:
    """Read a case CSV of ``flmgen simulate``: its header, its rows, and the line number of each row.

    Blank lines are skipped. A damaged file is refused naming the file, the
    line and what is wrong: empty, not text, a bad header (:func:`_check_header`),
    no data rows, a last row without its newline (truncated: ``flmgen
    simulate`` ends every row with one, so the file was cut off, perhaps inside
    a number), a row with another column count than the header, a value that
    is not a number, or a non-finite value.

    Returns
    -------
    header : list of str
    data : ndarray, (K, len(header))
    lines : list of int, (K,)
        The 1-based line number of each row in the file.

    Raises
    ------
    ParameterError
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"cannot read {path}: {exc.strerror or exc}") from exc
    if not raw.strip():
        raise ParameterError(f"{path} is empty: no header and no rows (was the run interrupted before it wrote "
                             "them?); run `flmgen simulate` again")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ParameterError(f"{path} is not a text CSV: line {line} holds bytes that are not text") from exc
    if "\0" in text:
        line = text[:text.index("\0")].count("\n") + 1
        raise ParameterError(f"{path} is not a text CSV: line {line} holds a NUL byte")
    complete = text.endswith("\n")
    rows = text.split("\n")
    if complete:
        rows.pop()
    rows = [r[:-1] if r.endswith("\r") else r for r in rows]
    header = [h.strip() for h in rows[0].split(",")]
    _check_header(path, header)
    numbered = [(i, r) for i, r in enumerate(rows[1:], start=2) if r.strip()]
    if not numbered:
        raise ParameterError(f"{path} has a header but no data rows (the run wrote none)")
    n = len(header)
    if not complete:  # flmgen ends every row with a newline: the last one was cut off, maybe inside a number
        i, row = numbered[-1]
        raise ParameterError(f"{path}, line {i}: truncated row ({len(row.split(','))} of {n} columns, no newline "
                             f"at its end); {_CUT}")
    try:
        data = np.loadtxt([r for _, r in numbered], delimiter=",", ndmin=2, dtype=float, comments=None)
    except ValueError:
        data = None
    if data is None or data.shape[1] != n:
        _diagnose(path, header, numbered)
    bad = np.flatnonzero(~np.all(np.isfinite(data), axis=1))
    if bad.size:
        k = int(bad[0])
        j = int(np.flatnonzero(~np.isfinite(data[k]))[0])
        raise ParameterError(f"{path}, line {numbered[k][0]}: non-finite value {data[k, j]:g} in column "
                             f"{header[j]} (a diverged run?)")
    return header, data, [i for i, _ in numbered]


_CUT = ("the file ends in the middle of it: it was cut off, e.g. by an interrupted copy, a full disk or a killed "
        "run; run `flmgen simulate` again")


def _diagnose(path: Path, header: list[str], numbered: list[tuple[int, str]]) -> None:
    """Raise the error of the first row NumPy could not read (see :func:`read_case_csv`)."""
    n = len(header)
    for i, row in numbered:
        fields = row.split(",")
        if len(fields) != n:
            raise ParameterError(f"{path}, line {i}: {len(fields)} columns where the header names {n} "
                                 f"({','.join(header)})")
        for j, value in enumerate(fields):
            try:
                float(value)
            except ValueError:
                raise ParameterError(f"{path}, line {i}, column {j + 1} ({header[j]}): {value.strip()!r} is not "
                                     "a number") from None
    raise ParameterError(f"{path}: the rows cannot be read as numbers")


# --- the model of a run ----------------------------------------------------------------------------------

def description_hash(folder: str | os.PathLike | None) -> str | None:
    """The ``content_hash`` of ``folder/model.json`` (the model description's hash), or None without one."""
    if folder is None:
        return None
    try:
        desc = json.loads((Path(folder) / "model.json").read_text())
    except (OSError, ValueError):
        return None
    h = desc.get("content_hash") if isinstance(desc, dict) else None
    return h if isinstance(h, str) and h else None


def model_identity(model) -> dict:
    """What ``metrics.json`` records to identify *model*: its folder and its description hash.

    Returns
    -------
    dict
        ``{"path": str or None, "description_hash": str or None}``: the model's
        folder made absolute (not resolving symlinks, whose names are the model's
        name; None for a model without folder, the built-in ``paper`` preset) and
        :func:`description_hash` of it.
    """
    folder = getattr(model, "folder", None)
    if folder is None:
        return {"path": None, "description_hash": None}
    folder = os.path.abspath(os.fspath(folder))
    return {"path": folder, "description_hash": description_hash(folder)}


def _model_error(results: Results, exc: ModelError, where: str) -> ModelError:
    return ModelError(f"the run's model {where} (recorded in {results.folder / 'metrics.json'}) cannot be "
                      f"loaded: {exc}; pass --model NAME_OR_FOLDER to draw the run with another model")


def _not_the_run_model(results: Results, where: str, what: str, now: str | None, then: str) -> ModelError:
    return ModelError(
        f"the model at {where} is not the one that produced {results.folder}: its {what} is {now}, the run's "
        f"(metrics.json) is {then}; it was re-derived or replaced since the run. "
        "Pass --model NAME_OR_FOLDER to draw the run with another model")


def _check_fit(results: Results, model) -> None:
    """The model's states and inputs are the CSV's (ModelError naming the missing and extra columns)."""
    csv_states, states = tuple(results.state_names), tuple(model.state_names)
    if csv_states != states:
        missing = [n for n in states if n not in csv_states]
        extra = [n for n in csv_states if n not in states]
        why = []
        if missing:
            why.append(f"{results.case}.csv lacks the column(s) {', '.join(missing)}")
        if extra:
            why.append(f"{results.case}.csv has state column(s) {', '.join(extra)} the model does not have")
        if not why:
            why.append(f"{results.case}.csv has them in another order")
        raise ModelError(f"model {model.name!r} has states {', '.join(states)} but {'; '.join(why)} "
                         f"({', '.join(csv_states)}); pass the run's model with --model")
    if len(results.input_names) != model.n_inputs:
        raise ModelError(
            f"model {model.name!r} has {model.n_inputs} input(s) but {results.case}.csv has "
            f"{len(results.input_names)} ({', '.join(results.input_names)}); pass the run's model with --model"
        )


def results_model(results: Results, model_name: str | None = None):
    """The model to draw *results* with, and notes for the user (see the module docstring).

    Parameters
    ----------
    results : Results
    model_name : str, optional
        Draw with this model (a name, folder or ``paper``) instead of the run's.

    Returns
    -------
    model : flmgen.model.loader.Model
        Loaded with the NumPy backend (drawing needs only its mode shapes).
    notes : list of str
        That the model was found by name (results recording no folder), or that
        the ``--model`` model is not the run's.

    Raises
    ------
    ModelError
        The model cannot be found, loaded or drawn; the model at the recorded
        folder is not the run's (a description or source hash differs); its
        states or inputs do not match the CSV's.
    """
    from flmgen.model.loader import load_model
    from flmgen.model.presets import preset_names

    info = results.metrics["model"]
    for key in ("name", "path", "description_hash", "source_hash"):
        if info.get(key) is not None and not (isinstance(info[key], str) and info[key]):
            raise ParameterError(f"{results.folder / 'metrics.json'}: model.{key} must be a non-empty string or "
                                 f"null, got {info[key]!r}")
    run_name = info.get("name")
    run_path = info.get("path")
    run_desc = info.get("description_hash")
    run_src = info.get("source_hash")
    notes = []
    if model_name is not None:
        model = load_model(model_name)
        require_drawable(model)
        _check_fit(results, model)
        ident = model_identity(model)
        differs = ((run_desc and ident["description_hash"] != run_desc)
                   or (run_src and model.source_hash != run_src)
                   or ("path" in info and ident["path"] != run_path))
        if differs:
            run = f"{run_name!r}" + (f" at {run_path}" if run_path else "")
            run += f", description hash {run_desc[:12]}" if run_desc else ""
            run += f", source hash {run_src[:12]}" if run_src else ""
            notes.append(f"drawing the recorded states with model {model.name!r} ({ident['path'] or 'built in'}) "
                         f"as --model asks; the run used {run}")
        return model, notes
    if "path" in info:  # the run recorded its model's folder
        if run_path is None:  # a model without folder: a built-in preset
            if run_name not in preset_names():
                raise ModelError(f"{results.folder / 'metrics.json'} records no folder for model {run_name!r}; "
                                 "pass --model NAME_OR_FOLDER")
            where = f"{run_name!r} (built in)"
            try:
                model = load_model(run_name)
            except ModelError as exc:
                raise _model_error(results, exc, where) from exc
        else:
            where = str(run_path)
            if not Path(run_path).is_dir():
                raise ModelError(f"the run's model folder {run_path} (recorded in "
                                 f"{results.folder / 'metrics.json'}) does not exist any more; pass --model "
                                 "NAME_OR_FOLDER to draw the run with another model")
            try:
                model = load_model(Path(run_path))
            except ModelError as exc:
                raise _model_error(results, exc, where) from exc
            if run_desc and description_hash(run_path) != run_desc:
                raise _not_the_run_model(results, where, "description hash (model.json content_hash)",
                                         description_hash(run_path), run_desc)
    else:  # written before the folder was recorded: the model of that name now
        if not run_name:
            raise ModelError(f"{results.folder}/metrics.json names no model; pass --model")
        try:
            model = load_model(run_name)
        except ModelError as exc:
            raise ModelError(f"the run's model {run_name!r} (from metrics.json): {exc}; or pass --model") from exc
        where = str(os.path.abspath(model.folder)) if model.folder is not None else f"{run_name!r} (built in)"
        notes.append(f"{results.folder / 'metrics.json'} records no model folder (written by an older flmgen): "
                     f"drawing with the model found by name, {run_name!r} at {where}; if it was re-derived "
                     "since the run, pass the run's model with --model")
    if run_src and model.source_hash != run_src:
        raise _not_the_run_model(results, where, "source hash (SOURCE_HASH)", model.source_hash, run_src)
    require_drawable(model)
    _check_fit(results, model)
    return model, notes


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


def _fmt_factor(k: float) -> str:
    return f"{k:g}" if k < 1e5 else f"{k:.2e}"


class Scene:
    """The figure of an animation with its artists, redrawn in place frame by frame.

    The static part (axes, grid, the rigid arm at the reference, torque curves, labels) is
    rendered once; each frame restores it and draws only the moving artists
    (beam, undeformed line, tip trace, hub, joints, payload, time stamp,
    torque marker), which is what keeps a GIF of a few seconds at a few seconds.

    Parameters
    ----------
    model : flmgen.model.loader.Model
    clip : Clip
    results : Results
        For the torque inset (the whole run) and the labels.
    n_points : int
        Stations per link.
    dpi : int
        Pixels per inch of the figure (7.2 x 4.5 in).
    """

    WIDTH_IN, HEIGHT_IN = 7.2, 4.5

    def __init__(self, model, clip: Clip, results: Results, n_points: int = 61, dpi: int = 100):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        if int(dpi) != dpi or not 20 <= dpi <= 400:
            raise ParameterError(f"--dpi must be an integer in [20, 400], got {dpi}")
        self.model, self.clip, self.n_points = model, clip, n_points
        self.geoms = [arm_geometry(model, x, n_points, clip.exaggerate) for x in clip.states]
        n_links = len(self.geoms[0].links)
        # the tip's trace at the CSV's own resolution: every row inside the clip
        t0, t1 = float(clip.times[0]), float(clip.times[-1])
        rows = (results.t >= t0) & (results.t <= t1)
        self.trace_t = results.t[rows]
        self.trace_xy = np.array([arm_geometry(model, x, 2, clip.exaggerate).tip for x in results.x[rows]]
                                 ).reshape(-1, 2)

        fig = Figure(figsize=(self.WIDTH_IN, self.HEIGHT_IN), dpi=int(dpi))
        self.fig = fig
        self.canvas = FigureCanvasAgg(fig)
        box = (0.09, 0.08, 0.53, 0.85)
        ax = fig.add_axes(box)
        self.ax = ax
        reach = max(float(np.max(np.hypot(*(p - g.hub).T))) for g in self.geoms for p in g.links)
        pts = np.vstack([p for g in self.geoms for p in g.links] + [g.hub[None] for g in self.geoms])
        refs = results.joint_references
        target = None
        if refs is not None and len(refs) != model.n_links:
            refs = None  # a run of another model (--model override): no target to draw
        if refs is not None:  # the rigid arm at the reference joint angles and its tip
            target = rigid_chain(model, refs)
            pts = np.vstack([pts, target])
        margin = 0.1 * reach
        lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
        # equal scales on both axes: widen the narrower range to the axes' aspect
        aspect = (box[3] * self.HEIGHT_IN) / (box[2] * self.WIDTH_IN)
        span = hi - lo
        if span[1] / span[0] < aspect:
            grow = aspect * span[0] - span[1]
            lo[1], hi[1] = lo[1] - grow / 2, hi[1] + grow / 2
        else:
            grow = span[1] / aspect - span[0]
            lo[0], hi[0] = lo[0] - grow / 2, hi[0] + grow / 2
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.25)
        ax.tick_params(labelsize=8)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_ylabel("y (m)", fontsize=8)
        if target is not None:
            ax.plot(target[:, 0], target[:, 1], ls="--", color="0.45", lw=1.0, marker="o", ms=2.5,
                    label="reference " + ", ".join(f"{r:g}" for r in refs) + " rad")
            ax.plot(target[-1, 0], target[-1, 1], ls="none", marker="x", ms=6, mew=1.5, color="C3",
                    label="target tip")
        (self.rigid,) = ax.plot([], [], ls=":", color="0.55", lw=1.0, label="undeformed")
        (self.trace,) = ax.plot([], [], color="C1", lw=1.0, alpha=0.8, label="tip trace")
        self.links = [ax.plot([], [], color="C0", lw=2.5, solid_capstyle="round",
                              label="arm" if i == 0 else None)[0] for i in range(n_links)]
        hub_r = 0.04 * reach
        self.hub = Circle((0.0, 0.0), hub_r, facecolor="0.3", edgecolor="k", zorder=5)
        ax.add_patch(self.hub)
        self.joints = ax.scatter(np.zeros(0), np.zeros(0), s=30, color="k", zorder=6)
        self.payload = ax.scatter(np.zeros(0), np.zeros(0), s=60, marker="s", color="C3", zorder=6,
                                  label="payload" if self.geoms[0].payload is not None else None)
        self.tip = ax.scatter(np.zeros(0), np.zeros(0), s=12, color="C1", zorder=6)
        fig.legend(handles=[h for h in ax.get_lines() + [self.payload] if not h.get_label().startswith("_")],
                   loc="upper left", bbox_to_anchor=(0.63, 0.585), fontsize=7, frameon=False)

        fig.text(0.64, 0.92, f"{model.name} ({model.mode_family or 'model'}), case {results.case}", fontsize=9)
        fig.text(0.64, 0.86, f"deflection drawn x {_fmt_factor(clip.exaggerate)}", fontsize=10, color="C3",
                 weight="bold")
        fig.text(0.64, 0.81, f"playback: speed x {clip.speed:g}, {clip.fps:g} fps", fontsize=8, color="0.3")
        self.stamp = fig.text(0.64, 0.71, "", fontsize=12, family="monospace")
        self.angle = fig.text(0.64, 0.65, "", fontsize=8, family="monospace")
        self.tipdef = fig.text(0.64, 0.60, "", fontsize=8, family="monospace")

        axu = fig.add_axes((0.72, 0.1, 0.25, 0.22))
        self.axu = axu
        window = (results.t >= t0 - 1e-12) & (results.t <= t1 + 1e-12)
        names = model.input_names
        for j in range(results.u.shape[1]):
            axu.plot(results.t[window], results.u[window, j], color=f"C{2 + j}", lw=0.8,
                     label=names[j] if j < len(names) else f"u{j + 1}")
        if t1 > t0:
            axu.set_xlim(t0, t1)
        axu.legend(fontsize=6, loc="best", frameon=False, handlelength=1.2)
        axu.set_title("joint torques (N m)", fontsize=8)
        axu.tick_params(labelsize=7)
        axu.set_xlabel("t (s)", fontsize=7)
        axu.grid(True, alpha=0.3)
        self.now = axu.axvline(clip.times[0], color="k", lw=0.8)
        (self.udot,) = axu.plot([], [], "o", color="k", ms=3)

        self.moving = [self.rigid, self.trace, *self.links, self.hub, self.joints, self.payload, self.tip,
                       self.stamp, self.angle, self.tipdef, self.now, self.udot]
        for a in self.moving:
            a.set_animated(True)
        self._background = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of a frame in pixels."""
        w, h = self.canvas.get_width_height()
        return int(w), int(h)

    def draw(self, k: int) -> None:
        """Set every moving artist to frame *k* (does not render)."""
        g = self.geoms[k]
        x = self.clip.states[k]
        for line, p in zip(self.links, g.links):
            line.set_data(p[:, 0], p[:, 1])
        seg = [[np.nan, np.nan]]  # each link's undeformed line: from its root along alpha_i, length L_i
        for p, a, length in zip(g.links, () if g.angles is None else g.angles, self.model.layout.link_lengths):
            seg += [p[0], p[0] + length * np.array([np.cos(a), np.sin(a)]), [np.nan, np.nan]]
        seg = np.array(seg)
        self.rigid.set_data(seg[:, 0], seg[:, 1])
        n = int(np.searchsorted(self.trace_t, self.clip.times[k], side="left"))
        trace = np.vstack((self.trace_xy[:n], g.tip[None]))
        self.trace.set_data(trace[:, 0], trace[:, 1])
        self.tip.set_offsets(g.tip[None])
        self.hub.set_center(tuple(g.hub))
        self.joints.set_offsets(g.joints if len(g.joints) else np.zeros((0, 2)))
        self.payload.set_offsets(g.payload[None] if g.payload is not None else np.zeros((0, 2)))
        t = self.clip.times[k]
        self.stamp.set_text(f"t = {t:6.3f} s")
        lay = self.model.layout
        self.angle.set_text(", ".join(f"{nm} = {float(x[i]):+.4f}" for nm, i in zip(lay.joint_names, lay.joint_states))
                            + " rad")
        v = np.asarray(self.model.tip_deflection(x), dtype=float)
        self.tipdef.set_text("v(L)  = " + ", ".join(f"{1e3 * d:+.3f}" for d in v) + " mm (true)")
        self.now.set_xdata([t, t])
        torques = np.atleast_1d(self.clip.torques[k])
        self.udot.set_data(np.full(len(torques), t), torques)

    def frame(self, k: int) -> np.ndarray:
        """Frame *k* rendered, (height, width, 4) uint8 RGBA."""
        if self._background is None:
            self.canvas.draw()  # the static part; animated artists are skipped
            self._background = self.canvas.copy_from_bbox(self.fig.bbox)
        self.canvas.restore_region(self._background)
        self.draw(k)
        for a in self.moving:
            self.fig.draw_artist(a)
        return np.asarray(self.canvas.buffer_rgba()).copy()

    def close(self) -> None:
        self.fig.clear()


def ffmpeg_available() -> bool:
    """Whether an ``ffmpeg`` binary is on the PATH (what MP4 output needs)."""
    return shutil.which("ffmpeg") is not None


# --- output files: ownership, atomic writes --------------------------------------------------------------

def owner_comment(command: str) -> str:
    """The comment a file written by *command* (``"flmgen animate"``, ``"flmgen modes"``) carries.

    Deterministic for one flmgen version (no time, no pid), so re-rendering the
    same frames gives the same bytes.
    """
    return f"{OWNER_PREFIX}{command.removeprefix('flmgen ')} (flmgen {flmgen.__version__})"


#: Longest comment read from a file (bytes); a longer one is not flmgen's.
_MAX_COMMENT = 4096
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _gif_comment(fh: BinaryIO) -> str | None:
    """The first comment extension before a GIF's first image, or None."""
    head = fh.read(13)
    if len(head) < 13:
        return None
    if head[10] & 0x80:  # global colour table
        fh.seek(3 * (2 << (head[10] & 7)), os.SEEK_CUR)
    for _ in range(64):  # extension blocks before the first image (application, comment, graphic control)
        if fh.read(1) != b"!":
            return None  # an image descriptor, the trailer or garbage: no comment first
        label = fh.read(1)
        body = b""
        while True:
            size = fh.read(1)
            if not size:
                return None
            if size == b"\0":
                break
            chunk = fh.read(size[0])
            if len(chunk) < size[0]:
                return None
            if len(body) < _MAX_COMMENT:
                body += chunk
        if label == b"\xfe":
            return body.decode("utf-8", "replace")
    return None


def _png_comment(fh: BinaryIO) -> str | None:
    """The ``tEXt`` chunk with keyword ``Comment`` before a PNG's image data, or None."""
    fh.read(len(_PNG_SIGNATURE))
    for _ in range(256):
        head = fh.read(8)
        if len(head) < 8:
            return None
        n, kind = struct.unpack(">I4s", head)
        if kind in (b"IDAT", b"IEND"):
            return None
        if kind == b"tEXt" and n <= _MAX_COMMENT:
            body = fh.read(n)
            if len(body) < n:
                return None
            key, _, text = body.partition(b"\0")
            if key == b"Comment":
                return text.decode("latin-1")
            fh.seek(4, os.SEEK_CUR)
        else:
            fh.seek(n + 4, os.SEEK_CUR)
    return None


def _boxes(fh: BinaryIO, start: int, end: int) -> Iterator[tuple[bytes, int, int]]:
    """The ISO base-media boxes in ``[start, end)`` of *fh*: ``(type, payload start, payload end)``.

    Stops at a box that does not fit (a truncated or damaged file).
    """
    pos = start
    while pos + 8 <= end:
        fh.seek(pos)
        head = fh.read(8)
        if len(head) < 8:
            return
        size, kind = struct.unpack(">I4s", head)
        skip = 8
        if size == 1:
            ext = fh.read(8)
            if len(ext) < 8:
                return
            size, skip = struct.unpack(">Q", ext)[0], 16
        elif size == 0:
            size = end - pos
        if size < skip or pos + size > end:
            return
        yield kind, pos + skip, pos + size
        pos += size


def _child(fh: BinaryIO, start: int, end: int, kind: bytes) -> tuple[int, int] | None:
    return next(((a, b) for k, a, b in _boxes(fh, start, end) if k == kind), None)


def _mp4_comment(fh: BinaryIO) -> str | None:
    """The ``moov/udta/meta/ilst/(c)cmt/data`` text of an MP4 (where ffmpeg writes ``comment``), or None."""
    end = os.fstat(fh.fileno()).st_size
    box = (0, end)
    for kind in (b"moov", b"udta", b"meta"):
        box = _child(fh, *box, kind)
        if box is None:
            return None
    fh.seek(box[0])
    if fh.read(4) == b"\0\0\0\0":  # meta as a full box (version 0, flags 0), as the mp4 muxer writes it
        box = (box[0] + 4, box[1])
    for kind in (b"ilst", b"\xa9cmt", b"data"):
        box = _child(fh, *box, kind)
        if box is None:
            return None
    start, stop = box
    if not 8 <= stop - start <= 8 + _MAX_COMMENT:
        return None
    fh.seek(start + 8)  # after the value type and the locale
    return fh.read(stop - start - 8).decode("utf-8", "replace")


def file_comment(path: str | os.PathLike) -> str | None:
    """The comment embedded in a GIF, PNG or MP4 file, or None (also for other files and damaged ones).

    The format is told by the file's first bytes, not its name. Only the
    header part is read (up to the first image of a GIF or PNG; an MP4's
    ``moov`` box).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(12)
            fh.seek(0)
            if head[:6] in (b"GIF87a", b"GIF89a"):
                return _gif_comment(fh)
            if head[:8] == _PNG_SIGNATURE:
                return _png_comment(fh)
            if head[4:8] == b"ftyp":
                return _mp4_comment(fh)
    except (OSError, struct.error, OverflowError, ValueError):
        return None
    return None


def is_flmgen_file(path: str | os.PathLike) -> bool:
    """True if *path* is a regular file flmgen wrote (its embedded comment starts with :data:`OWNER_PREFIX`)."""
    p = Path(path)
    if not p.is_file():  # never open a FIFO or device to look
        return False
    comment = file_comment(p)
    return comment is not None and comment.startswith(OWNER_PREFIX)


def check_replaceable(out: str | os.PathLike, force: bool = False) -> Path:
    """Refuse an output file flmgen must not replace; return the file to write.

    Parameters
    ----------
    out : path-like
        The ``--out`` file. A symlink is followed: the file it points to is
        replaced, the link is kept.
    force : bool
        Replace an existing regular file even if flmgen did not write it.

    Returns
    -------
    Path
        *out* made absolute with symlinks resolved.

    Raises
    ------
    ParameterError
        *out* is a folder or another non-regular file (even with *force*), or
        an existing file without flmgen's comment (:func:`is_flmgen_file`)
        and *force* is false.
    """
    target = Path(os.path.realpath(os.path.abspath(os.fspath(out))))
    if target.is_dir():
        raise ParameterError(f"--out {out} is a folder")
    if not (target.exists() or target.is_symlink()):
        return target
    if not target.is_file():
        raise ParameterError(f"--out {out} exists and is not a regular file; remove it or choose another --out")
    if not force and not is_flmgen_file(target):
        raise ParameterError(
            f"--out {out} exists and was not written by flmgen (it carries no '{OWNER_PREFIX}...' comment); "
            "flmgen never overwrites a file it did not write: choose another --out, or pass --force to "
            "overwrite it")
    return target


def check_output(out: str | os.PathLike, force: bool = False) -> Path:
    """Validate the output path: a ``.gif`` or ``.mp4`` file (MP4 only with ffmpeg) flmgen may replace.

    Raises
    ------
    ParameterError
        Unknown suffix, a folder in the way, MP4 without ffmpeg, or an existing
        file flmgen did not write (without *force*; :func:`check_replaceable`).
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ParameterError(f"--out must end in .gif or .mp4, got {out.name!r}")
    if out.is_dir():
        raise ParameterError(f"--out {out} is a folder")
    if suffix == ".mp4" and not ffmpeg_available():
        raise ParameterError(
            "MP4 output needs an ffmpeg binary on the PATH and none was found; "
            f"write a GIF instead (--out {out.with_suffix('.gif')})"
        )
    check_replaceable(out, force)
    return out


def _write_gif(scene: Scene, path: Path) -> None:
    """All frames as one looping GIF (Pillow), one shared palette, ``1000 / fps`` ms per frame.

    GIF stores frame durations in 1/100 s, so the playback rate is exact for
    fps dividing 100 (10, 20, 25, 50) and rounded otherwise. The file carries
    :func:`owner_comment` in a comment extension.
    """
    from PIL import Image

    n = len(scene.clip.times)
    first = Image.fromarray(scene.frame(0)[..., :3])
    # a palette from the first and last frames (all the colours the artists use)
    last = Image.fromarray(scene.frame(n - 1)[..., :3]) if n > 1 else first
    both = Image.new("RGB", (first.width, 2 * first.height))
    both.paste(first, (0, 0))
    both.paste(last, (0, first.height))
    palette = both.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    frames = [first.quantize(palette=palette, dither=Image.Dither.NONE)]
    for k in range(1, n):
        img = Image.fromarray(scene.frame(k)[..., :3])
        frames.append(img.quantize(palette=palette, dither=Image.Dither.NONE))
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=1000.0 / scene.clip.fps,
                   loop=0, optimize=False, comment=owner_comment("flmgen animate").encode())


def _write_mp4(scene: Scene, path: Path) -> None:
    """All frames piped as raw RGBA into ``ffmpeg`` (H.264, yuv420p), with :func:`owner_comment` as ``comment``."""
    import subprocess

    w, h = scene.size
    cmd = [shutil.which("ffmpeg") or "ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
           "-s", f"{w}x{h}", "-r", f"{scene.clip.fps:g}", "-i", "-", "-an", "-vf",
           "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "libx264", "-pix_fmt", "yuv420p",
           "-metadata", f"comment={owner_comment('flmgen animate')}", "-f", "mp4", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for k in range(len(scene.clip.times)):
            proc.stdin.write(scene.frame(k).tobytes())
        proc.stdin.close()
    except BrokenPipeError:
        pass
    finally:
        err = proc.stderr.read().decode(errors="replace").strip()
        rc = proc.wait()
    if rc != 0:
        raise ParameterError(f"ffmpeg failed (exit {rc}): {err.splitlines()[-1] if err else 'no message'}")


#: Temporary files of :func:`atomic_file` are named ``.NAME.flmgen-tmp-XXXXXXXX`` beside ``NAME``.
_TMP_TAG = ".flmgen-tmp-"
_LEFTOVER = re.compile(r"^\..+\.flmgen-tmp-[A-Za-z0-9_]+$")


def remove_leftovers(folder: str | os.PathLike) -> list[str]:
    """Remove the temporary files killed :func:`atomic_file` writers left in *folder*; return their names.

    Only files named like flmgen's temporary files whose writer is gone (no
    process holds their lock) are removed.
    """
    removed: list[str] = []
    try:
        entries = sorted(Path(folder).iterdir())
    except OSError:
        return removed
    for p in entries:
        if not _LEFTOVER.match(p.name) or p.is_symlink() or not p.is_file():
            continue
        try:
            fd = os.open(p, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
        except OSError:
            continue
        try:
            if _flock(fd, blocking=False):
                p.unlink()
                removed.append(p.name)
        except OSError:
            continue
        finally:
            os.close(fd)
    return removed


@contextlib.contextmanager
def atomic_file(dest: str | os.PathLike, what: str = "flmgen", force: bool = False) -> Iterator[Path]:
    """Yield a temporary file name beside *dest*; on success the file replaces *dest* in one rename.

    Parameters
    ----------
    dest : path-like
        The output file; a symlink is followed (the file it points to is
        replaced). Checked with :func:`check_replaceable` before the temporary
        file is made and again right before the rename.
    what : str
        The writing command, for messages.
    force : bool
        Replace a file flmgen did not write.

    Notes
    -----
    The temporary file ``.NAME.flmgen-tmp-XXXXXXXX`` is created in *dest*'s
    folder (so the rename is atomic) and locked (``flock``) while it is being
    written. On an exception it is removed and *dest* is untouched; an
    :class:`OSError` becomes a :class:`ParameterError` naming *dest*. A killed
    process leaves *dest* as it was and its temporary file, which the next
    write into that folder removes (:func:`remove_leftovers`).
    ``FLMGEN_FAULT_INJECT=swap:file-written`` SIGKILLs the process once the
    temporary file is complete, right before the rename (tests).
    """
    target = check_replaceable(dest, force)
    parent = target.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        with _PARENT_LOCKS.hold(parent):  # no clean-up between another writer's mkstemp and its lock
            remove_leftovers(parent)
            fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}{_TMP_TAG}", dir=parent)
            _flock(fd, blocking=False)
    except OSError as exc:
        raise ParameterError(f"cannot write {dest} ({what}): {exc.strerror or exc}") from exc
    tmp = Path(tmp_name)
    try:
        yield tmp
        _fault("file-written")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        target = check_replaceable(dest, force)
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ParameterError(f"cannot write {dest} ({what}): {exc.strerror or exc}") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


def render(scene: Scene, out: str | os.PathLike, force: bool = False) -> Path:
    """Write every frame of *scene* to *out* (``.gif`` via Pillow, ``.mp4`` via ffmpeg), atomically.

    The file is written beside *out* under a temporary name and renamed at the
    end (:func:`atomic_file`), so a failure leaves any previous *out* untouched.
    An existing *out* flmgen did not write is refused unless *force*.
    """
    out = check_output(out, force)
    with atomic_file(out, "flmgen animate", force) as tmp:
        (_write_gif if out.suffix.lower() == ".gif" else _write_mp4)(scene, tmp)
    return out


def _short_csv_note(results: Results) -> list[str]:
    """A note when a complete run's CSV ends more than 1.5 recording intervals before its duration.

    (A file cut off exactly at the end of a row reads as a shorter run.)
    """
    scenario = results.metrics.get("scenario")
    scenario = scenario if isinstance(scenario, dict) else {}
    options = scenario.get("options")
    duration = _number(scenario.get("duration"))
    rate = _number(options.get("record_rate_hz")) if isinstance(options, dict) else None
    if duration is None or rate is None or rate <= 0 or results.t[-1] >= duration - 1.5 / rate:
        return []
    return [f"{results.case}.csv ends at t = {results.t[-1]:g} s but the run lasted {duration:g} s (metrics.json) "
            "and is not marked incomplete: the file may have been cut off; drawing the rows it holds"]


def animate(results_dir, case: str = "sdre", out=None, model_name: str | None = None, fps: float = 20.0,
            speed: float = 1.0, start: float | None = None, duration: float | None = None,
            exaggerate: float | None = None, n_points: int = 61, dpi: int = 100,
            force: bool = False) -> tuple[Path, Clip, list]:
    """Animate one case of a results folder; returns ``(path written, clip, notes)``.

    *out* defaults to ``RESULTS_DIR/animation-<case>.gif``; an existing file
    there that flmgen did not write is refused unless *force*. The notes say
    how the model was found (:func:`results_model`) and whether the run is
    incomplete. See :func:`make_clip` and :class:`Scene` for the other
    parameters.
    """
    results = load_results(results_dir, case)
    out = check_output(Path(results_dir) / f"animation-{case}.gif" if out is None else out, force)
    model, notes = results_model(results, model_name)
    if results.incomplete:
        notes.append(f"the run is incomplete ({case} is marked incomplete in metrics.json): {results.stop}; "
                     f"drawing the {len(results.t)} rows written, up to t = {results.t[-1]:g} s")
    else:
        notes += _short_csv_note(results)
    clip = make_clip(results, model, fps=fps, speed=speed, start=start, duration=duration,
                     exaggerate=exaggerate, n_points=n_points)
    scene = Scene(model, clip, results, n_points=n_points, dpi=dpi)
    try:
        path = render(scene, out, force)
    finally:
        scene.close()
    return path, clip, notes
