"""PNG figures reproducing the paper's Figures 2-8 from recorded runs.

=========================  =====================================================
file                       content
=========================  =====================================================
``fig2_control_input``     torque u(t), ``sdre`` case (paper Figure 2)
``fig3_hub_angle``         hub angle and reference, ``sdre`` (Figure 3)
``fig4_mode1``             delta_1(t), ``sdre`` (Figure 4)
``fig5_mode2``             delta_2(t), ``sdre`` (Figure 5)
``fig6_kf_hub_angle``      hub angle, ``kf-hub`` and ``kf-full`` overlaid (Figure 6)
``fig7_kf_mode1``          delta_1, filter cases overlaid (Figure 7)
``fig8_kf_mode2``          delta_2, filter cases overlaid (Figure 8)
=========================  =====================================================

That is a model of one link; a model of several links gets the same figures per joint and per link
and mode (:func:`figure_plan`, the one place of the figures' names). A figure is written only when
its cases were run (and, for the mode figures, when the model has that mode). The filter figures show
the true responses of both cases and, in a lower panel, the estimation error (estimate - true).
Titles name the model. A paper mode figure whose run spans many periods of the mode (more than
:data:`INSET_MIN_CYCLES`, e.g. 8 s of a 37 Hz mode, which draws as a solid band) gets an inset zooming
on the first second.

Speed: the figures are drawn with matplotlib's object API (no pyplot), on one
figure per layout reused for every file, with a fixed layout (no
``tight_layout``), and every series is reduced to the pixel resolution of its
axes by :func:`decimate` (the minimum and maximum of each pixel column, in time
order), which draws the same picture as the full series.
"""

from __future__ import annotations

import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LABELS = {
    "sdre": "SDRE (full state)",
    "kf-hub": "KF, hub angle measured (i)",
    "kf-full": "KF, hub angle + modes measured (ii)",
}
COLORS = {"sdre": "C0", "kf-hub": "C1", "kf-full": "C2"}
DPI = 120
#: Advance widths of DejaVu Sans (matplotlib's default font), em, to place the y labels.
_ADVANCE = {**dict.fromkeys("0123456789", 0.636), ".": 0.318, "\u2212": 0.838, "-": 0.361, "e": 0.615,
            "+": 0.838, " ": 0.318}
#: A mode figure gets a zoom inset when the run spans more periods of the mode than this
#: (150 periods on the ~630 px wide axes: one period per 4 px, drawn as a solid band).
INSET_MIN_CYCLES = 150.0
#: Length of the zoomed window at the start of the run, s.
INSET_SPAN_S = 1.0


