"""Whole paper scenario, all cases: `--backend c --solver fast` vs `--backend numpy --solver scipy`.

Both run the same sampled loop (10 kHz ZOH, RK4, SDRE gain and Kalman gain at
every sample, seeded noise) over the same simulated time, in the same process
and run; medians over repeats. The baseline is expensive (about 0.5 ms per
scipy CARE, two per sample in the filter cases), so both paths are timed over
SHORT seconds of the scenario, and the compiled path also over the full 8 s.

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
over 0.5 s of each case, ``--backend numpy --solver scipy`` 20.8 s wall against ``--backend c
--solver fast`` 0.133 s (156x); the full scenario (3 x 8 s simulated) 1.73 s wall on the compiled
path, 14x faster than real time.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from flmgen.model.loader import load_model  # noqa: E402
from flmgen.sim.scenario import CASES, Scenario, run_case  # noqa: E402

SHORT = float(sys.argv[1]) if len(sys.argv) > 1 else 0.5
FULL = 8.0


def wall(model, solver: str, duration: float, repeats: int) -> tuple[float, dict]:
    times, per_case = [], {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        for case in CASES:
            c0 = time.perf_counter()
            run_case(model, case, Scenario(duration=duration, solver=solver, loop="sampled"))
            per_case.setdefault(case, []).append(time.perf_counter() - c0)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), {k: statistics.median(v) for k, v in per_case.items()}


def main() -> None:
    slow_model, fast_model = load_model("flm2"), load_model("flm2", backend="c")
    run_case(fast_model, "sdre", Scenario(duration=0.01, solver="fast"))   # compile outside the timing
    base, base_cases = wall(slow_model, "scipy", SHORT, 3)
    fast, fast_cases = wall(fast_model, "fast", SHORT, 5)
    full, full_cases = wall(fast_model, "fast", FULL, 5)
    sim = SHORT * len(CASES)
    print(f"all {len(CASES)} cases, {SHORT:g} s simulated each ({sim:g} s in all), sampled loop at 10 kHz")
    print(f"{'path':<34} {'median wall (s)':>16} {'x real time':>12} {'speed-up':>9}")
    print(f"{'numpy backend, scipy CARE':<34} {base:>16.3f} {sim / base:>12.2f} {1.0:>8.1f}x")
    print(f"{'C backend, fast solver (C loop)':<34} {fast:>16.4f} {sim / fast:>12.1f} {base / fast:>8.1f}x")
    print("per case (s):", ", ".join(f"{c} {base_cases[c]:.2f} -> {fast_cases[c]:.4f}" for c in CASES))
    print(f"full scenario ({FULL:g} s each, {FULL * len(CASES):g} s in all) on the compiled path: "
          f"{full:.3f} s wall, {FULL * len(CASES) / full:.0f}x faster than real time")


if __name__ == "__main__":
    main()
