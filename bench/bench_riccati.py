"""Per-step CARE solve along an SDRE trajectory: fast certified solver vs scipy.

Run:  OPENBLAS_NUM_THREADS=1 python bench/bench_riccati.py [--rate HZ] [--duration S]
      [--repeats N] [--sizes N ...]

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
* fast, per call   : flmgen.control.riccati.solve_care(A, B, Q, R, P_prev) from Python;
* fast, cold       : solve_care without warm start (sign function + polish).

The methods are timed in interleaved rounds (each method once per round, median
over rounds); "vs scipy" is the median over rounds of the within-round ratio, so
load on a shared machine affects both sides alike.

--sizes n... adds a per-size table (default n = 6, 12, 18, 26, 30, 40, 64):
controller CAREs of the default beam (the SDC of its derived (n - 2)/2-mode
model; beyond n = 26 a synthetic hub + modes model) along a smooth seeded
hub-step path; warm
(C sequence and Python per call) and cold, Schur factorisations per solve and the
workspace size of the Python library (CARE_NMAX = riccati.NMAX).

One run on the 2-core machine with nothing else running (numpy 2.4.6, scipy 1.17.1,
``OPENBLAS_NUM_THREADS=1``) printed:

* n = 6, 5000 steps, median of 7 interleaved rounds: scipy ``solve_continuous_are`` about 0.31 ms;
  fast, C sequence 2.1 us (144x); fast, per call from Python through the CPython extension 3.3 us
  (94x); cold start 23 us (13x); largest relative residual 9.9e-13, gains within 9.4e-12 of
  scipy's, no fallbacks;
* per size (warm solve per call from Python against scipy): n = 6: 87x, 12: 28x, 18: 18.9x,
  26: 14.9x, 30: 10.6x, 40: 9.0x, 64: 8.0x (1.6 ms per solve at n = 64).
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

from flmgen.control.riccati import relative_residual, solve_care, solve_care_sequence  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "generated" / "flm2" / "flm2.py"
R_WEIGHT = 2.0


def load_sdc():
    """(name, f(x, u), sdc(x) -> (A, B)) of flm2, or of a synthetic stand-in."""
    if MODEL.exists():
        spec = importlib.util.spec_from_file_location("flm2", MODEL)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        def sdc1(x):  # the single input's column as a vector
            A, B = mod.sdc(x)
            return A, np.asarray(B).reshape(len(A), -1)[:, 0]

        return "generated/flm2 (sdc, alpha=1)", lambda x, u: mod.f(x, np.atleast_1d(u)), sdc1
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


def interleaved(fns, repeats):
    """Time every fn once per round, *repeats* rounds (load spikes hit all methods alike).

    Returns (median seconds per fn, median over rounds of t_fns[0] / t_fn) -- the
    ratios are formed within a round, so a busy machine shifts both sides.
    """
    times = np.zeros((repeats, len(fns)))
    for r in range(repeats):
        for j, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[r, j] = time.perf_counter() - t0
    return np.median(times, axis=0), np.median(times[:, :1] / times, axis=0)


def beam_sdc(n_modes):
    """The Christoffel SDC x -> (A, B) of the default beam with *n_modes* clamped-free modes (the
    generated NumPy module, derived once into .cache/bench-riccati) and its modal frequencies (rad/s)."""
    from flmgen.derive.api import derive_model
    from flmgen.model.loader import load_model

    out = Path(__file__).resolve().parents[1] / ".cache" / "bench-riccati"
    model = load_model(derive_model(n_modes, None, name=f"beam{n_modes}", out_dir=out).folder)
    mod = model.module
    Kk = np.array(mod.stiffness())[1:, 1:]
    Mm = np.array(mod.mass_matrix(np.zeros(n_modes + 1)))[1:, 1:]
    w = np.sqrt(np.diag(Kk) / np.diag(Mm))
    return (lambda x: mod.sdc(x)), w


def synthetic_sdc(n_modes):
    """A hub and *n_modes* clamped-free modes (frequencies ~ beta_k^2, 1 % damping), the state entering
    as in a rotating beam's SDC (the hub rate's centrifugal softening w_k^2 - theta'^2 of every mode,
    the hub coupling scaled by 1 + 0.1 theta'^2): (sdc(x) -> (A, B), frequencies) for the sizes beyond
    what one derived link has (n > 26)."""
    beta = np.array([1.875, 4.694, 7.855] + [(2 * k - 1) * np.pi / 2 for k in range(4, n_modes + 1)])[:n_modes]
    w = 84.0 * (beta / beta[0]) ** 2
    ns = 2 * n_modes + 2
    coupling = 150.0 * (-1.0) ** np.arange(n_modes) * w / w[0] / np.arange(1, n_modes + 1) ** 2
    b_modes = -1200.0 * (-1.0) ** np.arange(n_modes) / np.arange(1, n_modes + 1)

    def sdc(x):
        A = np.zeros((ns, ns))
        A[0, 1] = 1.0
        A[1, 2::2] = coupling * (1 + 0.1 * x[1] ** 2)
        A[range(2, ns, 2), range(3, ns, 2)] = 1.0
        A[range(3, ns, 2), range(2, ns, 2)] = -(w**2) + x[1] ** 2
        A[range(3, ns, 2), range(3, ns, 2)] = -0.02 * w
        B = np.zeros((ns, 1))
        B[1, 0], B[3::2, 0] = 1700.0, b_modes
        return A, B

    return sdc, w


def size_table(sizes, steps, repeats):
    """Per-size cost: controller CAREs along a smooth seeded hub-step path of *steps* states."""
    print(f"\nper-size cost (controller CARE, paper Q, R = 2; {steps} states along a smooth seeded hub "
          f"step, median of {repeats} interleaved rounds, us per solve; n <= 26: the default beam "
          "derived with (n - 2)/2 modes, beyond: a synthetic hub + modes model)")
    print(f"{'n':>3s} {'scipy':>9s} {'C seq warm':>11s} {'Py warm':>9s} {'Py cold':>9s} "
          f"{'warm x':>7s} {'cold x':>7s} {'fact/solve':>10s} {'ws kB':>6s}"
          "   (x: speed-up of the Python per-call path vs scipy)")
    from flmgen.control.riccati import NMAX, _library

    rng = np.random.default_rng(1)
    for ns in sizes:
        N = (ns - 2) // 2
        if ns > NMAX:
            print(f"{ns:3d}  refused (CARE_NMAX = {NMAX})")
            continue
        sdc, w = beam_sdc(N) if ns <= 26 else synthetic_sdc(N)
        amp = 2e-3 / np.arange(1, N + 1) ** 2
        ph = rng.uniform(0, 2 * np.pi, N)
        x_ref = np.zeros(ns)
        x_ref[0] = np.pi / 2
        g = np.full(ns, 10.0)
        g[2::2] = 100.0
        As, Bs, Qs = [], [], []
        for k in range(steps):
            s = k / steps
            x = np.zeros(ns)
            x[0], x[1] = 0.5 * s, 2.0 * np.sin(np.pi * s)
            x[2::2] = amp * np.sin(ph + 40 * s) * s
            x[3::2] = amp * w * np.cos(ph + 40 * s) * s
            A, B = sdc(x)
            e = x - x_ref
            As.append(A)
            Bs.append(np.asarray(B).reshape(ns, -1))
            Qs.append(np.diag(1.0 + g * e * e))
        A3, B3, Q3 = np.array(As), np.array(Bs), np.array(Qs)
        R = np.array([[R_WEIGHT]])
        cold_idx = range(0, steps, max(1, steps // 5))

        def run_scipy():
            for k in cold_idx:
                scipy.linalg.solve_continuous_are(A3[k], B3[k], Q3[k], R)

        def run_seq():
            return solve_care_sequence(A3, B3, Q3, R)

        def run_call():
            P = None
            for k in range(steps):
                P, _ = solve_care(A3[k], B3[k], Q3[k], R, P)

        def run_cold():
            for k in cold_idx:
                solve_care(A3[k], B3[k], Q3[k], R)

        t, rt = interleaved([run_scipy, run_seq, run_call, run_cold], repeats)
        nc = len(cold_idx)
        ts, tq, tc, tcold = t[0] / nc, t[1] / steps, t[2] / steps, t[3] / nc
        rt = rt * np.array([nc, steps, steps, nc]) / nc
        _, info = run_seq()
        if np.any(info["status"] != 0):
            raise SystemExit(f"n={ns}: a fast solve failed")
        print(f"{ns:3d} {ts * 1e6:9.1f} {tq * 1e6:11.1f} {tc * 1e6:9.1f} {tcold * 1e6:9.1f} "
              f"{rt[2]:6.1f}x {rt[3]:6.1f}x {info['factorizations'].mean():10.2f} "
              f"{_library().ws_bytes / 1024:6.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=5000.0, help="control rate, Hz")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time, s")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--scipy-every", type=int, default=5,
                    help="time scipy on every k-th matrix (it is slow)")
    ap.add_argument("--sizes", type=int, nargs="*", default=[6, 12, 18, 26, 30, 40, 64], metavar="n",
                    help="also time these state counts n = 2N + 2 (none: skip)")
    ap.add_argument("--size-steps", type=int, default=200, help="states per size")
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

    # one round = each method once; per-call times: scipy/cold per sub-sampled solve
    counts = np.array([len(sub), K, K, len(sub)])
    t, ratio = interleaved([run_scipy, run_seq, run_call, run_cold], args.repeats)
    per = t / counts
    ratio = ratio * counts / counts[0]  # per-solve speed-up vs scipy, median over rounds
    t_scipy, t_seq, t_call, t_cold = per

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
        ("scipy solve_continuous_are", t_scipy, ratio[0], accuracy(P_sc, sub)),
        ("fast, C sequence (warm, extrap.)", t_seq, ratio[1], accuracy([P_seq[k] for k in sub], sub)),
        ("fast, Python per call (warm)", t_call, ratio[2], accuracy([P_call[k] for k in sub], sub)),
        ("fast, Python per call (cold)", t_cold, ratio[3], accuracy(P_cold, sub)),
    ]
    max_res_all = max(relative_residual(A[k], B[k], Q[k], R_WEIGHT, P_seq[k]) for k in range(K))
    print(f"CARE per SDRE step, {name}: n=6, m=1, {K} steps at {args.rate:g} Hz "
          f"(scipy and cold timed on every {args.scipy_every}th), median of {args.repeats} "
          f"interleaved rounds; numpy {np.__version__}, scipy {scipy.__version__}, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    print(f"{'method':32s} {'us/solve':>10s} {'vs scipy':>9s} {'max rel.res':>12s} "
          f"{'max rel. dK':>12s}")
    for label, tm, rt, (res, dk) in rows:
        dk_s = "-" if label.startswith("scipy") else f"{dk:.1e}"
        print(f"{label:32s} {tm * 1e6:10.2f} {rt:8.1f}x {res:12.1e} {dk_s:>12s}")
    print("(us/solve: median over rounds; vs scipy: median over rounds of the within-round ratio)")
    print(f"C sequence over all {K} steps: max rel. residual {max_res_all:.1e}, "
          f"mean Newton/chord steps {info['iterations'].mean():.2f}, "
          f"Schur factorisations {int(info['factorizations'].sum())}, "
          f"fallbacks {int(np.sum(info['method'] == 2))}")
    from flmgen.control.riccati import _extension

    print(f"per-call path: {'CPython extension' if _extension() is not None else 'ctypes'}")
    if args.sizes:
        size_table(args.sizes, args.size_steps, max(3, args.repeats // 2))


if __name__ == "__main__":
    main()