def decimate(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Reduce a series to at most ``2 * columns + 2`` points that draw the same line.

    The samples are split into *columns* consecutive bins (one per pixel
    column of the axes); each bin keeps its minimum and its maximum, in time
    order, plus the first and last sample of the series. A line through these
    points covers, in every pixel column, the same vertical extent as the full
    series, so the rendered image is the same to the eye.

    Parameters
    ----------
    t, y : ndarray, shape (K,)
        Abscissa (s) and ordinate of the series.
    columns : int
        Number of bins (>= 1), e.g. the axes width in pixels.

    Returns
    -------
    (t, y) : ndarrays, shape (K',) with K' <= max(K, 2 * columns + 2)
        The original arrays when K <= 4 * columns.
    """
    n = len(t)
    columns = max(1, int(columns))
    if n <= 4 * columns:
        return t, y
    per = -(-n // columns)
    pad = per * columns - n
    yy = np.concatenate([y, np.full(pad, y[-1])]) if pad else y
    blocks = yy.reshape(columns, per)
    base = np.arange(columns) * per
    lo = base + blocks.argmin(axis=1)
    hi = base + blocks.argmax(axis=1)
    idx = np.concatenate([[0], lo, hi, [n - 1]])
    idx = np.unique(np.minimum(idx, n - 1))
    return t[idx], y[idx]


def _tick_label_points() -> float:
    """Size of the y tick labels (matplotlib's rc setting), points."""
    import matplotlib
    from matplotlib.font_manager import FontProperties

    return FontProperties(size=matplotlib.rcParams["ytick.labelsize"]).get_size_in_points()


class _Canvas:
    """One reusable figure: a response axes, optionally an error axes below, and a zoom inset."""

    def __init__(self, two_panels: bool):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if two_panels:
            self.fig = Figure(figsize=(6.4, 4.6), dpi=DPI)
            FigureCanvasAgg(self.fig)
            gs = self.fig.add_gridspec(2, 1, height_ratios=[3, 1], left=0.165, right=0.975, bottom=0.10,
                                       top=0.93, hspace=0.12)
            self.ax = self.fig.add_subplot(gs[0])
            self.ax_err = self.fig.add_subplot(gs[1], sharex=self.ax)
            self.ax.tick_params(labelbottom=False)
            self.ax_err.set_xlabel("time t (s)")
            self.ax_err.set_ylabel("estimate - true", fontsize=8)
            self.ax_err.yaxis.set_label_coords(-0.145, 0.5)
            self.ax_err.grid(True, alpha=0.3)
        else:
            self.fig = Figure(figsize=(6.4, 3.6), dpi=DPI)
            FigureCanvasAgg(self.fig)
            self.fig.subplots_adjust(left=0.165, right=0.975, bottom=0.13, top=0.91)
            self.ax = self.fig.add_subplot()
            self.ax_err = None
            self.ax.set_xlabel("time t (s)")
        self.ax.grid(True, alpha=0.3)
        # Fixed label positions: matplotlib then skips measuring the tick labels to place them.
        self.ax.yaxis.set_label_coords(-0.145, 0.5)
        if self.ax_err is not None:
            self.ax_err.xaxis.set_label_coords(0.5, -0.32)
        else:
            self.ax.xaxis.set_label_coords(0.5, -0.105)
        self.inset = self.ax.inset_axes([0.56, 0.56, 0.41, 0.33])
        self.inset.tick_params(labelsize=6, pad=1.5, labelleft=False)
        from matplotlib.ticker import MaxNLocator

        self.inset.xaxis.set_major_locator(MaxNLocator(3))
        self.inset.yaxis.set_major_locator(MaxNLocator(3))
        self.inset.grid(True, alpha=0.3)
        self.inset.set_facecolor("white")
        self.inset.set_zorder(5)
        self.inset.set_visible(False)

    def axes(self):
        return [a for a in (self.ax, self.ax_err, self.inset) if a is not None]

    def columns(self, ax) -> int:
        """Width of *ax* in pixels."""
        return int(np.ceil(ax.get_position().width * self.fig.get_figwidth() * DPI)) if ax is not self.inset \
            else int(np.ceil(0.41 * self.ax.get_position().width * self.fig.get_figwidth() * DPI))

    def start(self, title: str, ylabel: str) -> None:
        for a in self.axes():
            for artist in [*a.lines, *a.collections]:
                artist.remove()
            legend = a.get_legend()
            if legend is not None:
                legend.remove()
            a.set_prop_cycle(None)
        self.inset.set_visible(False)
        self.ax.set_title(title)
        self.ax.set_ylabel(ylabel)

    def _place_ylabel(self, ax) -> None:
        """Put the y label just left of the widest tick label (estimated from its characters)."""
        axis = ax.yaxis
        lo, hi = ax.get_ylim()
        locs = [v for v in axis.get_major_locator()() if min(lo, hi) <= v <= max(lo, hi)]
        labels = axis.get_major_formatter().format_ticks(locs) if locs else [""]
        size_px = _tick_label_points() * DPI / 72.0
        width = max(sum(_ADVANCE.get(ch, 0.65) for ch in text) for text in labels) * size_px
        axes_px = ax.get_position().width * self.fig.get_figwidth() * DPI
        axis.set_label_coords(-(width + 15.0) / axes_px, 0.5)

    def plot(self, ax, t, y, **style):
        td, yd = decimate(np.asarray(t), np.asarray(y), 2 * self.columns(ax))
        return ax.plot(td, yd, **style)

    def zoom(self, series: list[tuple[np.ndarray, np.ndarray, dict]], span: float) -> None:
        """Show the first *span* seconds of *series* ((t, y, style) each) in the inset.

        The inset zooms in time only: it keeps the amplitude scale of the main
        axes (set in :meth:`save`), so it needs no y tick labels of its own.
        """
        ins = self.inset
        ins.set_visible(True)
        for t, y, style in series:
            keep = t <= t[0] + span
            self.plot(ins, t[keep], y[keep], **{**style, "lw": min(style.get("lw", 1.0), 0.9)})
        ins.set_xlim(t[0], t[0] + span)
        ins.set_title(f"zoom: first {span:g} s (same y scale)", fontsize=7, pad=2)

    def save(self, path: Path, writer=None) -> None:
        """Draw and write *path*; with *writer* ``(path, rgba)`` the PNG is left to it."""
        for a in (self.ax, self.ax_err):
            if a is not None:
                a.relim()
                a.autoscale_view()
                self._place_ylabel(a)
        if self.inset.get_visible():  # a zoom in time: same amplitude scale as the main axes
            self.inset.set_ylim(self.ax.get_ylim())
        self.fig.canvas.draw()
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        if writer is None:
            write_png(path, rgba)
        else:  # the canvas is redrawn for the next figure: hand over a copy
            writer(path, rgba.copy())


def write_png(path: Path, rgba: np.ndarray, level: int = 3) -> None:
    """Write an opaque RGBA image (shape (H, W, 4), uint8) as an 8-bit RGB PNG.

    Every row uses PNG filter 2 ("up": the difference to the row above), which
    compresses plots (long horizontal runs) about as well as an adaptive filter
    choice for one vectorised subtraction; zlib *level* 3 costs a third of the
    default 6 for files about 15 % larger.
    """
    h, w = rgba.shape[:2]
    rows = np.empty((h, 3 * w + 1), np.uint8)
    rows[:, 0] = 2
    body = rows[:, 1:].reshape(h, w, 3)
    body[0] = rgba[0, :, :3]
    np.subtract(rgba[1:, :, :3], rgba[:-1, :, :3], out=body[1:])

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8-bit RGB, deflate, no interlace
    Path(path).write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
                           + chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + chunk(b"IEND", b""))


@dataclass(frozen=True)
class Panel:
    """One figure of a run: what it draws and how it is named.

    Attributes
    ----------
    stem : str
        File name without ``.png``.
    title, ylabel : str
        The title (the model's name is appended) and the y-axis label.
    torque : bool
        Draw the torque of input *column* (else the state *column*).
    column : int
        Input or state index.
    reference : bool
        Draw the reference of the state (and a legend, in the ``sdre`` figures).
    label : str or None
        Legend label of the ``sdre`` line.
    zoom_hz : float or None
        The mode's frequency: a zoom inset when the run spans more than :data:`INSET_MIN_CYCLES` of its periods.
    """

    stem: str
    title: str
    ylabel: str
    torque: bool
    column: int
    reference: bool = False
    label: str | None = None
    zoom_hz: float | None = None


def figure_plan(layout, freqs=()) -> tuple[list[Panel], list[Panel]]:
    """The figures of the ``sdre`` case and of the filter cases for a model with *layout*; the one place of
    their names.

    One link: the paper's Figures 2-8 (``fig2_control_input`` ... ``fig8_kf_mode2``; modes 1 and 2, zoomed
    by the model's natural frequencies *freqs*). Several: per joint ``sdre_torque_joint<j>``,
    ``sdre_angle_joint<j>``, ``kf_angle_joint<j>`` and per link and mode ``sdre_link<l>_mode<k>``,
    ``kf_link<l>_mode<k>``, without insets.
    """
    names = layout.state_names
    kf_title = "(Kalman filter based SDRE)"
    if layout.n_links == 1:
        modes = layout.link_mode_states[0][:2]
        zoom = [float(freqs[k]) if k < len(freqs) else None for k in range(len(modes))]
        what = "armature voltage u (V)" if layout.input_units[0] == "V" else "hub torque u (N m)"
        sdre = [Panel("fig2_control_input", "Control input (SDRE)", what, True, 0),
                Panel("fig3_hub_angle", "Hub angle (SDRE)", "hub angle theta (rad)", False, layout.joint_states[0],
                      reference=True, label=names[layout.joint_states[0]])]
        sdre += [Panel(f"fig{4 + k}_mode{k + 1}", f"Mode {k + 1} of vibration (SDRE)",
                       f"modal coordinate delta_{k + 1} (m)", False, i, zoom_hz=zoom[k]) for k, i in enumerate(modes)]
        kf = [Panel("fig6_kf_hub_angle", f"Hub angle {kf_title}", "hub angle theta (rad)", False,
                    layout.joint_states[0], reference=True)]
        kf += [Panel(f"fig{7 + k}_kf_mode{k + 1}", f"Mode {k + 1} of vibration {kf_title}",
                     f"modal coordinate delta_{k + 1} (m)", False, i, zoom_hz=zoom[k]) for k, i in enumerate(modes)]
        return sdre, kf
    sdre, kf = [], []
    for j, i in enumerate(layout.joint_states):
        volts = layout.input_units[j] == "V"
        sdre += [Panel(f"sdre_torque_joint{j + 1}", f"{'Voltage' if volts else 'Torque'} of joint {j + 1} (SDRE)",
                       f"{'armature voltage' if volts else 'joint torque'} u_{j + 1} ({layout.input_units[j]})",
                       True, j),
                 Panel(f"sdre_angle_joint{j + 1}", f"Joint angle {j + 1} (SDRE)", f"joint angle {names[i]} (rad)",
                       False, i, reference=True, label=names[i])]
        kf.append(Panel(f"kf_angle_joint{j + 1}", f"Joint angle {j + 1} {kf_title}", f"joint angle {names[i]} (rad)",
                        False, i, reference=True))
    for link, modes in enumerate(layout.link_mode_states):
        for k, i in enumerate(modes):
            what = f"Link {link + 1}, mode {k + 1} of vibration"
            sdre.append(Panel(f"sdre_link{link + 1}_mode{k + 1}", f"{what} (SDRE)", f"modal coordinate {names[i]} (m)",
                              False, i))
            kf.append(Panel(f"kf_link{link + 1}_mode{k + 1}", f"{what} {kf_title}", f"modal coordinate {names[i]} (m)",
                            False, i))
    return sdre, kf


def _zoomed(panel: Panel, run) -> bool:
    """Whether *panel* of *run* gets the zoom inset (the run spans many periods of its mode)."""
    return panel.zoom_hz is not None and panel.zoom_hz * float(run.t[-1] - run.t[0]) > INSET_MIN_CYCLES


def _sdre_figures(sd, panels: list[Panel], out: Path, tag: str, writer=None) -> list[Path]:
    """The ``sdre`` case's figures on one reused single-panel figure."""
    written: list[Path] = []
    one = _Canvas(two_panels=False)
    u = np.asarray(sd.u).reshape(len(sd.t), -1)
    for p in panels:
        one.start(p.title + tag, p.ylabel)
        y = u[:, p.column] if p.torque else sd.x[:, p.column]
        style = {"color": COLORS["sdre"]}
        one.plot(one.ax, sd.t, y, **style, **({"label": p.label} if p.label else {}))
        if p.reference:
            one.ax.axhline(sd.x_ref[p.column], color="k", ls=":", lw=1, label="reference")
            one.ax.legend(loc="lower right")
        if _zoomed(p, sd):
            one.zoom([(sd.t, y, style)], INSET_SPAN_S)
        written.append(out / f"{p.stem}.png")
        one.save(written[-1], writer)
    return written


def _kf_figures(kf: dict, panels: list[Panel], out: Path, tag: str, writer=None) -> list[Path]:
    """The filter cases' figures (the cases overlaid, the estimation error below) on one reused two-panel figure."""
    written: list[Path] = []
    two = _Canvas(two_panels=True)
    any_run = next(iter(kf.values()))
    for p in panels:
        col = p.column
        two.start(p.title + tag, p.ylabel)
        zoomed = []
        for case, run in kf.items():
            style = {"lw": 2.0, "alpha": 0.7} if case == "kf-hub" else {"lw": 1.0, "ls": "--"}
            style["color"] = COLORS[case]
            two.plot(two.ax, run.t, run.x[:, col], label=LABELS[case], **style)
            zoomed.append((run.t, run.x[:, col], style))
            if run.xhat is not None:
                two.plot(two.ax_err, run.t, run.xhat[:, col] - run.x[:, col], color=COLORS[case], lw=0.8,
                         label=case)
        if p.reference:
            two.ax.axhline(any_run.x_ref[col], color="k", ls=":", lw=1, label="reference")
        two.ax.legend(loc="lower right", fontsize=7)
        if _zoomed(p, any_run):
            two.zoom(zoomed, INSET_SPAN_S)
        if two.ax_err.lines:
            two.ax_err.legend(loc="upper right", fontsize=6)
        written.append(out / f"{p.stem}.png")
        two.save(written[-1], writer)
    return written


def write_figures(runs: dict, out: Path, model) -> list[Path]:
    """Write the figures of :func:`figure_plan` for the available *runs* into *out*; return the paths.

    Parameters
    ----------
    runs : dict
        Case name -> :class:`flmgen.sim.loops.Run` (any of ``sdre``, ``kf-hub``, ``kf-full``).
    out : Path
        An existing folder.
    model : flmgen.model.loader.Model
        Its layout names the figures; its name goes in the titles, its natural frequencies decide the
        zoom insets.

    Returns
    -------
    list of Path
        The PNG files written, in figure order.
    """
    out = Path(out)
    tag = f" - model {model.name}" if model.name else ""
    sdre_panels, kf_panels = figure_plan(model.layout, tuple(float(f) for f in model.natural_frequencies_hz))
    sd = runs.get("sdre")
    kf = {c: runs[c] for c in ("kf-hub", "kf-full") if c in runs}
    # PNG encoding (numpy and zlib, which release the GIL) overlaps the drawing of the next figure.
    jobs = []
    with ThreadPoolExecutor(max_workers=1) as pool:
        def writer(path, rgba):
            jobs.append(pool.submit(write_png, path, rgba))

        written = _sdre_figures(sd, sdre_panels, out, tag, writer) if sd is not None else []
        written += _kf_figures(kf, kf_panels, out, tag, writer) if kf else []
    for job in jobs:
        job.result()  # re-raises a failed write
    return written
