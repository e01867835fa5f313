# STAND-IN: replaced by branch param at merge
"""Per-sample closed-loop runner (stand-in with the API of branch ``param``).

This stand-in runs the existing compiled closed loop (:mod:`flmgen.scenario`
on the C backend, :mod:`flmgen.fastloop`) of a committed, non-parametric
model. It honours *case*, *duration*, *reference* and *seed*; parameter
values cannot change a non-parametric model, so they are validated (known
names, finite, non-negative) and otherwise ignored.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

from flmgen.errors import FlmgenError, ParameterError, SimulationError

#: parameter names the runner accepts (derive/params.py's scalar fields)
KNOWN = ("length", "width", "height", "youngs_modulus", "density", "second_moment", "hub_inertia",
         "payload_mass", "payload_inertia", "kelvin_voigt", "gravity")


class ParamLoop:
    """The compiled closed loop of one model folder (loaded once per process by :func:`load`)."""

    def __init__(self, model_dir: Path):
        from flmgen.model import load_model

        self.model_dir = Path(model_dir)
        self.model = load_model(self.model_dir, backend="c")
        self.n_modes = int(self.model.n_modes)

    def run(self, params: dict[str, float], *, case: str = "kf-full", duration: float = 2.0,
            reference: float = math.pi / 2, seed: int = 0, keep_trajectory: bool = False) -> dict:
        """Run one sample; see the module docstring. Returns status, message, metrics, trajectory."""
        from flmgen.metrics import run_metrics
        from flmgen.scenario import Scenario, run_case

        nan = float("nan")
        empty = {"settling_time": nan, "overshoot": nan, "peak_torque": nan,
                 **{f"decay_{k + 1}": nan for k in range(self.n_modes)},
                 "estimation_rms": nan, "care_failures": nan, "diverged": 0}
        for key, value in params.items():
            if key not in KNOWN or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                return {"status": "invalid_params", "message": f"parameter {key!r} = {value!r} is not accepted",
                        "metrics": empty, "trajectory": None}
        try:
            run = run_case(self.model, case, Scenario(duration=duration, reference=reference, seed=seed,
                                                      solver="fast"))
        except SimulationError as exc:
            status = "diverged" if "diverged" in str(exc) or "non-finite" in str(exc) else "care_failed"
            return {"status": status, "message": str(exc),
                    "metrics": {**empty, "diverged": int(status == "diverged")}, "trajectory": None}
        except ParameterError as exc:
            return {"status": "invalid_params", "message": str(exc), "metrics": empty, "trajectory": None}
        except FlmgenError as exc:
            return {"status": "care_failed", "message": str(exc), "metrics": empty, "trajectory": None}
        m = run_metrics(run, self.model)
        names = run.state_names
        est = nan
        if run.xhat is not None:
            est = float(np.sqrt(np.mean((run.xhat[:, 0] - run.x[:, 0]) ** 2)))
        metrics = {"settling_time": m["settling_time_s"], "overshoot": m["overshoot_pct"],
                   "peak_torque": m["peak_torque_Nm"],
                   **{f"decay_{k + 1}": m["vibration_decay_s"][names[2 + 2 * k]] for k in range(self.n_modes)},
                   "estimation_rms": est, "care_failures": int(m["care_failures"]), "diverged": 0}
        traj = None
        if keep_trajectory:
            traj = {"t": run.t.copy(), "x": run.x.copy(), "u": run.u.copy(),
                    "xhat": None if run.xhat is None else run.xhat.copy()}
        return {"status": "ok", "message": "", "metrics": metrics, "trajectory": traj}


@functools.lru_cache(maxsize=8)
def _load(model_dir: str) -> ParamLoop:
    return ParamLoop(Path(model_dir))


def load(model_dir: Path) -> ParamLoop:
    """The runner of *model_dir*, cached per process."""
    return _load(str(Path(model_dir).resolve()))
