"""Figures 2-8 of a scenario run: ``flmgen.plots.figures.write_figures`` vs the former implementation.

The former implementation (pyplot, a new figure per file, ``tight_layout``,
every recorded sample drawn, Pillow's PNG encoder) is kept below as
:func:`old_write_figures` and timed in the same run on the same recorded runs.
Two inputs: the default scenario (8 s recorded at 500 Hz, 4001 samples per
series) and a 2 s scenario recorded at 10 kHz (20001 samples). Both timings
are medians of REPEATS calls, wall time and CPU time of this process; the
first call (matplotlib's import, font loading) is made before the timing. The
PNGs of both versions are written to .cache/bench-figures/{old,new}/ to be
looked at side by side.

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
8 s recorded at 500 Hz 0.83 s -> 0.54 s; 2 s recorded at 10 kHz (20 001 points per series)
1.00 s -> 0.46 s (2.2x); a fresh process including the matplotlib import 1.09 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from flmgen.model.loader import load_model  # noqa: E402
from flmgen.plots.figures import write_figures  # noqa: E402
from flmgen.sim.loops import LoopOptions  # noqa: E402
from flmgen.sim.scenario import CASES, Scenario, run_scenario  # noqa: E402

REPEATS = 7
OUT = Path(__file__).resolve().parents[1] / ".cache" / "bench-figures"
LABELS = {
    "sdre": "SDRE (full state)",
    "kf-hub": "KF, hub angle measured (i)",
    "kf-full": "KF, hub angle + modes measured (ii)",
}
COLORS = {"sdre": "C0", "kf-hub": "C1", "kf-full": "C2"}


# --- the former flmgen/plots/figures.py, verbatim but for the name -------------------------------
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


def old_write_figures(runs: dict, out: Path, model=None) -> list[Path]:
    """flmgen.plots.figures.write_figures before the speed-up (pyplot, tight_layout, full series)."""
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

# --- timing ------------------------------------------------------------------------------
def timed(fn) -> tuple[float, float]:
    """Median wall and CPU time of REPEATS calls of *fn* (s)."""
    wall, cpu = [], []
    for _ in range(REPEATS):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def cold_start() -> float:
    """Wall time of a fresh interpreter importing flmgen.plots.figures and drawing one figure set (s)."""
    code = ("import time, pickle, sys; t0 = time.perf_counter(); from flmgen.plots.figures import write_figures; "
            "runs, model = pickle.load(open(sys.argv[1], 'rb')); write_figures(runs, sys.argv[2], model); "
            "print(time.perf_counter() - t0)")
    return float(subprocess.run([sys.executable, "-c", code, str(OUT / "runs.pkl"), str(OUT / "cold")],
                                capture_output=True, text=True, check=True).stdout)


def main() -> None:
    import pickle
    from types import SimpleNamespace

    model = load_model("flm2", backend="c")
    inputs = {
        "8 s at 500 Hz (default)": Scenario(solver="fast"),
        "2 s at 10 kHz": Scenario(solver="fast", duration=2.0, options=LoopOptions(record_rate_hz=10000.0)),
    }
    print(f"write_figures: all 7 figures of the {len(CASES)} cases, model flm2; median of {REPEATS}")
    print(f"{'recorded runs':<26} {'samples':>8} {'old wall':>9} {'new wall':>9} {'old cpu':>8} {'new cpu':>8} "
          f"{'speed-up':>9}")
    for k, (label, scen) in enumerate(inputs.items()):
        runs = run_scenario(model, CASES, scen)
        for d in ("old", "new", "cold"):
            (OUT / f"{k}" / d).mkdir(parents=True, exist_ok=True)
        old_write_figures(runs, OUT / f"{k}" / "old", model)
        write_figures(runs, OUT / f"{k}" / "new", model)
        ow, oc = timed(lambda: old_write_figures(runs, OUT / f"{k}" / "old", model))
        nw, nc = timed(lambda: write_figures(runs, OUT / f"{k}" / "new", model))
        print(f"{label:<26} {len(runs['sdre'].t):>8} {ow:>9.3f} {nw:>9.3f} {oc:>8.3f} {nc:>8.3f} {ow / nw:>8.1f}x")
        if k == 0:
            light = SimpleNamespace(name=model.name, natural_frequencies_hz=model.natural_frequencies_hz)
            (OUT / "cold").mkdir(parents=True, exist_ok=True)
            pickle.dump((runs, light), open(OUT / "runs.pkl", "wb"))
    print(f"fresh process, import + 7 figures (default runs): {cold_start():.3f} s wall")
    print(f"PNGs: {OUT}/<0|1>/<old|new>/")


if __name__ == "__main__":
    main()
