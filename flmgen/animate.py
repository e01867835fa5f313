"""Animations of a recorded run: the deforming arm, its tip trace, the reference and the hub torque.

Input is a folder written by ``flmgen simulate`` (``<case>.csv`` with header
``t,u,<state names>[,<state>_hat...]``, or ``t,u1,...,uNU,<state names>...``
for a model with NU inputs such as a chain of links, and ``metrics.json``, whose
``model`` entry names the model the run used). Frames are taken at the times

    t_k = t_start + k * speed / fps,  k = 0, 1, ..., n_frames - 1,

(``speed`` simulated seconds per second of playback), the state linearly
interpolated between the CSV rows. Each frame draws the arm through
:func:`flmgen.geometry.arm_geometry`, with the elastic deflection multiplied by
an exaggeration factor (printed on the frame; by default the largest deflection
in the clip is drawn at about a tenth of the arm's reach, so the first mode is
visible). GIF is written with Pillow; MP4 needs an ``ffmpeg`` binary on the PATH.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import ModelError, ParameterError
from flmgen.geometry import arm_geometry, is_chain, link_lengths, require_drawable, rigid_chain

CASES = ("sdre", "kf-hub", "kf-full")
FORMATS = (".gif", ".mp4")
#: Upper bound on the frames of one animation (a guard against fps/speed typos).
MAX_FRAMES = 5000
#: The default exaggeration draws the largest deflection at this fraction of the arm's reach.
TARGET_FRACTION = 0.1


@dataclass(frozen=True)
class Results:
    """One case of a ``flmgen simulate`` folder.

    Attributes
    ----------
    folder : Path
    case : str
    t : ndarray, (K,)
        Time (s), increasing.
    u : ndarray, (K,) or (K, NU)
        Hub torque (N m); one column per input (joint torque) when the CSV has
        ``u1..uNU`` columns.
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
    def reference(self) -> float | None:
        """The hub-angle reference (rad) from ``metrics.json``, or None (also for per-joint references)."""
        ref = self.metrics.get("scenario", {}).get("reference")
        return None if ref is None or isinstance(ref, (list, tuple)) else float(ref)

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


