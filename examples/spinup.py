"""The spin-up of Kane, Ryan and Banerjee (1987), with and without foreshortening: results/spinup.png.

Derives examples/spinup.toml twice (two modes; ``[options] foreshortening`` true and false) into
results/models/, prescribes the hub angle theta(t) (rate 6 rad/s reached in 15 s, then held) for 20 s
and draws the tip deflection of both. Without foreshortening the linear model has no centrifugal
stiffening: once the rate exceeds the beam's first clamped bending frequency (3.80 rad/s) its bending
stiffness is gone and the deflection grows until the run stops (a modal coordinate above half the
link's length); with it the deflection peaks near -0.57 m and settles at the steady rate.

    .venv/bin/python examples/spinup.py [OUT_FOLDER]     # default: results
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from flmgen.derive.api import derive_model
from flmgen.errors import SimulationError
from flmgen.model.loader import load_model
from flmgen.sim.motion import parse_motion
from flmgen.sim.prescribed import prescribed

HERE = Path(__file__).resolve().parent
MOTION = "spinup:rate=6,ramp=15"
DURATION, DT = 20.0, 0.02
#: first clamped-free bending frequency of the beam, rad/s: 1.8751^2 sqrt(EI / (rho A L^4))
OMEGA_1 = 1.8751**2 * np.sqrt(14000.0 / (1.2 * 10.0**4))


def runs(out: Path) -> dict:
    """``{"with": (model, run, stop), "without": ...}``: each run to its end or to its stop (then *stop*
    is the error's message)."""
    text = (HERE / "spinup.toml").read_text()
    models = out / "models"
    models.mkdir(parents=True, exist_ok=True)
    result = {}
    for label, flag in (("with", "true"), ("without", "false")):
        toml = models / f"spinup_{label}.toml"
        toml.write_text(text.replace("foreshortening = true", f"foreshortening = {flag}"))
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*are width and height swapped")
            folder = derive_model(2, params=toml, name=f"spinup_{label}", out_dir=models).folder
        model = load_model(folder)
        try:
            run, stop = prescribed(model, parse_motion(MOTION, 1), DURATION, DT), None
        except SimulationError as exc:
            run, stop = exc.partial, str(exc)
        result[label] = (model, run, stop)
    return result


def draw(result: dict, path: Path) -> None:
    """The figure: the hub rate, the tip deflection (linear axis) and its magnitude (log axis)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 8.0), dpi=100)
    FigureCanvasAgg(fig)
    ax_rate, ax_tip, ax_log = fig.subplots(3, 1, sharex=True)
    model, run, _ = result["with"]
    ax_rate.plot(run.t, run.x[:, 1], color="k")
    ax_rate.axhline(OMEGA_1, color="0.5", ls=":", label=f"first clamped bending frequency {OMEGA_1:.2f} rad/s")
    ax_rate.set_ylabel("hub rate (rad/s)")
    ax_rate.legend(loc="lower right", fontsize="small")
    styles = {"with": ("C0", "with foreshortening (stiffened)"), "without": ("C3", "without (linear model)")}
    for label, (model, run, stop) in result.items():
        color, name = styles[label]
        v = np.asarray(model.tip_deflection(run.x.T), dtype=float).ravel()
        end = f", diverged: stopped at t = {run.t[-1]:.1f} s" if stop else ""
        ax_tip.plot(run.t, v, color=color, label=name + end)
        ax_log.semilogy(run.t[1:], np.abs(v[1:]), color=color, label=name)
    ax_tip.set_ylim(-1.5, 0.5)
    ax_tip.set_ylabel("tip deflection v(L) (m)")
    ax_tip.legend(loc="lower left", fontsize="small")
    ax_log.set_ylabel("|v(L)| (m)")
    ax_log.set_ylim(1e-4, 20.0)
    ax_log.set_xlabel("t (s)")
    for ax in (ax_rate, ax_tip, ax_log):
        ax.grid(True, alpha=0.3)
    fig.suptitle("Spin-up (Kane, Ryan and Banerjee 1987): L = 10 m, rho A = 1.2 kg/m, EI = 14 000 N m^2,\n"
                 "6 rad/s reached in 15 s, two assumed modes", fontsize="medium")
    fig.savefig(path)


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else Path("results")
    result = runs(out)
    path = out / "spinup.png"
    draw(result, path)
    for label, (model, run, stop) in result.items():
        v = np.asarray(model.tip_deflection(run.x.T), dtype=float).ravel()
        state = f"stopped at t = {run.t[-1]:.2f} s ({stop})" if stop else f"ran {DURATION:g} s"
        print(f"{label} foreshortening: peak |v(L)| = {np.abs(v).max():.4g} m, {state}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
