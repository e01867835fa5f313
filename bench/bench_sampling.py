"""Accuracy of the sampled (ZOH) loop against the continuous loop, by control rate.

The sdre case of the paper's scenario on flm2 over 2 s: the continuous loop
(LSODA, control inside the integrator) is the reference; the sampled loop runs
on the compiled path at each rate. Reports the largest torque and hub-angle
differences at the recorded instants, or the divergence. Not a timing
benchmark: it documents why the default control rate is 10 kHz.

One run printed: 2 and 3 kHz diverge; the largest torque difference is 4.64 N m at 4 kHz, 0.108 at
5 kHz, 0.0038 at 10 kHz, 0.0020 at 20 kHz.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from flmgen.errors import SimulationError  # noqa: E402
from flmgen.model.loader import load_model  # noqa: E402
from flmgen.sim.loops import LoopOptions  # noqa: E402
from flmgen.sim.scenario import Scenario, run_case  # noqa: E402

RATES = (2000.0, 3000.0, 4000.0, 5000.0, 10000.0, 20000.0)


def main() -> None:
    compiled, reference_model = load_model("flm2", backend="c"), load_model("flm2")
    ref = run_case(reference_model, "sdre", Scenario(duration=2.0, solver="fast", loop="continuous"))
    print("sdre case, 2 s, sampled loop (C) vs continuous loop (LSODA)")
    print(f"{'rate (Hz)':>10} {'max |du| (N m)':>15} {'max |dtheta| (rad)':>19}")
    for rate in RATES:
        try:
            run = run_case(compiled, "sdre", Scenario(duration=2.0, solver="fast",
                                                      options=LoopOptions(control_rate_hz=rate)))
        except SimulationError as exc:
            print(f"{rate:>10.0f}  {str(exc).split('(')[0].strip()}")
            continue
        du = np.abs(run.u - ref.u).max()
        dth = np.abs(run.x[:, 0] - ref.x[:, 0]).max()
        print(f"{rate:>10.0f} {du:>15.4f} {dth:>19.2e}")


if __name__ == "__main__":
    main()
