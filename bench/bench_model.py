"""Per-call cost of the generated model: C (via ctypes and in a C loop) and NumPy batched.

Reports medians over repeats; the NumPy module is timed on a batch of 1e5
states and per state, the C functions per call through ctypes.

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
generated C ``flm2_f`` 0.048 us and ``flm2_sdc`` 0.178 us per call in a C loop (4.4 / 6.6 us
through ctypes); the NumPy module batched over 1e5 states 0.22 us (``f``) and 0.91 us (``sdc``)
per state, 8.8 / 14.9 us for one state.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import statistics  # noqa: E402

import numpy as np  # noqa: E402
from _timing import median_time  # noqa: E402

from flmgen import load_model  # noqa: E402


def main() -> None:
    py = load_model("flm2")
    c = load_model("flm2", backend="c")
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6, 100_000)) * np.array([3, 5, 0.02, 2, 0.005, 3])[:, None]
    x = X[:, 0].copy()
    A = np.empty((6, 6))
    B = np.empty(6)
    xd = np.empty(6)
    from flmgen.model.compiled import _ptr

    cm = c.module
    rows = [
        ("numpy f, batch 1e5 (per state)", median_time(lambda: py.f(X, 0.1), 5) / X.shape[1]),
        ("numpy sdc, batch 1e5 (per state)", median_time(lambda: py.sdc(X), 5) / X.shape[1]),
        ("numpy f, one state", median_time(lambda: py.f(x, 0.1), 7, 2000)),
        ("numpy sdc, one state", median_time(lambda: py.sdc(x), 7, 1000)),
        ("C flm2_f via ctypes (raw pointers)", median_time(lambda: cm._cf(_ptr(x), 0.1, _ptr(xd)), 7, 20000)),
        ("C flm2_sdc via ctypes (raw pointers)",
         median_time(lambda: cm._csdc(_ptr(x), 1.0, _ptr(A), _ptr(B)), 7, 20000)),
    ]
    import subprocess
    from pathlib import Path

    from flmgen.model.cbuild import build_executable

    root = Path(__file__).resolve().parents[1]
    exe = build_executable([root / "bench" / "c" / "bench_model.c", root / "generated" / "flm2" / "flm2.c"],
                           "bench_model", include_dirs=[root / "generated" / "flm2"])
    loops = []
    for _ in range(3):
        out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
        loops.append({line.split()[0]: float(line.split()[1]) * 1e-9 for line in out if line})
    for fn in ("flm2_f", "flm2_sdc"):
        rows.append((f"C {fn}, in a C loop", statistics.median(d[fn] for d in loops)))
    base = rows[3][1]
    print(f"{'what':<40} {'median per call':>16} {'vs numpy sdc 1 state':>21}")
    for what, t in rows:
        print(f"{what:<40} {t * 1e6:>13.3f} us {base / t:>20.1f}x")


if __name__ == "__main__":
    main()
