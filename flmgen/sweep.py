"""Monte Carlo and grid sweeps of the compiled closed loop over model parameters, on Dask.

A sweep is described by a TOML spec (:func:`load_spec`, validated in
:mod:`flmgen.sweep_spec` and only there), run sample by sample through
:mod:`flmgen.paramloop` (the compiled
closed loop of a parametric model: ``load(model_dir).run(params, case=...,
duration=..., reference=..., seed=...)``) on a dask.distributed cluster, and
written into an output folder (:func:`run_sweep`).

The spec and the samples are :mod:`flmgen.sweep_spec`; the table and summary
:mod:`flmgen.sweep_table`; the figures :mod:`flmgen.sweep_figures`. Their public
names are importable from here too.

Output folder
-------------
``sweep.json`` (the normalised spec and its hash), ``chunks/`` (one JSON file
per finished chunk, written atomically as each chunk returns: a killed sweep
rerun with the same spec computes only the missing samples), ``samples.csv``
(one row per sample, sorted by index: ``index, seed, status, <parameters>,
<metrics>, message``; ``samples.parquet`` too when pyarrow is importable),
``summary.json`` (counts by status, percentiles per metric and parameter, the
worst and median samples), ``worst.csv`` / ``median.csv`` (their trajectories,
run again with ``keep_trajectory=True``) and the figures ``hist.png``,
``scatter_<metric>.png`` and ``trajectories.png``. The folder follows
:mod:`flmgen.atomic` (marker file; a non-empty folder flmgen did not write is
refused); the final files replace it in one atomic swap. A folder holding a
sweep of another spec is refused unless ``restart=True``.

Worst and median: see :mod:`flmgen.sweep_table`.
"""

from __future__ import annotations

import contextlib
import json
import numbers
import os
import re
import shutil
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flmgen.errors import DependencyError, FlmgenError, ParameterError, SimulationError
from flmgen.sweep_spec import (  # noqa: F401 - re-exported
    CASES,
    DISTRIBUTIONS,
    FORMAT,
    MAX_SAMPLES,
    NONNEGATIVE,
    PARAMETER_NAMES,
    Parameter,
    SweepSpec,
    default_chunk_size,
    load_spec,
    plan_chunks,
    resolve_model,
    sample_params,
    sample_seed,
    spec_from_mapping,
)
from flmgen.sweep_table import (  # noqa: F401 - re-exported
    METRIC_ORDER,
    PERCENTILES,
    STATUSES,
    _json_num,
    clean_metrics,
    column_stats,
    metric_names,
    percentile,
    rank_key,
    same_metrics,
    state_names,
    summarise,
    table,
    worst_and_median,
    write_parquet,
    write_table,
    write_trajectory,
)

MAX_CHUNK_SIZE = 100_000
#: how long to try to reach a --scheduler, s
SCHEDULER_TIMEOUT_S = 10
WHAT = "flmgen sweep"
_CHUNK_RE = re.compile(r"^chunk-(\d{8})-(\d{8})\.json$")


# --------------------------------------------------------------------------- the task

def run_sample(loop, index: int, params: dict, seed: int, options: dict, keep_trajectory: bool = False) -> dict:
    """One sample through ``loop.run``: a row (index, seed, params, status, message, metrics[, trajectory]).

    Never raises for a sample: an exception from the runner is a row with status ``error``.
    """
    try:
        res = loop.run(dict(params), seed=int(seed), keep_trajectory=keep_trajectory, **options)
        status = res.get("status") if isinstance(res, dict) else None
        if status not in STATUSES:
            raise TypeError(f"the runner returned status {status!r}")
        row = {"status": status, "message": str(res.get("message", "")), "metrics": clean_metrics(res.get("metrics"))}
        traj = res.get("trajectory") if keep_trajectory else None
    except Exception as exc:  # noqa: BLE001 - a failing sample is a row, never a crash of the sweep
        row = {"status": "error", "message": f"{type(exc).__name__}: {exc}", "metrics": {}}
        traj = None
    row = {"index": int(index), "seed": int(seed), "params": dict(params), **row}
    if keep_trajectory:
        row["trajectory"] = traj
    return row


