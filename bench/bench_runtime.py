"""Runtime benchmark: SDRE / Kalman gains and closed-loop runs, scipy CARE vs the fast C solver.

Run as ``python bench/bench_runtime.py`` (from the repository root). Prints, for each
operation, the median over repeats and the ratio against the scipy baseline measured
in the same run. Single-threaded BLAS (OPENBLAS_NUM_THREADS=1) as in the runtime.

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
the Python SDRE gain with validation 957 us with scipy, 85 us with the fast solver (11x); the
continuous loop, sdre case, 1 s: 2.57 s -> 0.38 s; the sampled loop, kf-full, 0.1 s: 1.65 s -> 0.34 s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


import numpy as np  # noqa: E402
from _timing import median_time  # noqa: E402

from flmgen.control.care_policy import resolve_solver  # noqa: E402
from flmgen.control.kalman import SDREKalmanFilter  # noqa: E402
from flmgen.control.sdre import SDRERegulator  # noqa: E402
from flmgen.model.loader import load_model  # noqa: E402
from flmgen.sim.loops import run_continuous  # noqa: E402
from flmgen.sim.scenario import Scenario, run_case  # noqa: E402


def main() -> None:
    model = load_model("flm2")
    solvers = ["scipy"] + (["fast"] if resolve_solver("auto") == "auto" else [])
    rng = np.random.default_rng(0)
    states = [rng.uniform(-1, 1, 6) * np.array([1.5, 3.0, 0.03, 1.0, 0.002, 0.2]) for _ in range(50)]
    x_ref = np.zeros(6)
    x_ref[0] = 1.57
    rows = []  # (operation, solver, seconds, unit)
    for solver in solvers:
        reg = SDRERegulator(model, solver=solver)
        kf = SDREKalmanFilter(model, "kf-full", solver=solver)
        reg_data, kf_data = reg.new_data(), kf.new_data()  # one run's workspaces (warm starts)
        it = iter(range(10**9))

        def reg_gain():
            reg.gain(states[next(it) % 50], x_ref, reg_data)

        def kf_gain():
            kf.gain(states[next(it) % 50], kf_data)

        rows.append(("SDRE gain (CARE + checks)", solver, median_time(reg_gain, 5, 200), "us/call"))
        rows.append(("Kalman gain kf-full", solver, median_time(kf_gain, 5, 200), "us/call"))

        def cont():
            run_continuous(model, SDRERegulator(model, solver=solver), x_ref, 1.0)

        rows.append(("continuous loop, sdre, 1 s", solver, median_time(cont, 3, 1), "s"))

        def sampled():
            run_case(model, "kf-full", Scenario(duration=0.1, solver=solver))

        rows.append(("sampled loop 10 kHz, kf-full, 0.1 s", solver, median_time(sampled, 3, 1), "s"))
    base = {op: t for op, s, t, _ in rows if s == "scipy"}
    print(f"{'operation':40s} {'solver':7s} {'median':>12s} {'vs scipy':>9s}")
    for op, solver, t, unit in rows:
        val = t * 1e6 if unit == "us/call" else t
        print(f"{op:40s} {solver:7s} {val:9.2f} {unit:7s} {base[op] / t:8.2f}x")


if __name__ == "__main__":
    main()