def load_results(folder: str | os.PathLike, case: str = "sdre") -> Results:
    """Read ``<case>.csv`` and ``metrics.json`` from a ``flmgen simulate`` folder.

    Raises
    ------
    ParameterError
        Missing folder, files or columns, unknown case, unreadable or empty CSV.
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
    try:
        with open(cpath) as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(cpath, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ParameterError(f"cannot read {cpath}: {exc}") from exc
    n_u = _input_columns(header)
    if header[:1] != ["t"] or n_u == 0 or len(header) < 3 + n_u:
        raise ParameterError(f"{cpath}: header must start with 't,u,<state names>' or 't,u1,...,uNU,<state names>', "
                             f"got {','.join(header[:4])}")
    if data.shape[0] < 2 or data.shape[1] != len(header):
        raise ParameterError(f"{cpath}: expected at least 2 rows of {len(header)} columns, got {data.shape}")
    if not np.all(np.isfinite(data)):
        raise ParameterError(f"{cpath} holds non-finite values (a diverged run?)")
    t = data[:, 0]
    if not np.all(np.diff(t) > 0):
        raise ParameterError(f"{cpath}: time column is not increasing")
    names = tuple(h for h in header[1 + n_u:] if not h.endswith("_hat"))
    cols = [header.index(n) for n in names]
    u = data[:, 1] if header[1] == "u" else data[:, 1:1 + n_u]
    return Results(folder=folder, case=case, t=t, u=u, x=data[:, cols], state_names=names, metrics=metrics,
                   input_names=tuple(header[1:1 + n_u]))


def _input_columns(header: list) -> int:
    """How many input columns follow ``t``: 1 for ``u``, NU for ``u1..uNU``, 0 for neither."""
    if header[1:2] == ["u"]:
        return 1
    n = 0
    while 1 + n < len(header) and header[1 + n] == f"u{n + 1}":
        n += 1
    return n


def results_model(results: Results, model_name: str | None = None):
    """The model to draw *results* with, and notes for the user.

    Parameters
    ----------
    results : Results
    model_name : str, optional
        Override the model named in ``metrics.json`` (a name, folder or ``paper``).

    Returns
    -------
    model : flmgen.model.Model
        Loaded with the NumPy backend (drawing needs only its mode shapes).
    notes : list of str
        E.g. that the loaded model's source hash differs from the run's.

    Raises
    ------
    ModelError
        The model cannot be found or drawn, or its states do not match the CSV's.
    """
    from flmgen.model import load_model

    info = results.metrics["model"]
    run_name = info.get("name")
    name = model_name if model_name is not None else run_name
    if not name:
        raise ModelError(f"{results.folder}/metrics.json names no model; pass --model")
    try:
        model = load_model(name)
    except ModelError as exc:
        if model_name is None:
            raise ModelError(f"the run's model {name!r} (from metrics.json): {exc}; or pass --model") from exc
        raise
    require_drawable(model)
    notes = []
    run_hash = info.get("source_hash")
    if run_hash and model.source_hash and run_hash != model.source_hash:
        notes.append(
            f"model {model.name!r} (source hash {model.source_hash[:12]}) differs from the one the run used "
            f"({run_name!r}, source hash {run_hash[:12]}); drawing the recorded states with it anyway"
        )
    if tuple(results.state_names) != tuple(model.state_names):
        raise ModelError(
            f"model {model.name!r} has states {', '.join(model.state_names)} but {results.case}.csv has "
            f"{', '.join(results.state_names)}; pass the run's model with --model"
        )
    if len(results.input_names) != model.n_inputs:
        raise ModelError(
            f"model {model.name!r} has {model.n_inputs} input(s) but {results.case}.csv has "
            f"{len(results.input_names)} ({', '.join(results.input_names)}); pass the run's model with --model"
        )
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
    torques : ndarray, (n_frames,) or (n_frames, NU)
        Hub torque at each frame (N m); one column per joint torque for several inputs.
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
    """States ``(n, n_states)`` and torques ``(n,)`` (or ``(n, NU)``) at *times* (linear between rows)."""
    states = np.column_stack([np.interp(times, results.t, results.x[:, j]) for j in range(results.x.shape[1])])
    if results.u.ndim == 1:
        return states, np.interp(times, results.t, results.u)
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

    The static part (axes, grid, reference ray, torque curve, labels) is
    rendered once; each frame restores it and draws only the moving artists
    (beam, undeformed line, tip trace, hub, joints, payload, time stamp,
    torque marker), which is what keeps a GIF of a few seconds at a few seconds.

    Parameters
    ----------
    model : flmgen.model.Model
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
        self.chain = is_chain(model)
        ref = results.reference
        refs = results.joint_references if self.chain else None
        target = None
        if refs is not None and len(refs) != model.n_links:
            refs = None  # a run of another model (--model override): no target to draw
        if refs is not None:  # the rigid arm at the reference joint angles and its tip
            target = rigid_chain(model, refs)
            pts = np.vstack([pts, target])
        elif ref is not None:
            ray = np.array([[0.0, 0.0], [1.08 * reach * np.cos(ref), 1.08 * reach * np.sin(ref)]])
            pts = np.vstack([pts, ray])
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
        elif ref is not None:
            ax.plot(ray[:, 0], ray[:, 1], ls="--", color="0.45", lw=1.0, label=f"reference {ref:g} rad")
        (self.rigid,) = ax.plot([], [], ls=":", color="0.55", lw=1.0, label="undeformed")
        (self.trace,) = ax.plot([], [], color="C1", lw=1.0, alpha=0.8, label="tip trace")
        self.links = [ax.plot([], [], color="C0", lw=2.5, solid_capstyle="round",
                              label=("links" if n_links > 1 else "beam") if i == 0 else None)[0] for i in range(n_links)]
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
        u_cols = results.u.reshape(len(results.t), -1)
        names = tuple(getattr(model.module, "INPUT_NAMES", ())) or results.input_names
        for j in range(u_cols.shape[1]):
            axu.plot(results.t[window], u_cols[window, j], color=f"C{2 + j}", lw=0.8,
                     label=names[j] if j < len(names) else f"u{j + 1}")
        if t1 > t0:
            axu.set_xlim(t0, t1)
        if u_cols.shape[1] > 1:
            axu.legend(fontsize=6, loc="best", frameon=False, handlelength=1.2)
            axu.set_title("joint torques (N m)", fontsize=8)
        else:
            axu.set_title("hub torque u (N m)", fontsize=8)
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
        if self.chain:  # each link's undeformed line: from its root along alpha_i, length L_i
            seg = []
            for p, a, length in zip(g.links, g.angles, link_lengths(self.model)):
                seg += [p[0], p[0] + length * np.array([np.cos(a), np.sin(a)]), [np.nan, np.nan]]
            seg = np.array(seg)
            self.rigid.set_data(seg[:, 0], seg[:, 1])
        else:
            root, theta = g.links[0][0], float(x[0])
            length = float(self.model.params.get("length", np.hypot(*(g.links[0][-1] - root))))
            self.rigid.set_data([root[0], root[0] + length * np.cos(theta)],
                                [root[1], root[1] + length * np.sin(theta)])
        n = int(np.searchsorted(self.trace_t, self.clip.times[k], side="left"))
        trace = np.vstack((self.trace_xy[:n], g.tip[None]))
        self.trace.set_data(trace[:, 0], trace[:, 1])
        self.tip.set_offsets(g.tip[None])
        self.hub.set_center(tuple(g.hub))
        self.joints.set_offsets(g.joints if len(g.joints) else np.zeros((0, 2)))
        self.payload.set_offsets(g.payload[None] if g.payload is not None else np.zeros((0, 2)))
        t = self.clip.times[k]
        self.stamp.set_text(f"t = {t:6.3f} s")
        if self.chain:
            joints = [float(x[j]) for j in self.model.module.JOINT_STATES]
            self.angle.set_text("theta = " + ", ".join(f"{a:+.3f}" for a in joints) + " rad")
            if hasattr(self.model.module, "tip_deflection"):
                v = np.atleast_1d(np.asarray(self.model.module.tip_deflection(x), dtype=float))
                self.tipdef.set_text("v(L)  = " + ", ".join(f"{1e3 * d:+.2f}" for d in v) + " mm (true)")
        else:
            self.angle.set_text(f"theta = {float(x[0]):+.4f} rad")
            if hasattr(self.model.module, "tip_deflection"):
                v = float(self.model.module.tip_deflection(x))
                self.tipdef.set_text(f"v(L)  = {1e3 * v:+.3f} mm (true)")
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


def check_output(out: str | os.PathLike) -> Path:
    """Validate the output path: a ``.gif`` or ``.mp4`` file (MP4 only with ffmpeg).

    Raises
    ------
    ParameterError
        Unknown suffix, a folder in the way, or MP4 without ffmpeg.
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
    return out