def run_chunk(spec: SweepSpec, start: int, stop: int) -> list[dict]:
    """The Dask task: load the runner once (cached per process) and run samples ``start .. stop - 1``.

    The task carries the spec (a small value: the model folder's path, never a
    library handle) and the index range; each worker process draws the samples'
    parameters and seeds itself (:func:`sample_params`, :func:`sample_seed`) and
    loads and, on first use, builds the compiled library itself.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    from flmgen import paramloop

    items = [(i, sample_params(spec, i), sample_seed(spec, i)) for i in range(start, stop)]
    with threadpool_limits(limits=1):
        try:
            loop = paramloop.load(spec.model_dir)
        except Exception as exc:  # noqa: BLE001 - reported per row
            msg = f"cannot load the model: {type(exc).__name__}: {exc}"
            return [{"index": int(i), "seed": int(s), "params": dict(p), "status": "error", "message": msg,
                     "metrics": {}} for i, p, s in items]
        return [run_sample(loop, i, p, s, spec.run_options()) for i, p, s in items]


# --------------------------------------------------------------------------- output folder state

def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def _fault_after(n_written: int) -> None:
    """``FLMGEN_FAULT_INJECT=sweep:chunks:<k>``: SIGKILL this process after k chunk files (tests)."""
    for item in os.environ.get("FLMGEN_FAULT_INJECT", "").split(","):
        if item.startswith("sweep:chunks:") and item.split(":")[2].isdigit() and int(item.split(":")[2]) == n_written:
            sys.stdout.flush()
            sys.stderr.flush()
            os.kill(os.getpid(), signal.SIGKILL)


def _start_folder(spec: SweepSpec, out: Path) -> None:
    from flmgen.atomic import atomic_folder

    with atomic_folder(out, WHAT) as tmp:
        (tmp / "chunks").mkdir()
        (tmp / "sweep.json").write_text(json.dumps(spec.as_dict(), indent=2, sort_keys=True) + "\n")


def prepare_folder(spec: SweepSpec, out: Path, restart: bool = False) -> str:
    """Make *out* hold this sweep: ``"new"``, ``"resumed"`` or ``"restarted"``.

    A sweep of the same spec hash is resumed; with *restart* whatever *out*
    holds (flmgen's) is replaced by an empty sweep. Raises ParameterError for a
    folder flmgen did not write, and for a sweep of another spec unless *restart*.
    """
    from flmgen.atomic import check_destination

    target = check_destination(out, WHAT)
    state = target / "sweep.json"
    if restart:
        _start_folder(spec, out)
        return "restarted"
    if state.is_file() and (target / "chunks").is_dir():
        try:
            old = json.loads(state.read_text())
        except (OSError, ValueError):
            old = {}
        old = old if isinstance(old, dict) else {}
        if old.get("hash") == spec.hash:
            return "resumed"
        n = len([p for p in (target / "chunks").iterdir() if _CHUNK_RE.match(p.name)])
        raise ParameterError(
            f"output folder {out} holds a sweep of another spec (hash {old.get('hash')!r}, this spec "
            f"{spec.hash!r}; the model, scenario, seeds or parameters differ) with {n} finished chunk(s); "
            "rerun with --restart to discard them and start over, or give another --out")
    _start_folder(spec, out)
    return "new"


def load_chunks(spec: SweepSpec, out: Path) -> dict[int, dict]:
    """Rows of the finished chunks in *out*/chunks of this spec (index -> row), for indices < samples."""
    rows: dict[int, dict] = {}
    folder = Path(out) / "chunks"
    for p in sorted(folder.iterdir()) if folder.is_dir() else ():
        if not _CHUNK_RE.match(p.name):
            continue
        try:
            doc = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # unreadable: its samples are computed again
        if not isinstance(doc, dict) or doc.get("spec_hash") != spec.hash or doc.get("format") != FORMAT:
            continue
        for r in doc.get("rows", ()):
            if isinstance(r, dict) and isinstance(r.get("index"), int) and r["index"] < spec.samples:
                rows[r["index"]] = r
    return rows


def write_chunk(spec: SweepSpec, out: Path, start: int, stop: int, rows: list[dict]) -> Path:
    """Write one finished chunk atomically (temporary file + rename)."""
    path = Path(out) / "chunks" / f"chunk-{start:08d}-{stop:08d}.json"
    _write_atomic(path, json.dumps({"format": FORMAT, "spec_hash": spec.hash, "rows": rows}))
    return path


# --------------------------------------------------------------------------- dask

def require_dask():
    """Import dask.distributed or raise :class:`DependencyError` (exit 2 on the command line)."""
    try:
        import distributed
    except ImportError as exc:
        raise DependencyError("flmgen sweep needs dask.distributed: pip install 'flmgen[sweep]' "
                              "(or pip install 'dask[distributed]')") from exc
    return distributed


def cpu_count() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None):
    """A dask.distributed Client: on *scheduler* (an address), or on a new local cluster of *workers*
    processes with one thread each and OPENBLAS_NUM_THREADS=1."""
    distributed = require_dask()
    import logging

    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"cannot connect to the Dask scheduler --scheduler {scheduler}: {exc}") from exc
        try:
            yield client
        finally:
            client.close()
        return
    import dask

    with dask.config.set({"distributed.nanny.pre-spawn-environ.OPENBLAS_NUM_THREADS": "1"}):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           # the HTTP server on a free local port (never a shared default)
                                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR)
    try:
        with distributed.Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def compute_chunks(spec: SweepSpec, out: Path, chunks: list[tuple[int, int]], client,
                   progress: Callable[[int, int, tuple | None], None] | None = None) -> int:
    """Run *chunks* on *client*; write each chunk file as it returns. Returns the samples computed.

    *progress(done, total, (start, stop))* is called once with ``(0, total, None)`` and after each
    chunk (done, total: samples of this run).
    """
    total = sum(b - a for a, b in chunks)
    if progress is not None:
        progress(0, total, None)
    distributed = require_dask()
    futures = {}
    for start, stop in chunks:
        fut = client.submit(run_chunk, spec, start, stop, pure=False,
                            key=f"flmgen-sweep-{spec.hash[:10]}-{start}-{stop}-{time.monotonic_ns()}")
        futures[fut] = (start, stop)
    done, written, failed = 0, 0, []
    try:
        for fut in distributed.as_completed(list(futures)):
            start, stop = futures[fut]
            try:
                rows = fut.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker or task: reported once below
                failed.append(f"samples {start}-{stop - 1}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
                continue
            write_chunk(spec, out, start, stop, rows)
            written += 1
            done += stop - start
            if progress is not None:
                progress(done, total, (start, stop))
            _fault_after(written)
    finally:
        for fut in futures:
            fut.cancel()
    if failed:
        raise SimulationError(f"{len(failed)} chunk(s) failed on the cluster ({failed[0]}); the {written} finished "
                              "chunk(s) are kept: rerun the same command to compute only the rest")
    return done


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: the folder, the summary, and the samples computed / reused."""

    out: Path
    summary: dict
    computed: int
    reused: int
    state: str


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
              client=None, chunk_size: int | None = None, figures: bool = True, restart: bool = False,
              progress: Callable[[int, int, tuple | None], None] | None = None,
              notice: Callable[[str], None] | None = None) -> SweepResult:
    """Run (or resume) *spec* into the folder *out*; see the module docstring.

    Parameters
    ----------
    spec : SweepSpec
    out : path
    workers : int, optional
        Local worker processes (default: the CPUs, at most the number of chunks).
    scheduler : str, optional
        Address of an existing Dask scheduler (its workers must see *spec.model_dir*).
    client : distributed.Client, optional
        An existing client to use (e.g. on a test cluster); overrides *workers* and *scheduler*.
    chunk_size : int, optional
        Samples per task (default :func:`default_chunk_size`), 1 .. 100000.
    figures : bool
    restart : bool
        Discard a sweep of another spec in *out* instead of refusing.
    progress : callable(done, total, chunk), optional
        Called with ``(0, total, None)`` before and ``(done, total, (start, stop))`` after each chunk;
        *done* and *total* count the samples of this run.
    notice : callable(str), optional
        Receives one-line notices (resuming, starting the cluster).

    Returns
    -------
    SweepResult
    """
    require_dask()
    for what, value, high in (("--workers", workers, 1024), ("--chunk-size", chunk_size, MAX_CHUNK_SIZE)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Integral)
                                  or not 1 <= value <= high):
            raise ParameterError(f"{what} must be an integer in [1, {high}], got {value!r}")
    if workers is not None and scheduler is not None:
        raise ParameterError("give either --workers or --scheduler, not both")
    say = notice or (lambda msg: None)
    out = Path(out)
    state = prepare_folder(spec, out, restart)
    rows = load_chunks(spec, out)
    reused = len(rows)
    missing = [i for i in range(spec.samples) if i not in rows]
    if state == "resumed":
        say(f"resuming the sweep in {out}: {reused} of {spec.samples} samples done, {len(missing)} to compute")
    elif state == "restarted":
        say(f"--restart: {out} starts over")
    computed = 0
    wall0 = time.perf_counter()
    n_workers = None
    if missing:
        chunks = plan_chunks(missing, chunk_size or default_chunk_size(spec.samples))
        if client is not None:
            computed = compute_chunks(spec, out, chunks, client, progress)
        else:
            n_workers = workers or min(cpu_count(), len(chunks))
            if scheduler is None:
                say(f"starting a local Dask cluster of {n_workers} worker process(es) for {len(missing)} samples "
                    f"in {len(chunks)} chunks")
            with dask_client(n_workers if scheduler is None else None, scheduler) as cl:
                computed = compute_chunks(spec, out, chunks, cl, progress)
        rows = load_chunks(spec, out)
    compute_wall = time.perf_counter() - wall0
    missing = [i for i in range(spec.samples) if i not in rows]
    if missing:
        raise FlmgenError(f"the sweep lacks {len(missing)} sample(s) after running (first {missing[0]}); rerun it")
    return _assemble(spec, out, [rows[i] for i in range(spec.samples)], figures, computed, reused, compute_wall,
                     n_workers, state)


