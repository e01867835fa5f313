"""Per-step CARE solve along an SDRE trajectory: fast certified solver vs scipy.

Run:  python bench/bench_riccati.py [--rate HZ] [--duration S] [--repeats N]

The matrices are those of the paper's SDRE step response (Section 6.1: hub
step 0 -> 90 deg, Q(e) = diag(1 + g_i e_i^2) with g = 10 for angles/rates and
100 for modal coordinates, R = 2) on the generated model generated/flm2 when it
exists, otherwise on a synthetic 6-state hub + two-mode model. The closed loop
is integrated with RK4 (steps <= 0.1 ms, input held over each control period);
at every control step the SDC pair
(A(x), B(x)) and Q(x) are recorded. scipy.linalg.solve_continuous_are and the
fast solver are then timed on the same matrices (medians over repeats):

* fast, C sequence : care_solve_sequence, each solve warm-started from the
  extrapolation 2 P_{k-1} - P_{k-2} of the previous steps, no Python in the
  loop (the embedded/compiled path);
* fast, per call   : flmgen.riccati.solve_care(A, B, Q, R, P_prev) from Python;
* fast, cold       : solve_care without warm start (sign function + polish).
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # before numpy is imported

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg  # noqa: E402

from flmgen.riccati import relative_residual, solve_care, solve_care_sequence  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "generated" / "flm2" / "flm2.py"
R_WEIGHT = 2.0


def load_sdc():
    """(name, f(x, u), sdc(x) -> (A, B)) of flm2, or of a synthetic stand-in."""
    if MODEL.exists():
        spec = importlib.util.spec_from_file_location("flm2", MODEL)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return "generated/flm2 (sdc, alpha=1)", mod.f, mod.sdc
    w1, w2, z = 84.0, 230.0, 0.01

    def sdc(x):
        A = np.zeros((6, 6))
        A[0, 1] = A[2, 3] = A[4, 5] = 1.0
        A[1, 2], A[1, 4] = 150.0 * (1 + 0.1 * x[1] ** 2), -900.0
        A[3, 2], A[3, 3] = -(w1**2) * (1 + 0.2 * x[1] ** 2), -2 * z * w1
        A[5, 4], A[5, 5] = -(w2**2) * (1 + 0.2 * x[1] ** 2), -2 * z * w2
        return A, np.array([0.0, 1700.0, 0.0, -1200.0, 0.0, 550.0])

    def f(x, u):
        A, B = sdc(x)
        return A @ x + B * u

    return "synthetic 6-state hub + 2 modes", f, sdc


def trajectory(f, sdc, rate, duration):
    """SDC matrices along the closed-loop step response, shape (K, n, n), (K, n), (K, n, n)."""
    substeps = max(1, int(np.ceil(1e4 / rate - 1e-9)))  # RK4 steps of <= 0.1 ms
    dt = 1.0 / rate / substeps
    x = np.zeros(6)
    x_ref = np.zeros(6)
    x_ref[0] = np.pi / 2
    gain = np.array([10.0, 10.0, 100.0, 10.0, 100.0, 10.0])
    P = None
    As, Bs, Qs = [], [], []
    for _ in range(int(round(duration * rate))):
        if not np.all(np.abs(x) < 1e3):
            raise SystemExit(f"the sampled SDRE loop diverges at {rate:g} Hz; use a higher --rate")
        A, B = sdc(x)
        e = x - x_ref
        Q = np.diag(1.0 + gain * e * e)
        P, status = solve_care(A, B, Q, R_WEIGHT, P)
        if P is None:
            raise SystemExit(f"CARE failed along the trajectory: {status!r}")
        As.append(A)
        Bs.append(B)
        Qs.append(Q)
        u = -float(B @ P @ e) / R_WEIGHT  # held over the control period
        for _ in range(substeps):
            k1 = f(x, u)
            k2 = f(x + 0.5 * dt * k1, u)
            k3 = f(x + 0.5 * dt * k2, u)
            k4 = f(x + dt * k3, u)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.array(As), np.array(Bs), np.array(Qs)


def median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=5000.0, help="control rate, Hz")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scipy-every", type=int, default=5,
                    help="time scipy on every k-th matrix (it is slow)")
    args = ap.parse_args()

    name, f, sdc = load_sdc()
    A, B, Q = trajectory(f, sdc, args.rate, args.duration)
    K = len(A)
    R = np.array([[R_WEIGHT]])
    sub = np.arange(0, K, args.scipy_every)
    B2 = B[:, :, None]

    def run_scipy():
        return [scipy.linalg.solve_continuous_are(A[k], B2[k], Q[k], R) for k in sub]

    def run_seq():
        return solve_care_sequence(A, B2, Q, R)

    def run_call():
        P = None
        out = []
        for k in range(K):
            P, _ = solve_care(A[k], B[k], Q[k], R_WEIGHT, P)
            out.append(P)
        return out

    def run_cold():
        return [solve_care(A[k], B[k], Q[k], R_WEIGHT)[0] for k in sub]

    t_scipy = median_time(run_scipy, args.repeats) / len(sub)
    t_seq = median_time(run_seq, args.repeats) / K
    t_call = median_time(run_call, args.repeats) / K
    t_cold = median_time(run_cold, args.repeats) / len(sub)

    P_sc = run_scipy()
    P_seq, info = run_seq()
    P_call = run_call()
    P_cold = run_cold()
    if np.any(info["status"] != 0) or any(P is None for P in P_call + P_cold):
        raise SystemExit("a fast solve failed")

    def gain(k, P):
        return (B[k] @ P) / R_WEIGHT

    def accuracy(Ps, idx):
        res = max(relative_residual(A[k], B[k], Q[k], R_WEIGHT, P) for k, P in zip(idx, Ps))
        dk = max(np.linalg.norm(gain(k, P) - gain(k, P_sc[j])) / np.linalg.norm(gain(k, P_sc[j]))
                 for j, (k, P) in enumerate(zip(idx, Ps)))
        return res, dk

    rows = [
        ("scipy solve_continuous_are", t_scipy, accuracy(P_sc, sub)),
        ("fast, C sequence (warm, extrap.)", t_seq, accuracy([P_seq[k] for k in sub], sub)),
        ("fast, Python per call (warm)", t_call, accuracy([P_call[k] for k in sub], sub)),
        ("fast, Python per call (cold)", t_cold, accuracy(P_cold, sub)),
    ]
    max_res_all = max(relative_residual(A[k], B[k], Q[k], R_WEIGHT, P_seq[k]) for k in range(K))
    print(f"CARE per SDRE step, {name}: n=6, m=1, {K} steps at {args.rate:g} Hz "
          f"(scipy and cold timed on every {args.scipy_every}th), median of {args.repeats}; "
          f"numpy {np.__version__}, scipy {scipy.__version__}")
    print(f"{'method':32s} {'us/solve':>10s} {'vs scipy':>9s} {'max rel.res':>12s} "
          f"{'max rel. dK':>12s}")
    for label, t, (res, dk) in rows:
        dk_s = "-" if label.startswith("scipy") else f"{dk:.1e}"
        print(f"{label:32s} {t * 1e6:10.2f} {t_scipy / t:8.1f}x {res:12.1e} {dk_s:>12s}")
    print(f"C sequence over all {K} steps: max rel. residual {max_res_all:.1e}, "
          f"mean Newton/chord steps {info['iterations'].mean():.2f}, "
          f"LU factorisations {int(info['factorizations'].sum())}, "
          f"fallbacks {int(np.sum(info['method'] == 2))}")


if __name__ == "__main__":
    main()
