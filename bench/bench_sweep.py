"""Sweep throughput: samples per second on 1 and 2 local Dask workers, and the scaling efficiency.

Each sample is a 2 s kf-full run of the compiled closed loop (10 kHz, SDRE + SDRE Kalman filter)
through :func:`flmgen.sweep.run.compute_chunks` (the same tasks, chunk files and scheduling as
``flmgen sweep``). Both clusters (one thread per worker process, OPENBLAS_NUM_THREADS=1) are started
and warmed up (each worker has loaded the compiled library) before any timing; the rounds alternate
between them; medians over the rounds. Scaling efficiency = rate(2 workers) / (2 x rate(1 worker)).

As a baseline for what the machine itself allows (a shared or busy machine does not scale), the
same samples are also run in 1 and 2 plain worker processes (concurrent.futures, no Dask), in the
same rounds: the Dask efficiency is to be read against that one.

    python bench/bench_sweep.py [MODEL] [SAMPLES] [ROUNDS]     # defaults: flm2p (derived if absent), 24, 3

One run on a shared 2-core machine (numpy 2.4.6, scipy 1.17.1, ``OPENBLAS_NUM_THREADS=1``; absolute
times are noisy there and ratios swing between runs) printed:
``python bench/bench_sweep.py "" 24 5`` (flm2p from ``examples/sweep_beam.toml``, 24 samples of 2 s
kf-full in chunks of 4, median of 5 rounds): 1 worker 4.21 samples/s, 2 workers 7.50 samples/s,
scaling efficiency 0.89 against 0.91 for plain processes in the same run (Dask costs 2-4 % against
plain processes); with other work on the machine both efficiencies fell together (0.65 / 0.66).
``examples/sweep.toml`` (100 samples of 6 s kf-full) took 58 s wall on 2 workers, all ok; the peak
torque was 5.628 N m in every sample, as it must be: at the first step the SDRE gain on theta is
sqrt(Q_theta(z)/R) whatever the beam, so u(0) = sqrt((1 + 10 z^2)/2) z with z = pi/2.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import logging  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from flmgen.errors import ParameterError  # noqa: E402
from flmgen.sweep import run as sw  # noqa: E402


def _default_model() -> str:
    """The parametric model flm2p when it exists (``flmgen derive --modes 2 --parametric --name flm2p``), else
    derived here from examples/sweep_beam.toml into a temporary folder (a sweep runs on a parametric model
    with a payload: the spec varies payload_mass)."""
    try:
        sw.resolve_model("flm2p", Path.cwd())
        return "flm2p"
    except ParameterError:
        from flmgen.derive.api import derive_model

        beam = Path(__file__).resolve().parents[1] / "examples" / "sweep_beam.toml"  # Table 1 with a payload
        res = derive_model(n_modes=2, params=beam, parametric=True, name="flm2p",
                           out_dir=tempfile.mkdtemp(prefix="bench_sweep_"))
        return str(res.folder)


MODEL = sys.argv[1] if len(sys.argv) > 1 and sys.argv[1] else None  # resolved in main()
SAMPLES = int(sys.argv[2]) if len(sys.argv) > 2 else 24
ROUNDS = int(sys.argv[3]) if len(sys.argv) > 3 else 3
CHUNK = 4


def spec(samples: int, model: str) -> sw.SweepSpec:
    return sw.spec_from_mapping({
        "model": {"path": model},
        "scenario": {"case": "kf-full", "duration": 2.0},
        "sampling": {"samples": samples, "seed": 2026},
        "parameters": {"youngs_modulus": {"distribution": "normal", "mean": 71e9, "rel_std": 0.05, "lower": 50e9},
                       "payload_mass": {"distribution": "uniform", "low": 0.0, "high": 0.5},
                       "hub_inertia": {"distribution": "uniform", "nominal": 5.8598e-4, "rel": 0.1}}})


def timed(s: sw.SweepSpec, client) -> float:
    """Wall time of all samples of *s* (fresh chunk folder)."""
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "chunks").mkdir()
        t0 = time.perf_counter()
        n = sw.compute_chunks(s, Path(tmp), sw.plan_chunks(range(s.samples), CHUNK), client)
        wall = time.perf_counter() - t0
    assert n == s.samples
    return wall


def _plain(job: tuple) -> int:
    """Run samples start .. stop - 1 of a spec in this process (the no-Dask baseline's task)."""
    return len(sw.run_chunk(*job))


def timed_plain(s: sw.SweepSpec, pool, workers: int) -> float:
    """The samples of *s* split in *workers* equal ranges over *workers* plain processes."""
    cuts = [round(k * s.samples / workers) for k in range(workers + 1)]
    t0 = time.perf_counter()
    assert sum(pool.map(_plain, [(s, a, b) for a, b in zip(cuts, cuts[1:])])) == s.samples
    return time.perf_counter() - t0


def main() -> None:
    import distributed

    logging.getLogger("distributed").setLevel(logging.ERROR)

    model = MODEL or _default_model()
    s = spec(SAMPLES, model)
    clusters = {n: distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) for n in (1, 2)}
    clients = {n: distributed.Client(c) for n, c in clusters.items()}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    pools = {n: ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) for n in (1, 2)}
    try:
        warm = spec(2 * CHUNK, model)
        for c in clients.values():
            timed(warm, c)  # every worker loads (and, the first time, builds) the compiled loop
        for n, pool in pools.items():
            timed_plain(spec(2 * n, model), pool, n)
        walls = {1: [], 2: []}
        plain = {1: [], 2: []}
        for _ in range(ROUNDS):
            for n, c in clients.items():
                walls[n].append(timed(s, c))
                plain[n].append(timed_plain(s, pools[n], n))
    finally:
        for c in clients.values():
            c.close()
        for c in clusters.values():
            c.close()
        for pool in pools.values():
            pool.shutdown()
    rate = {n: SAMPLES / statistics.median(w) for n, w in walls.items()}
    base = {n: SAMPLES / statistics.median(w) for n, w in plain.items()}
    print(f"sweep of {SAMPLES} samples (kf-full, 2 s each, model {model}), chunks of {CHUNK}, "
          f"median of {ROUNDS} rounds, {sw.cpu_count()} CPUs")
    print(f"{'workers':>8} {'Dask wall (s)':>14} {'samples/s':>10} {'no-Dask wall (s)':>17} {'samples/s':>10}")
    for n in (1, 2):
        print(f"{n:>8} {statistics.median(walls[n]):>14.2f} {rate[n]:>10.2f} {statistics.median(plain[n]):>17.2f} "
              f"{base[n]:>10.2f}")
    print(f"scaling efficiency rate2 / (2 rate1): Dask {rate[2] / (2 * rate[1]):.2f}, "
          f"plain processes (the machine's own) {base[2] / (2 * base[1]):.2f}")
    print(f"Dask against plain processes: 1 worker {rate[1] / base[1]:.2f}, 2 workers {rate[2] / base[2]:.2f}")


if __name__ == "__main__":
    main()