def _assemble(spec, out, rows, figures, computed, reused, compute_wall, n_workers, state) -> SweepResult:
    from flmgen.atomic import atomic_folder

    summary = summarise(spec, rows)
    worst, median = worst_and_median(rows, spec.rank_by)
    trajs = {}
    from flmgen import paramloop

    loop = None
    if worst or median:
        try:
            loop = paramloop.load(spec.model_dir)
        except Exception as exc:  # noqa: BLE001 - the table is complete; only the trajectories are lost
            summary["trajectory_error"] = f"cannot load the model here: {type(exc).__name__}: {exc}"
    for label, r in (("worst", worst), ("median", median)):
        if r is None:
            summary[label] = None
            continue
        again = (run_sample(loop, r["index"], r["params"], r["seed"], spec.run_options(), keep_trajectory=True)
                 if loop is not None else {"status": "error", "metrics": {}, "trajectory": None})
        trajs[label] = again.get("trajectory")
        summary[label] = {"index": r["index"], "seed": r["seed"], "status": r["status"], "params": r["params"],
                          "metrics": {k: _json_num(v) if isinstance(v, float) else v for k, v in r["metrics"].items()},
                          "rerun_reproduced": again["status"] == r["status"] and same_metrics(again["metrics"], r["metrics"]),
                          "trajectory": f"{label}.csv" if trajs[label] is not None else None}
    summary["ranking"] = (f"worst = largest (severity, {spec.rank_by}, modes not decayed, sum of finite decay times, "
                          "peak_torque) among samples that "
                          "ran (severity: model_invalid 3, diverged 2, care_failed 1, ok 0; NaN = +inf; ties: lower index); "
                          "median = lower median of the ok samples in that order")
    summary["run"] = {"computed_this_run": computed, "reused_from_chunks": reused, "compute_wall_s": compute_wall,
                      "workers": n_workers, "state": state}
    header, body = table(spec, rows)
    with atomic_folder(out, WHAT) as tmp:
        (tmp / "chunks").mkdir()
        for p in sorted((Path(out) / "chunks").iterdir()):
            if _CHUNK_RE.match(p.name):
                _link_or_copy(p, tmp / "chunks" / p.name)
        (tmp / "sweep.json").write_text(json.dumps(spec.as_dict(), indent=2, sort_keys=True) + "\n")
        write_table(tmp / "samples.csv", header, body)
        write_parquet(tmp / "samples.parquet", header, body)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
        for label, traj in trajs.items():
            if traj is not None:
                n = np.asarray(traj["x"]).reshape(len(np.asarray(traj["t"])), -1).shape[1]
                write_trajectory(tmp / f"{label}.csv", traj, state_names(spec.model_dir, n))
        if figures:
            from flmgen.sweep_figures import write_sweep_figures

            write_sweep_figures(tmp, spec, header, body, trajs)
    return SweepResult(out=Path(out), summary=summary, computed=computed, reused=reused, state=state)
