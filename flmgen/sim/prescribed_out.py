"""What ``flmgen simulate --motion`` writes: ``prescribed.csv``, ``run.json`` and ``prescribed.png``, atomically.

``prescribed.csv``
    Columns ``t`` (s), the model's ``STATE_NAMES`` (the driven columns the prescribed motion: the joint angles,
    the rotor angles of elastic joints) and one input column per joint named by ``INPUT_NAMES``: the torque
    at its driven coordinate (N m), or a DC motor's armature voltage (V); 10 significant digits.
``run.json``
    The model (name, folder, source hash), the motion's text, the duration and output step, the peak tip
    deflection per link and peak torque per joint, and ``"incomplete": true`` with ``"stopped": {"t_s",
    "reason", "kind"}`` when the run stopped early (its rows up to the stop are in the CSV).
``prescribed.png``
    Joint rates, tip deflections and torques against time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from flmgen.atomic import atomic_folder
from flmgen.errors import ModelValidityError, SimulationError
from flmgen.sim.prescribed import PrescribedRun


def run_table(run: PrescribedRun) -> tuple[list[str], np.ndarray]:
    """``(header, rows (K, 1 + NS + NU))`` of ``prescribed.csv``."""
    header = ["t", *run.state_names, *run.input_names]
    return header, np.column_stack([run.t, run.x, run.torque if run.u is None else run.u])


def summary(model, run: PrescribedRun, duration: float, dt: float, stopped: SimulationError | None) -> dict:
    """The ``run.json`` document."""
    tips = np.asarray(model.tip_deflection(run.x.T), dtype=float).reshape(model.n_links, -1)
    doc = {
        "model": {"name": model.name, "path": None if model.folder is None else str(Path(model.folder).resolve()),
                  "source_hash": model.source_hash},
        "motion": run.motion, "duration_s": float(duration), "dt_s": float(dt), "rows": int(run.t.size),
        "peak_tip_deflection_m": [float(np.abs(v).max()) for v in tips],
        "peak_torque_Nm": [float(np.abs(v).max()) for v in run.torque.T],
        "incomplete": stopped is not None,
    }
    if stopped is not None:
        doc["stopped"] = {"t_s": float(run.t[-1]) if getattr(stopped, "t", None) is None else float(stopped.t),
                          "reason": str(stopped),
                          "kind": "validity" if isinstance(stopped, ModelValidityError) else "stopped"}
    return doc


def figure(model, run: PrescribedRun, path: Path) -> None:
    """``prescribed.png``: joint rates, tip deflections and torques against time."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    lay = model.layout
    fig = Figure(figsize=(7.0, 7.5), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    # the driven rates (the motion's: a rotor's for an elastic joint), then the link rates that follow them
    for i in dict.fromkeys([*lay.encoder_states, *lay.joint_states]):
        axes[0].plot(run.t, run.x[:, i + 1], label=run.state_names[i + 1])
    axes[0].set_ylabel("joint rate (rad/s)")
    tips = np.asarray(model.tip_deflection(run.x.T), dtype=float).reshape(model.n_links, -1)
    for k, v in enumerate(tips):
        axes[1].plot(run.t, v, label=f"link {k + 1}")
    axes[1].set_ylabel("tip deflection v(L) (m)")
    for j, name in enumerate(run.input_names):
        axes[2].plot(run.t, run.torque[:, j], label=name)
    axes[2].set_ylabel("torque (N m)")
    axes[2].set_xlabel("t (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    fig.suptitle(f"{model.name}: prescribed motion {run.motion}")
    fig.savefig(path)


def write_prescribed(model, run: PrescribedRun, out: Path, duration: float, dt: float, figures: bool = True,
                     stopped: SimulationError | None = None, what: str = "flmgen simulate") -> dict:
    """Write ``prescribed.csv``, ``run.json`` (returned) and, with *figures*, ``prescribed.png`` into *out*,
    replacing it whole (:func:`flmgen.atomic.atomic_folder`)."""
    doc = summary(model, run, duration, dt, stopped)
    with atomic_folder(out, what) as tmp:
        header, rows = run_table(run)
        np.savetxt(tmp / "prescribed.csv", rows, delimiter=",", header=",".join(header), comments="", fmt="%.10g")
        (tmp / "run.json").write_text(json.dumps(doc, indent=2) + "\n")
        if figures:
            figure(model, run, tmp / "prescribed.png")
    return doc
