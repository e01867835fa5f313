"""What each optional physics feature does to the Table 1 beam.

For each feature: the flexible frequencies of the model linearised at rest (about hanging with
gravity), the damping ratios of its eigenvalues, and the paper's scenario (sdre case, 1.57 rad,
8 s) on the compiled path: settling time, peak torque, vibration decay and peak tip deflection.
Models are derived into .cache/bench-features (reused when their inputs are unchanged).

Printed (N = 2, clamped-free; the pendulum mode at 0.639 Hz about hanging left out)::

    model                        flexible (Hz)     damping ratios   settle  peak u   decay d1/d2  peak tip
    plain (flm2)                 13.4042, 36.6882  0, 0             3.92 s  5.622    1.52 / 1.40  66.5 mm
    payload 0.1 kg + 1e-4 kg m2   9.7862, 33.3106  0, 0             3.93 s  5.622    1.83 / 1.70  107.8 mm
    modal damping zeta = 0.01    13.4042, 36.6882  0.0297, 0.0481   3.92 s  5.622    1.51 / 1.26  66.0 mm
    Kelvin-Voigt c = 1.5e-3 s    13.4042, 36.6882  0.0632, 0.1729   3.92 s  5.622    1.51 / 0.34  65.4 mm
    foreshortening               13.4042, 36.6882  0, 0             3.92 s  5.622    1.52 / 1.40  66.3 mm
    gravity, no foreshortening   13.2782, 36.4521  0, 0             3.90 s  5.660    1.87 / 1.55  68.5 mm
    gravity + foreshortening     13.4856, 36.7302  0, 0             3.90 s  5.660    1.99 / 1.54  66.6 mm

Modal ratios act on the assumed-mode (cantilever) coordinates, so the ratios of the hub-beam modes
differ from them; Kelvin-Voigt damping is proportional (every mode's ratio is c omega_k / 2). At rest
foreshortening changes nothing (the stiffening is proportional to theta'^2); over the scenario's
spin-up it lowers the peak tip deflection by 0.2 mm. About a steady spin with the hub free it
matters (FE reference of ``tests/physics_refs.py``, first flexible frequency): 10 rad/s 12.16 Hz
without and 13.83 Hz with foreshortening, 20 rad/s 3.90 Hz against 15.05 Hz. Without
foreshortening gravity carries no tension stiffening, so about the hanging state the flexible
frequencies fall instead of rising: use foreshortening with gravity.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from flmgen.derive.api import derive_model  # noqa: E402
from flmgen.derive.spec.parse import arm_from_mapping  # noqa: E402
from flmgen.model.loader import load_model  # noqa: E402
from flmgen.sim.metrics import run_metrics  # noqa: E402
from flmgen.sim.scenario import Scenario, run_case  # noqa: E402

BASE = {"beam": {"length": 0.9, "width": 0.0032, "height": 0.019, "youngs_modulus": 71e9, "density": 2710.0,
                 "second_moment": 5.253e-11}, "hub": {"inertia": 5.8598e-4}}
VARIANTS = {
    "plain (`flm2`)": {},
    "payload 0.1 kg + 1e-4 kg m²": {"payload": {"mass": 0.1, "inertia": 1e-4}},
    "modal damping ζ = 0.01": {"damping": {"modal_ratios": [0.01, 0.01]}},
    "Kelvin–Voigt c = 1.5e-3 s": {"damping": {"kelvin_voigt": 1.5e-3}},
    "foreshortening": {"options": {"foreshortening": True}},
    "gravity, no foreshortening": {"gravity": {"g": 9.81}},
    "gravity + foreshortening": {"gravity": {"g": 9.81}, "options": {"foreshortening": True}},
}


def main() -> None:
    out = Path(__file__).resolve().parents[1] / ".cache" / "bench-features"
    print("| model | flexible frequencies (Hz) | damping ratios | settle (s) | peak u (N m) | δ1 / δ2 decay (s) "
          "| peak tip deflection (mm) |")
    print("|---|---|---|---|---|---|---|")
    for i, (label, extra) in enumerate(VARIANTS.items()):
        params = arm_from_mapping({**BASE, **extra}, label)
        folder = derive_model(2, params, name=f"feature{i}", out_dir=out).folder
        model = load_model(folder, "c")
        A = model.linearize()[0]
        ev = np.linalg.eigvals(A)
        ev = sorted((e for e in ev if e.imag > 1e-6), key=abs)
        flex = ev[-model.n_modes:]  # with gravity the slowest pair is the pendulum
        zeta = [max(0.0, -e.real / abs(e)) for e in flex]
        m = run_metrics(run_case(model, "sdre", Scenario(solver="fast")), model)
        decay = " / ".join("-" if v is None or not np.isfinite(v) else f"{v:.2f}" for v in m["vibration_decay_s"].values())
        print(f"| {label} | {', '.join(f'{f:.4f}' for f in model.natural_frequencies_hz)} | "
              f"{', '.join('0' if z < 5e-5 else f'{z:.4f}' for z in zeta)} | {m['settling_time_s']:.2f} | "
              f"{m['peak_torque_Nm']:.3f} | {decay} | {1e3 * m['peak_tip_deflection_m']:.1f} |", flush=True)


if __name__ == "__main__":
    sys.exit(main())
