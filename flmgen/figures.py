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

A figure is written only when its cases were run (and, for the mode figures,
when the model has that mode). The filter figures show the true responses of
both cases and, in a lower panel, the estimation error (estimate - true).
"""

from __future__ import annotations

from pathlib import Path

LABELS = {
    "sdre": "SDRE (full state)",
    "kf-hub": "KF, hub angle measured (i)",
    "kf-full": "KF, hub angle + modes measured (ii)",
}
COLORS = {"sdre": "C0", "kf-hub": "C1", "kf-full": "C2"}


def _figure(title: str, ylabel: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6), dpi=120)
    ax.set_title(title)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _figure2(title: str, ylabel: str):
    """A response panel over a smaller estimation-error panel sharing the time axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(6.4, 4.6), dpi=120, sharex=True,
                                     gridspec_kw={"height_ratios": [3, 1]})
    ax.set_title(title)
    ax.set_ylabel(ylabel)
    ax_err.set_xlabel("time t (s)")
    for a in (ax, ax_err):
        a.grid(True, alpha=0.3)
    return fig, (ax, ax_err)


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_figures(runs: dict, out: Path, model=None) -> list[Path]:
    """Write the figures for the available *runs* (case -> Run) into *out*; return the paths."""
    out = Path(out)
    written: list[Path] = []
    sd = runs.get("sdre")
    if sd is not None:
        n_modes = (len(sd.state_names) - 2) // 2
        fig, ax = _figure("Control input (SDRE)", "hub torque u (N m)")
        ax.plot(sd.t, sd.u, color=COLORS["sdre"])
        written.append(out / "fig2_control_input.png")
        _save(fig, written[-1])
        fig, ax = _figure("Hub angle (SDRE)", "hub angle theta (rad)")
        ax.plot(sd.t, sd.x[:, 0], color=COLORS["sdre"], label="theta")
        ax.axhline(sd.x_ref[0], color="k", ls=":", lw=1, label="reference")
        ax.legend(loc="lower right")
        written.append(out / "fig3_hub_angle.png")
        _save(fig, written[-1])
        for i, num in ((1, 4), (2, 5)):
            if i > n_modes:
                continue
            fig, ax = _figure(f"Mode {i} of vibration (SDRE)", f"modal coordinate delta_{i} (m)")
            ax.plot(sd.t, sd.x[:, 2 * i], color=COLORS["sdre"])
            written.append(out / f"fig{num}_mode{i}.png")
            _save(fig, written[-1])
    kf = {c: runs[c] for c in ("kf-hub", "kf-full") if c in runs}
    if kf:
        any_run = next(iter(kf.values()))
        n_modes = (len(any_run.state_names) - 2) // 2
        panels = [(0, 6, "Hub angle (Kalman filter based SDRE)", "hub angle theta (rad)", "hub_angle")]
        panels += [
            (2 * i, 6 + i, f"Mode {i} of vibration (Kalman filter based SDRE)", f"modal coordinate delta_{i} (m)",
             f"mode{i}")
            for i in (1, 2)
            if i <= n_modes
        ]
        for col, num, title, ylabel, stem in panels:
            fig, (ax, ax_err) = _figure2(title, ylabel)
            for case, run in kf.items():
                style = {"lw": 2.0, "alpha": 0.7} if case == "kf-hub" else {"lw": 1.0, "ls": "--"}
                ax.plot(run.t, run.x[:, col], color=COLORS[case], label=LABELS[case], **style)
                if run.xhat is not None:
                    ax_err.plot(run.t, run.xhat[:, col] - run.x[:, col], color=COLORS[case], lw=0.8, label=case)
            if col == 0:
                ax.axhline(any_run.x_ref[0], color="k", ls=":", lw=1, label="reference")
            ax.legend(loc="best", fontsize=7)
            ax_err.set_ylabel("estimate - true", fontsize=8)
            ax_err.legend(loc="upper right", fontsize=6)
            written.append(out / f"fig{num}_kf_{stem}.png")
            _save(fig, written[-1])
    return written
