"""Cost of run-time parameters: a parametric model (flmgen derive --parametric) against the fixed one.

* per sample of a sweep: ``flmgen.sim.parametric_loop.load(dir).run(params, case="kf-full", duration=2.0)``
  against ``run_case`` of the fixed Table 1 model on the same compiled path (interleaved, medians);
* the C model functions in a C loop: ``NAME_f`` / ``NAME_sdc`` with ``const NAME_consts *`` against
  the fixed model's (1e6 calls, best of 5);
* the NumPy module, one state: ``f(x, u)`` fixed, parametric with ``params=None``, with the same dict
  (cache hit) and with a new dict every call (validation + constants).

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
C ``f`` 39.0 ns with ``NAME_consts`` against 37.9 ns for the fixed model (1.03x), ``sdc`` 143.4 /
141.2 ns (1.02x); one kf-full 2 s sample through ``ParamLoop.run`` 0.215 s against 0.208 s for the
fixed model's ``run_case`` (1.03x).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import math  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _timing import median_time  # noqa: E402

from flmgen.derive.api import derive_model  # noqa: E402
from flmgen.model.loader import load_model  # noqa: E402
from flmgen.model.numpy_import import import_numpy_module  # noqa: E402
from flmgen.sim.parametric_loop import load  # noqa: E402
from flmgen.sim.scenario import Scenario, run_case  # noqa: E402

C_LOOP = r"""#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "flm2.h"
#include "flm2p.h"
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(void)
{
    double x[6] = {0.1, 0.2, 0.003, 0.1, -0.001, 0.3}, xd[6], A[36], B[6], acc = 0.0, best[4] = {1e9, 1e9, 1e9, 1e9};
    flm2p_params p = flm2p_params_default();
    flm2p_consts c;
    int r, i;
    const int n = 1000000;
    flm2p_consts_init(&p, &c);
    for (r = 0; r < 5; ++r) {
        double t0 = now();
        for (i = 0; i < n; ++i) { x[1] = 1e-7 * i; flm2_f(x, 0.1, xd); acc += xd[1]; }
        double t1 = now();
        for (i = 0; i < n; ++i) { x[1] = 1e-7 * i; flm2p_f(&c, x, 0.1, xd); acc += xd[1]; }
        double t2 = now();
        for (i = 0; i < n; ++i) { x[1] = 1e-7 * i; flm2_sdc(x, 1.0, A, B); acc += A[7]; }
        double t3 = now();
        for (i = 0; i < n; ++i) { x[1] = 1e-7 * i; flm2p_sdc(&c, x, 1.0, A, B); acc += A[7]; }
        double t4 = now();
        double d[4] = {t1 - t0, t2 - t1, t3 - t2, t4 - t3};
        for (i = 0; i < 4; ++i) if (d[i] < best[i]) best[i] = d[i];
    }
    printf("%.6g %.6g %.6g %.6g %g\n", best[0] / n * 1e9, best[1] / n * 1e9, best[2] / n * 1e9, best[3] / n * 1e9, acc);
    return 0;
}
"""


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench_paramloop_"))
    try:
        fixed = derive_model(2, out_dir=tmp, name="flm2").folder
        par = derive_model(2, out_dir=tmp, parametric=True).folder
        loop = load(par)
        model = load_model(fixed, backend="c")
        scen = Scenario(reference=math.pi / 2, duration=2.0, seed=0, solver="auto")
        loop.run({}, case="kf-full", duration=2.0)  # warm (compiled, imported)
        run_case(model, "kf-full", scen)
        tf, tp, tq = [], [], []
        for k in range(5):
            t0 = time.perf_counter()
            run_case(model, "kf-full", scen)
            t1 = time.perf_counter()
            loop.run({}, case="kf-full", duration=2.0)
            t2 = time.perf_counter()
            loop.run({"length": 0.9 + 0.01 * k}, case="kf-full", duration=2.0)
            t3 = time.perf_counter()
            tf.append(t1 - t0)
            tp.append(t2 - t1)
            tq.append(t3 - t2)
        print("per sample, kf-full, 2 s at 10 kHz (median of 5, interleaved):")
        print(f"  fixed model, run_case (compiled)      {statistics.median(tf):.3f} s")
        print(f"  ParamLoop.run, defaults               {statistics.median(tp):.3f} s "
              f"({statistics.median(tp) / statistics.median(tf):.2f}x)")
        print(f"  ParamLoop.run, another length         {statistics.median(tq):.3f} s "
              f"({statistics.median(tq) / statistics.median(tf):.2f}x)")

        cc = shutil.which("cc") or shutil.which("gcc")
        if cc:
            (tmp / "loop.c").write_text(C_LOOP)
            exe = tmp / "loop"
            subprocess.run([cc, "-std=c99", "-O2", f"-I{fixed}", f"-I{par}", str(tmp / "loop.c"), str(fixed / "flm2.c"),
                            str(par / "flm2p.c"), "-lm", "-o", str(exe)], check=True)
            f0, f1, s0, s1, _ = (float(v) for v in subprocess.run([str(exe)], capture_output=True, text=True,
                                                                  check=True).stdout.split())
            print("C model functions in a C loop (ns per call, best of 5 x 1e6):")
            print(f"  f    fixed {f0:.1f}, parametric (consts) {f1:.1f} ({f1 / f0:.2f}x)")
            print(f"  sdc  fixed {s0:.1f}, parametric (consts) {s1:.1f} ({s1 / s0:.2f}x)")

        fm = import_numpy_module(fixed, "flm2")
        pm = import_numpy_module(par, "flm2p")
        x = np.array([0.1, 0.2, 0.003, 0.1, -0.001, 0.3])
        same = {"length": 0.95}

        def fresh():
            pm._CACHE[0] = ({}, pm._DEFAULT_CONSTS)  # forget the last dict: validation + constants again
            return pm.f(x, 0.1, {"length": 0.95})

        rows = [("fixed f(x, u)", median_time(lambda: fm.f(x, 0.1), 7, 2000)),
                ("parametric f(x, u), params=None", median_time(lambda: pm.f(x, 0.1), 7, 2000)),
                ("parametric f(x, u, same dict) (cache hit)", median_time(lambda: pm.f(x, 0.1, same), 7, 2000)),
                ("parametric f(x, u, a new parameter set each call)", median_time(fresh, 7, 2000))]
        base = rows[0][1]
        print("NumPy module, one state (median of 7 x 2000 calls):")
        for label, t in rows:
            print(f"  {label:<50} {t * 1e6:7.2f} us ({t / base:.2f}x)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