def _write_gif(scene: Scene, path: Path) -> None:
    """All frames as one looping GIF (Pillow), one shared palette, ``1000 / fps`` ms per frame.

    GIF stores frame durations in 1/100 s, so the playback rate is exact for
    fps dividing 100 (10, 20, 25, 50) and rounded otherwise.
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
                   loop=0, optimize=False)


def _write_mp4(scene: Scene, path: Path) -> None:
    """All frames piped as raw RGBA into ``ffmpeg`` (H.264, yuv420p)."""
    import subprocess

    w, h = scene.size
    cmd = [shutil.which("ffmpeg") or "ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba",
           "-s", f"{w}x{h}", "-r", f"{scene.clip.fps:g}", "-i", "-", "-an", "-vf",
           "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4", str(path)]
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


@contextlib.contextmanager
def atomic_file(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary file name beside *dest* (same suffix); on success it replaces *dest*.

    On any exception the temporary file is removed and *dest* is untouched; an
    :class:`OSError` becomes a :class:`ParameterError` naming *dest*.
    """
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{dest.stem}.tmp-", suffix=dest.suffix, dir=dest.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, dest)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise ParameterError(f"cannot write {dest}: {exc}") from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def render(scene: Scene, out: str | os.PathLike) -> Path:
    """Write every frame of *scene* to *out* (``.gif`` via Pillow, ``.mp4`` via ffmpeg), atomically.

    The file is written beside *out* under a temporary name and renamed at the
    end, so a failure leaves any previous *out* untouched.
    """
    out = check_output(out)
    with atomic_file(out) as tmp:
        (_write_gif if out.suffix.lower() == ".gif" else _write_mp4)(scene, tmp)
    return out


def animate(results_dir, case: str = "sdre", out=None, model_name: str | None = None, fps: float = 20.0,
            speed: float = 1.0, start: float | None = None, duration: float | None = None,
            exaggerate: float | None = None, n_points: int = 61, dpi: int = 100) -> tuple[Path, Clip, list]:
    """Animate one case of a results folder; returns ``(path written, clip, notes)``.

    *out* defaults to ``RESULTS_DIR/animation-<case>.gif``. See :func:`make_clip`
    and :class:`Scene` for the other parameters.
    """
    results = load_results(results_dir, case)
    out = check_output(Path(results_dir) / f"animation-{case}.gif" if out is None else out)
    model, notes = results_model(results, model_name)
    clip = make_clip(results, model, fps=fps, speed=speed, start=start, duration=duration,
                     exaggerate=exaggerate, n_points=n_points)
    scene = Scene(model, clip, results, n_points=n_points, dpi=dpi)
    try:
        path = render(scene, out)
    finally:
        scene.close()
    return path, clip, notes
