"""The figure of an animation: the deforming arm, its tip trace, the reference and the joint torques.

Each frame draws the arm through :func:`flmgen.model.geometry.arm_geometry`,
with the elastic deflection multiplied by the clip's exaggeration factor
(printed on the frame). :func:`ffmpeg_available` says whether MP4 output can be
written.
"""

from __future__ import annotations

import shutil

import numpy as np

from flmgen.errors import ParameterError
from flmgen.model.geometry import arm_geometry, rigid_chain
from flmgen.plots.clip import Clip
from flmgen.plots.results import Results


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
        """Release the figure."""
        self.fig.clear()


def ffmpeg_available() -> bool:
    """Whether an ``ffmpeg`` binary is on the PATH (what MP4 output needs)."""
    return shutil.which("ffmpeg") is not None
