"""Figures of a sweep (:mod:`flmgen.sweep.run`): histograms, scatter plots, worst / median trajectories.

=========================  =====================================================
file                       content
=========================  =====================================================
``hist.png``               histograms of settling time, each ``decay_<k>`` and peak torque
``scatter_<metric>.png``   the metric against each varied parameter, coloured by status
``trajectories.png``       hub angle and torque of the worst and median samples
=========================  =====================================================

Only finite values are drawn; each panel's title says how many were not
finite (inf: not settled / not decayed within the run). Drawn with
matplotlib's object API and written by :func:`flmgen.plots.figures.write_png`.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from flmgen.plots.figures import write_png

DPI = 100
STATUS_COLORS = {"ok": "C0", "diverged": "C3", "care_failed": "C1", "invalid_params": "C7", "left_validity": "C4",
                 "error": "k"}
LABELS = {"settling_time": "settling time (s)", "overshoot": "overshoot (%)", "peak_torque": "peak torque (N m)",
          "estimation_rms": "theta estimation rms (rad)", "care_failures": "CARE failures", "diverged": "diverged",
          "left_validity_t": "left the validity region at t (s)"}


def _label(name: str) -> str:
    m = re.fullmatch(r"decay_(\d+)", name)
    return f"mode {m.group(1)} decay (s)" if m else LABELS.get(name, name)


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path) -> None:
    fig.canvas.draw()
    write_png(path, np.asarray(fig.canvas.buffer_rgba()))


def _values(col: list) -> tuple[np.ndarray, int]:
    v = np.asarray([float(x) for x in col], dtype=float)
    fin = np.isfinite(v)
    return v, int((~fin).sum())


def write_sweep_figures(out: Path, spec, header: list[str], body: list[list], trajs: dict) -> list[Path]:
    """Write the figures of the table (*header*, *body* of :func:`flmgen.sweep.run.table`) into *out*.

    Returns the PNG files written.
    """
    out = Path(out)
    cols = {h: [row[j] for row in body] for j, h in enumerate(header)}
    status = np.asarray(cols["status"])
    pnames = [p.name for p in spec.parameters]
    mnames = header[3 + len(pnames):-1]
    written: list[Path] = []
    hist = [m for m in mnames if m in ("settling_time", "peak_torque") or re.fullmatch(r"decay_\d+", m)]
    hist.sort(key=lambda m: (m != "settling_time", m == "peak_torque", m))
    if hist:
        nc = min(3, len(hist))
        nr = math.ceil(len(hist) / nc)
        height = 2.7 * nr + 0.4
        fig = _figure(3.4 * nc, height)
        fig.subplots_adjust(left=0.08, right=0.98, bottom=0.45 / height, top=1 - 0.7 / height, wspace=0.3,
                            hspace=0.7)
        for k, m in enumerate(hist):
            ax = fig.add_subplot(nr, nc, k + 1)
            v, bad = _values(cols[m])
            fin = v[np.isfinite(v)]
            if fin.size:
                lo, hi = float(fin.min()), float(fin.max())
                if hi - lo <= 1e-9 * max(abs(lo), abs(hi)):  # one value: one bar, readable ticks
                    half = 0.01 * abs(lo) if lo else 1.0
                    lo, hi = lo - half, hi + half
                ax.hist(fin, bins=min(30, max(5, int(np.sqrt(fin.size)) + 1)), range=(lo, hi), color="C0", alpha=0.8)
            else:
                ax.text(0.5, 0.5, "no finite value\n(not reached within the run)", ha="center", va="center",
                        fontsize=8, transform=ax.transAxes)
                ax.set_yticks([])
                ax.set_xticks([])
            ax.set_xlabel(_label(m), fontsize=8)
            ax.set_title(f"{fin.size} samples" + (f", {bad} not finite" if bad else ""), fontsize=8)
            ax.tick_params(labelsize=7)
        fig.suptitle(f"sweep of {len(body)} samples, {spec.case}, {spec.duration:g} s", fontsize=9)
        written.append(out / "hist.png")
        _save(fig, written[-1])
    for m in mnames:
        if m == "diverged":  # binary, and the status colours show it
            continue
        v, bad = _values(cols[m])
        if not np.isfinite(v).any():
            continue
        fig = _figure(3.0 * len(pnames) + 0.6, 2.8)
        fig.subplots_adjust(left=0.6 / (3.0 * len(pnames) + 0.6) + 0.04, right=0.98, bottom=0.2, top=0.86,
                            wspace=0.35)
        for k, p in enumerate(pnames):
            ax = fig.add_subplot(1, len(pnames), k + 1)
            x = np.asarray(cols[p], dtype=float)
            for st, color in STATUS_COLORS.items():
                sel = (status == st) & np.isfinite(v)
                if sel.any():
                    ax.scatter(x[sel], v[sel], s=8, color=color, label=st, alpha=0.7, linewidths=0)
            ax.set_xlabel(p, fontsize=8)
            if k == 0:
                ax.set_ylabel(_label(m), fontsize=8)
                ax.legend(fontsize=6, loc="best")
            ax.tick_params(labelsize=7)
        fig.suptitle(f"{_label(m)} against the varied parameters" + (f" ({bad} not finite, not drawn)" if bad
                                                                     else ""), fontsize=9)
        written.append(out / f"scatter_{m}.png")
        _save(fig, written[-1])
    if any(t is not None for t in trajs.values()):
        fig = _figure(6.4, 4.6)
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.93, hspace=0.12)
        ax1, ax2 = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)
        for label, traj in trajs.items():
            if traj is None:
                continue
            t = np.asarray(traj["t"], dtype=float)
            x = np.asarray(traj["x"], dtype=float).reshape(len(t), -1)
            ax1.plot(t, x[:, 0], label=label, lw=1.0)
            ax2.plot(t, np.asarray(traj["u"], dtype=float), label=label, lw=0.8)
        ref = spec.reference[0] if isinstance(spec.reference, tuple) else spec.reference  # joint 1's
        ax1.axhline(ref, color="k", ls=":", lw=1, label="reference")
        ax1.set_ylabel("hub angle theta (rad)")
        ax1.tick_params(labelbottom=False)
        ax1.legend(fontsize=7, loc="lower right")
        ax1.set_title("worst and median samples")
        ax2.set_ylabel("hub torque u (N m)")
        ax2.set_xlabel("time t (s)")
        for a in (ax1, ax2):
            a.grid(True, alpha=0.3)
        written.append(out / "trajectories.png")
        _save(fig, written[-1])
    return written
