"""The Section 6 scenario on the paper's printed model and on a derived model, side by side.

:func:`run_comparison` runs the same :class:`flmgen.sim.scenario.Scenario` cases
on the ``paper`` preset (eq. 10 as printed) and on a derived model (default
``flm2``); :func:`write_comparison` writes, into one folder,

* ``<model>/<case>.csv`` and ``<model>/metrics.json`` (the scenario's own outputs),
* ``metrics.json`` (both models) and ``metrics.txt`` (:func:`format_comparison`),
* ``cmp_<case>.png``: u, theta, y = theta + v(L)/L (eq. 9), v(L), delta_1, delta_2
  of both models overlaid.

With ``backend="c"`` and a scenario with ``solver="fast"`` every case of both
models runs in the compiled closed loop (:mod:`flmgen.sim.compiled_loop`); the printed
model, which has no generated folder, goes through its C transcription
(:mod:`flmgen.paper.compiled`). The default ``backend="numpy"`` is the Python
reference path.

The modal coordinates of the two models are not comparable one to one: the
printed model's shapes have phi_i(L) < 0 and an unstated normalisation (see
``flmgen audit-paper``), so the tip deflection v(L) and the output y are the
physically comparable traces.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from flmgen.errors import ParameterError

PAPER = "paper"
#: (label, metrics key, sub-key or None, format)
ROWS = (
    ("settling time (s), 2 % band", "settling_time_s", None, "{:.3f}"),
    ("overshoot (%)", "overshoot_pct", None, "{:.2f}"),
    ("peak torque (N m)", "peak_torque_Nm", None, "{:.3f}"),
    ("peak |v(L)| (mm)", "peak_tip_deflection_m", None, "mm"),
    ("peak |delta_1| (mm, own normalisation)", "peak_delta_m", "delta1", "mm"),
    ("peak |delta_2| (mm, own normalisation)", "peak_delta_m", "delta2", "mm"),
    ("delta_1 decay (s) [1]", "vibration_decay_s", "delta1", "{:.3f}"),
    ("delta_2 decay (s) [1]", "vibration_decay_s", "delta2", "{:.3f}"),
    ("estimation rms theta (rad)", "estimation_rms", "theta", "{:.2e}"),
    ("CARE solves / failures", "care_solves", None, "care"),
    ("wall time (s)", "wall_s", None, "{:.1f}"),
)
#: Printed under the table.
NOTES = ("[1] time after which |delta_i| stays within the larger of 2 % of its peak and 5 x its steady-state "
         "rms (flmgen.sim.metrics.decay_time); '-' = it does not decay within the run (null in metrics.json).")
BACKENDS = ("numpy", "c")


def load_for_comparison(name: str, backend: str = "numpy"):
    """Load model *name* with *backend*; the ``paper`` preset with ``"c"`` is its C transcription
    (:func:`flmgen.paper.compiled.compiled_paper_model`)."""
    from flmgen.model.loader import load_model

    if backend not in BACKENDS:
        raise ParameterError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if name == PAPER and backend == "c":
        from flmgen.paper.compiled import compiled_paper_model

        return compiled_paper_model(load_model(PAPER))
    return load_model(name, backend=backend)


def run_comparison(
    models: Sequence[str] = (PAPER, "flm2"),
    cases: Sequence[str] = ("sdre", "kf-hub", "kf-full"),
    scenario=None,
    progress: Callable[[str, str, float], None] | None = None,
    backend: str = "numpy",
) -> tuple[dict, dict]:
    """Run *cases* of the scenario on each of *models*.

    Parameters
    ----------
    models : sequence of str
        Model names (at least two, different); ``"paper"`` is the printed model.
    cases : sequence of str
    scenario : flmgen.sim.scenario.Scenario, optional
        Its ``solver`` picks the CARE solver; with ``solver="fast"`` and
        ``backend="c"`` every case runs in the compiled closed loop.
    progress : callable(model, case, fraction), optional
    backend : {"numpy", "c"}
        Backend of every model (the paper preset's "c" backend is its C
        transcription, :mod:`flmgen.paper.compiled`).

    Returns
    -------
    (models, runs) : dict name -> :class:`flmgen.model.loader.Model`, dict name -> {case: Run}
    """
    from flmgen.sim.scenario import Scenario, run_scenario

    scenario = scenario or Scenario()
    if len(set(models)) != len(models) or len(models) < 2:
        raise ParameterError(f"compare at least two different models, got {list(models)}")
    loaded = {name: load_for_comparison(name, backend) for name in models}
    runs = {}
    for name, model in loaded.items():
        cb = (lambda case, frac, n=name: progress(n, case, frac)) if progress else None
        runs[name] = run_scenario(model, tuple(cases), scenario, cb)
    return loaded, runs


def comparison_metrics(models: dict, runs: dict, scenario) -> dict:
    """``{"scenario": ..., "models": {name: scenario metrics}}`` (JSON-ready)."""
    from flmgen.sim.scenario import scenario_metrics

    per = {name: scenario_metrics(models[name], runs[name], scenario) for name in models}
    return {"scenario": next(iter(per.values()))["scenario"], "models": {n: {k: v for k, v in m.items() if k != "scenario"}
                                                                          for n, m in per.items()}}


def _cell(m: dict, key: str, sub: str | None, fmt: str) -> str:
    v = m.get(key)
    if sub is not None:
        v = v.get(sub) if isinstance(v, dict) else None
    if fmt == "care":
        return f"{m.get('care_solves', 0)}/{m.get('care_failures', 0)}"
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{1e3 * v:.3f}" if fmt == "mm" else fmt.format(v)


def format_comparison(metrics: dict) -> str:
    """Plain-text table: one row per metric, one column per (case, model)."""
    names = list(metrics["models"])
    cases = list(next(iter(metrics["models"].values()))["cases"])
    head = ["metric"] + [f"{c}: {n}" for c in cases for n in names]
    rows = [head]
    freq = ["natural frequencies (Hz)"] + [
        "/".join(f"{f:.2f}" for f in metrics["models"][n]["model"]["natural_frequencies_hz"]) for _c in cases for n in names
    ]
    rows.append(freq)
    for label, key, sub, fmt in ROWS:
        row = [label] + [_cell(metrics["models"][n]["cases"][c], key, sub, fmt) for c in cases for n in names]
        if any(cell != "-" for cell in row[1:]):
            rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    table = "\n".join("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
                      for r in rows)
    return table + "\n" + NOTES


def _plot_case(case: str, models: dict, runs: dict, path: Path) -> None:
    """Six panels of both models overlaid (see the module docstring), written to *path*.

    Drawn like :mod:`flmgen.plots.figures`: matplotlib's object API, a fixed layout,
    series decimated to the pixel resolution, :func:`flmgen.plots.figures.write_png`.
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from flmgen.plots.figures import decimate, write_png

    dpi = 110
    fig = Figure(figsize=(13, 6.4), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3, sharex=True, gridspec_kw={"left": 0.05, "right": 0.99, "bottom": 0.08,
                                                        "top": 0.90, "wspace": 0.22, "hspace": 0.16})
    columns = int(np.ceil(axes[0, 0].get_position().width * 13 * dpi))
    panels = [
        ("hub torque u (N m)", lambda m, r: r.u[:, 0]),
        ("hub angle theta (rad)", lambda m, r: r.x[:, 0]),
        ("output y = theta + v(L)/L (rad)", lambda m, r: m.output(r.x.T)[0]),
        ("tip deflection v(L) (mm)", lambda m, r: 1e3 * m.tip_deflection(r.x.T)[0]),
        ("delta_1 (mm, own normalisation)", lambda m, r: 1e3 * r.x[:, 2]),
        ("delta_2 (mm, own normalisation)", lambda m, r: 1e3 * r.x[:, 4]),
    ]
    styles = ["-", "--", ":", "-."]
    for ax, (title, get) in zip(axes.ravel(), panels):
        for k, (name, model) in enumerate(models.items()):
            run = runs[name][case]
            label = f"{name} ({'printed eq. 10' if name == PAPER else model.mode_family})"
            ax.plot(*decimate(run.t, np.asarray(get(model, run)), 2 * columns), ls=styles[k % len(styles)], lw=1.2,
                    label=label)
        ax.set_title(title, fontsize=9)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("time t (s)")
    axes[0, 0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"Section 6 scenario, case {case}: printed model vs derived model", fontsize=10)
    fig.canvas.draw()
    write_png(path, np.asarray(fig.canvas.buffer_rgba()))


def write_comparison(models: dict, runs: dict, scenario, out: Path, figures: bool = True) -> dict:
    """Write the comparison folder *out* (see the module docstring); return the combined metrics."""
    from flmgen.atomic import atomic_folder
    from flmgen.sim.scenario import write_outputs

    with atomic_folder(out, "flmgen compare-paper") as tmp:
        for name, model in models.items():
            write_outputs(model, runs[name], scenario, tmp / name, figures=False, what="flmgen compare-paper")
        metrics = comparison_metrics(models, runs, scenario)
        (tmp / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        (tmp / "metrics.txt").write_text(format_comparison(metrics) + "\n")
        if figures:
            for case in next(iter(runs.values())):
                _plot_case(case, models, runs, tmp / f"cmp_{case}.png")
    return metrics

