"""Monte Carlo and grid sweeps of the compiled closed loop over model parameters, on Dask.

A sweep is described by a TOML spec (:func:`load_spec`, validated in
:mod:`flmgen.sweep.spec` and only there), run sample by sample through
:mod:`flmgen.sim.parametric_loop` (the compiled
closed loop of a parametric model: ``load(model_dir).run(params, case=...,
duration=..., reference=..., seed=...)``) on a dask.distributed cluster, and
written into an output folder (:func:`run_sweep`).

The spec and the samples are :mod:`flmgen.sweep.spec`; the table and summary
:mod:`flmgen.sweep.table`; the figures :mod:`flmgen.plots.sweep_figures`. Their public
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

One sweep at a time
-------------------
A sweep holds ``flock(LOCK_EX)`` on ``DIR/.flmgen-sweep.lock`` (:data:`LOCK_FILE`,
a file of the folder flmgen wrote) from the moment it creates or resumes the
folder until it ends; a second sweep into the same folder is refused
(ParameterError, exit 2) before it contacts a cluster. The kernel drops the lock
when the process ends, also when it is killed, so a killed sweep never blocks
its rerun. See :class:`FolderLock`.

Scheduler
---------
By default a local ``dask.distributed`` cluster: one thread per worker process (the workers run
with ``OPENBLAS_NUM_THREADS=1``), the dashboard on a free loopback port. Tasks are chunks of
``--chunk-size`` samples (default ceil(sqrt(samples))) that carry the spec and an index range; the
workers draw the samples and load the compiled library once each, by path (so with an existing
cluster they need the model folder on a shared filesystem).
``--scheduler ADDRESS`` is verified before the folder is created
(:func:`check_scheduler`: connect, the Dask handshake and a scheduler's
``identity`` answer, all within ``--connect-timeout``, default 10 s); anything
else is ``no Dask scheduler at ADDRESS: ...`` (exit 2).

Statuses
--------
Each row has one of :data:`STATUSES`: the runner's ``ok``, ``diverged``,
``care_failed``, ``invalid_params``; ``left_validity`` when the run stopped
because the state left the model's validity region
(:class:`~flmgen.errors.ModelValidityError`; the time in the column
``left_validity_t``); ``error`` for any other exception of the runner. The
samples that left the validity region are listed in
:attr:`SweepResult.left_validity`; ``flmgen sweep`` writes everything and then
exits 3 (a run that stopped early) saying how many. Chunks lost on the cluster end the
sweep with one error (a :class:`~flmgen.errors.SimulationError`) after the others finished; the
finished chunks are kept, so a rerun computes only the rest.

Worst and median: see :mod:`flmgen.sweep.table`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import numbers
import os
import re
import shutil
import signal
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flmgen.atomic import PARENT_LOCKS, atomic_folder, check_destination, flock
from flmgen.errors import DependencyError, FlmgenError, ModelValidityError, ParameterError, SimulationError
from flmgen.sweep.spec import (  # noqa: F401 - re-exported
    CASES,
    DISTRIBUTIONS,
    FORMAT,
    MAX_SAMPLES,
    METRIC_ORDER,
    ModelInfo,
    Parameter,
    SpecError,
    SweepSpec,
    default_chunk_size,
    load_spec,
    model_info,
    plan_chunks,
    resolve_model,
    sample_params,
    sample_seed,
    spec_from_mapping,
)
from flmgen.sweep.table import (  # noqa: F401 - re-exported
    LEFT_VALIDITY_T,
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
#: default of ``--connect-timeout``: how long to try to reach a --scheduler and complete its handshake, s
CONNECT_TIMEOUT_S = 10.0
MAX_CONNECT_TIMEOUT_S = 3600.0
#: the lock file of an output folder: a sweep holds ``flock(LOCK_EX)`` on it while it writes there
LOCK_FILE = ".flmgen-sweep.lock"
#: the largest first message a Dask server may announce (its handshake is about a hundred bytes)
_MAX_GREETING_BYTES = 1 << 16
WHAT = "flmgen sweep"
_CHUNK_RE = re.compile(r"^chunk-(\d{8})-(\d{8})\.json$")


# --------------------------------------------------------------------------- the task

def run_sample(loop, index: int, params: dict, seed: int, options: dict, keep_trajectory: bool = False) -> dict:
    """One sample through ``loop.run``: a row (index, seed, params, status, message, metrics[, trajectory]).

    Never raises for a sample: a :class:`~flmgen.errors.ModelValidityError` from the runner (the state left
    the model's validity region) is a row with status ``left_validity`` and the time it stopped at in the
    metric ``left_validity_t`` (s; NaN when the runner does not say); any other exception a row with status
    ``error``.
    """
    try:
        res = loop.run(dict(params), seed=int(seed), keep_trajectory=keep_trajectory, **options)
        status = res.get("status") if isinstance(res, dict) else None
        if status not in STATUSES:
            raise TypeError(f"the runner returned status {status!r}")
        row = {"status": status, "message": str(res.get("message", "")), "metrics": clean_metrics(res.get("metrics"))}
        if status == "left_validity":  # the time it stopped at, from the runner's stop record
            t = (res.get("stop") or {}).get("t")
            ok = isinstance(t, numbers.Real) and not isinstance(t, bool)
            row["metrics"] = {**row["metrics"], LEFT_VALIDITY_T: float(t) if ok else math.nan}
        traj = res.get("trajectory") if keep_trajectory else None
    except ModelValidityError as exc:  # the run stopped: its own status, with the time
        t = exc.t if isinstance(exc.t, numbers.Real) and not isinstance(exc.t, bool) else math.nan
        row = {"status": "left_validity",
               "message": f"ModelValidityError: {str(exc) or 'the state left the model validity region'}",
               "metrics": {LEFT_VALIDITY_T: float(t)}}
        traj = None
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

    from flmgen.sim import parametric_loop as paramloop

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


class FolderLock:
    """The lock of a sweep's output folder: ``flock(LOCK_EX)`` on its :data:`LOCK_FILE`, held while a sweep writes.

    The kernel releases it when the process ends, however it ends (also on SIGKILL); the lock file stays (it
    belongs to the folder flmgen wrote). The folder is replaced whole when a sweep starts anew and when the
    final files go in (:func:`flmgen.atomic.atomic_folder`): each new version gets its own lock file, locked
    (:meth:`renew`) before the swap, and the previous one is let go only after it (:meth:`settle`), so the
    lock file under the folder's name is held by this sweep at every instant. Take it with
    :func:`open_folder`.
    """

    def __init__(self, out: Path):
        self.out = Path(out)
        self._fds: list[int] = []

    @property
    def held(self) -> bool:
        """Whether the lock is held."""
        return bool(self._fds)

    def _open(self, path: Path) -> int:
        return os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644)

    def take(self, path: Path) -> None:
        """Lock *path* (created if missing); ParameterError if another process holds it."""
        fd = self._open(path)
        if not flock(fd, blocking=False):
            os.close(fd)
            raise _busy(self.out)
        self._fds.append(fd)

    def renew(self, path: Path) -> None:
        """Create and lock the lock file of a new version of the folder (not yet in place)."""
        self.take(path)

    def settle(self) -> None:
        """After a swap: keep only the newest lock file (the one now under the folder's name)."""
        for fd in self._fds[:-1]:
            os.close(fd)
        del self._fds[:-1]

    def release(self) -> None:
        """Release the lock (closing its file descriptors); idempotent."""
        for fd in self._fds:
            os.close(fd)
        self._fds.clear()


def _busy(out: Path) -> ParameterError:
    return ParameterError(f"another flmgen sweep writes to {out} (it holds {Path(out) / LOCK_FILE}); a second one "
                          "would compute the same samples again: wait for it to end (rerun then to resume), or "
                          "give another --out")


def refuse_if_locked(out: str | os.PathLike) -> None:
    """Raise ParameterError if a sweep writes to *out* now (its lock is held); writes nothing."""
    path = check_destination(out, WHAT) / LOCK_FILE
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return  # no lock file (a new folder, or one no sweep has locked yet)
    try:
        if not flock(fd, blocking=False):
            raise _busy(Path(out))
    finally:
        os.close(fd)


def _start_folder(spec: SweepSpec, out: Path, lock: FolderLock) -> None:
    with atomic_folder(out, WHAT) as tmp:
        lock.renew(tmp / LOCK_FILE)
        (tmp / "chunks").mkdir()
        (tmp / "sweep.json").write_text(json.dumps(spec.as_dict(), indent=2, sort_keys=True) + "\n")
    lock.settle()


def prepare_folder(spec: SweepSpec, out: Path, lock: FolderLock, restart: bool = False) -> str:
    """Make *out* hold this sweep: ``"new"``, ``"resumed"`` or ``"restarted"`` (call through :func:`open_folder`).

    A sweep of the same spec hash is resumed; with *restart* whatever *out*
    holds (flmgen's) is replaced by an empty sweep. Raises ParameterError for a
    folder flmgen did not write, and for a sweep of another spec unless *restart*.
    """
    target = check_destination(out, WHAT)
    state = target / "sweep.json"
    if restart:
        _start_folder(spec, out, lock)
        return "restarted"
    if state.is_file() and (target / "chunks").is_dir():
        try:
            old = json.loads(state.read_text())
        except (OSError, ValueError):
            old = {}
        old = old if isinstance(old, dict) else {}
        if old.get("hash") == spec.hash:
            if not lock.held:
                lock.take(target / LOCK_FILE)
            return "resumed"
        n = len([p for p in (target / "chunks").iterdir() if _CHUNK_RE.match(p.name)])
        raise ParameterError(
            f"output folder {out} holds a sweep of another spec (hash {old.get('hash')!r}, this spec "
            f"{spec.hash!r}; the model, scenario, seeds, parameters or flmgen's chunk format differ) with {n} "
            "finished chunk(s); rerun with --restart to discard them and start over, or give another --out")
    _start_folder(spec, out, lock)
    return "new"


def open_folder(spec: SweepSpec, out: str | os.PathLike, restart: bool = False) -> tuple[str, FolderLock]:
    """Lock *out* for this sweep and make it hold the sweep (:func:`prepare_folder`): ``(state, lock)``.

    Taking the lock and creating the folder happen under the lock of the parent folder
    (:mod:`flmgen.atomic`), so of two sweeps started together into one folder exactly one goes on; the
    other gets ParameterError ("another flmgen sweep writes to ..."). Release the lock with
    ``lock.release()`` when the sweep ends.
    """
    target = check_destination(out, WHAT)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"cannot create output folder {os.fspath(out)}: {exc.strerror or exc}") from exc
    lock = FolderLock(Path(out))
    with PARENT_LOCKS.hold(target.parent):
        try:
            if (target / LOCK_FILE).is_file():
                lock.take(target / LOCK_FILE)
            state = prepare_folder(spec, Path(out), lock, restart)
        except BaseException:
            lock.release()
            raise
    return state, lock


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
    """CPUs this process may run on (its affinity set; at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def connect_timeout_value(value: object) -> float:
    """*value* as a ``--connect-timeout`` (s): a finite number in (0, 3600]; ParameterError otherwise."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value)
            or not 0 < value <= MAX_CONNECT_TIMEOUT_S):
        raise ParameterError(f"--connect-timeout must be a number of seconds in (0, {MAX_CONNECT_TIMEOUT_S:g}], "
                             f"got {value!r}")
    return float(value)


def connection_options(workers: int | None, scheduler: str | None, connect_timeout: float | None) -> float:
    """Check how the sweep reaches its cluster; return the connect timeout (s) to use.

    Raises ParameterError for both *workers* and *scheduler*, a bad *connect_timeout*, or a
    *connect_timeout* without *scheduler* (a local cluster is started, not reached).
    """
    if workers is not None and scheduler is not None:
        raise ParameterError("give either --workers or --scheduler, not both")
    if connect_timeout is None:
        return CONNECT_TIMEOUT_S
    timeout = connect_timeout_value(connect_timeout)
    if scheduler is None:
        raise ParameterError("--connect-timeout applies to --scheduler (a local cluster is started, not reached)")
    return timeout


class _NoScheduler(Exception):
    """Why *address* is no Dask scheduler (turned into the ParameterError of :func:`check_scheduler`)."""


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        part = sock.recv(n - len(data))
        if not part:
            raise EOFError(len(data))
        data += part
    return data


def _tcp_greeting(host: str, port: int, deadline: float) -> None:
    """Connect to *host*:*port* and read the first message a Dask server sends on every connection (its
    handshake: an 8-byte length, then that many bytes), never more than :data:`_MAX_GREETING_BYTES`."""
    backoff = 0.05
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise _NoScheduler("the connection was not accepted")
        try:
            sock = socket.create_connection((host, port), timeout=left)
            break
        except ConnectionRefusedError:
            if deadline - time.monotonic() <= backoff:
                raise _NoScheduler("nothing accepts connections there (connection refused)") from None
            time.sleep(backoff)  # a scheduler that is starting up: try again, as Dask does
            backoff = min(2 * backoff, 1.0)
        except socket.gaierror as exc:
            raise _NoScheduler(f"cannot resolve the host {host!r} ({exc.strerror or exc})") from None
        except TimeoutError:
            raise _NoScheduler("the connection was not accepted") from None
        except OSError as exc:
            raise _NoScheduler(f"cannot connect ({exc.strerror or exc})") from None
    with sock:
        try:
            (size,) = struct.unpack("Q", _recv_exactly(sock, 8, deadline))
            if not 1 <= size <= _MAX_GREETING_BYTES:
                raise _NoScheduler(f"the server sent data that is not a Dask handshake (a first message of {size} "
                                   f"bytes announced; a Dask handshake has at most {_MAX_GREETING_BYTES})")
            _recv_exactly(sock, size, deadline)
        except TimeoutError:
            raise _NoScheduler("the server accepted the connection but sent no Dask handshake") from None
        except EOFError as exc:
            raise _NoScheduler("the server closed the connection " + ("without sending a Dask handshake"
                               if not exc.args[0] else "in the middle of what would be a Dask handshake")) from None
        except OSError as exc:
            raise _NoScheduler(f"the connection failed ({exc.strerror or exc})") from None


async def _identity(address: str, timeout: float) -> object:
    from distributed.comm import connect
    from distributed.security import Security

    args = Security().get_connection_args("client")
    comm = await asyncio.wait_for(connect(address, timeout=timeout, **args), timeout)
    try:
        await asyncio.wait_for(comm.write({"op": "identity"}), timeout)
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def _ask_identity(address: str, deadline: float) -> dict:
    """The Dask handshake and the ``identity`` request, in an event loop of their own, bounded by *deadline*."""
    result: dict = {}

    def target() -> None:
        try:
            result["identity"] = asyncio.run(_identity(address, max(deadline - time.monotonic(), 1e-3)))
        except BaseException as exc:  # noqa: BLE001 - reported below as "no scheduler"
            result["error"] = exc

    thread = threading.Thread(target=target, name="flmgen-sweep-probe", daemon=True)
    thread.start()
    thread.join(max(deadline - time.monotonic(), 0) + 5.0)
    exc = result.get("error")
    if thread.is_alive() or isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        raise _NoScheduler("the server accepted the connection but did not complete the Dask handshake")
    if exc is not None:
        text = str(exc).splitlines()[0] if str(exc) else ""
        if isinstance(exc, ConnectionRefusedError) or "refused" in text.lower():
            raise _NoScheduler("nothing accepts connections there (connection refused)")
        raise _NoScheduler(f"the server does not speak the Dask protocol ({type(exc).__name__}: {text[:200]})")
    ident = result.get("identity")
    kind = ident.get("type") if isinstance(ident, dict) else None
    if kind != "Scheduler":
        raise _NoScheduler(f"the server is a Dask {kind}, not a scheduler" if isinstance(kind, str) and kind
                           else "the server completed the Dask handshake but did not answer as a scheduler does")
    return ident


def check_scheduler(address: str, timeout: float = CONNECT_TIMEOUT_S) -> dict:
    """Verify that a Dask scheduler answers at *address*, within *timeout* seconds in all; return its identity.

    For ``tcp://`` the first message the server sends on connecting is read with a plain socket first (a
    Dask server's is its handshake, a few hundred bytes at most), so a server that sends nothing, closes or
    sends anything else is found out without letting the Dask client read it; then, for every protocol, the
    Dask handshake and an ``identity`` request must complete and the answer must come from a scheduler (not a
    worker). A refused connection is retried until the timeout (a scheduler may be starting up).

    Parameters
    ----------
    address : str
        E.g. ``tcp://host:8786``.
    timeout : float
        Seconds, in (0, 3600].

    Returns
    -------
    dict
        The scheduler's identity (``type``, ``id``, ``workers``, ...).

    Raises
    ------
    ParameterError
        ``no Dask scheduler at ADDRESS: <what happened>; ...`` or a malformed address.
    """
    require_dask()
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends, get_backend

    timeout = connect_timeout_value(timeout)
    if not isinstance(address, str) or not address.strip():
        raise ParameterError(f"--scheduler must be a Dask address such as tcp://host:8786, got {address!r}")
    scheme, loc = parse_address(address)
    try:
        get_backend(scheme)
    except ValueError:
        raise ParameterError(f"--scheduler {address}: unknown protocol {scheme!r} (Dask knows "
                             f"{', '.join(sorted(backends))})") from None
    deadline = time.monotonic() + timeout
    try:
        if scheme == "tcp":
            try:
                host, port = parse_host_port(loc)
            except ValueError as exc:
                raise ParameterError(f"--scheduler {address} is not a Dask address such as tcp://host:8786 "
                                     f"({exc})") from None
            _tcp_greeting(host, port, deadline)
        return _ask_identity(address, deadline)
    except _NoScheduler as exc:
        raise ParameterError(f"no Dask scheduler at {address}: {exc}; tried to connect and complete the Dask "
                             f"handshake for up to {timeout:g} s (--connect-timeout)") from None


@contextlib.contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None,
                connect_timeout: float = CONNECT_TIMEOUT_S, check: bool = True):
    """A dask.distributed Client: on *scheduler* (an address, verified by :func:`check_scheduler` first unless
    *check* is False because the caller just did), or on a new local cluster of *workers* processes with one
    thread each and OPENBLAS_NUM_THREADS=1."""
    distributed = require_dask()
    import logging

    if scheduler is not None:
        if check:
            check_scheduler(scheduler, connect_timeout)
        try:
            client = distributed.Client(scheduler, timeout=f"{connect_timeout}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ParameterError(f"no Dask scheduler at {scheduler}: the client could not connect ({exc}); tried "
                                 f"for up to {connect_timeout:g} s (--connect-timeout)") from exc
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
    """What :func:`run_sweep` did: the folder, the summary, the samples computed / reused, and the samples
    whose state left the model's validity region (``(index, t)``, t in s or NaN; sorted by index)."""

    out: Path
    summary: dict
    computed: int
    reused: int
    state: str
    left_validity: list[tuple[int, float]] = field(default_factory=list)


def run_sweep(spec: SweepSpec, out: str | os.PathLike, *, workers: int | None = None, scheduler: str | None = None,
              client=None, chunk_size: int | None = None, figures: bool = True, restart: bool = False,
              connect_timeout: float | None = None,
              progress: Callable[[int, int, tuple | None], None] | None = None,
              notice: Callable[[str], None] | None = None) -> SweepResult:
    """Run (or resume) *spec* into the folder *out*; see the module docstring.

    In order: the arguments are checked; *out* is checked (:func:`flmgen.atomic.check_destination`) and
    refused if another sweep writes there (:data:`LOCK_FILE`); a *scheduler* is verified
    (:func:`check_scheduler`); only then is *out* locked and created or resumed (:func:`open_folder`), the
    missing chunks computed and the final files written. The lock is released at the end, however the
    sweep ends.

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
    connect_timeout : float, optional
        Seconds to reach *scheduler* and complete its handshake (default :data:`CONNECT_TIMEOUT_S`);
        only with *scheduler*.
    progress : callable(done, total, chunk), optional
        Called with ``(0, total, None)`` before and ``(done, total, (start, stop))`` after each chunk;
        *done* and *total* count the samples of this run.
    notice : callable(str), optional
        Receives one-line notices (resuming, starting the cluster).

    Returns
    -------
    SweepResult
        Also when samples left the model's validity region (``left_validity``; the command line then exits
        non-zero after writing everything).

    Raises
    ------
    ParameterError
        Bad arguments, an output folder flmgen must not write or another sweep writes, no Dask scheduler
        at *scheduler*.
    """
    require_dask()
    for what, value, high in (("--workers", workers, 1024), ("--chunk-size", chunk_size, MAX_CHUNK_SIZE)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Integral)
                                  or not 1 <= value <= high):
            raise ParameterError(f"{what} must be an integer in [1, {high}], got {value!r}")
    timeout = connection_options(workers, scheduler, connect_timeout)
    say = notice or (lambda msg: None)
    out = Path(out)
    refuse_if_locked(out)  # before a cluster is contacted; writes nothing
    if scheduler is not None and client is None:
        check_scheduler(scheduler, timeout)  # before --out is created
    state, lock = open_folder(spec, out, restart)
    try:
        return _run_locked(spec, out, lock, state, workers, scheduler, client, chunk_size, figures, timeout,
                           progress, say)
    finally:
        lock.release()


def _run_locked(spec, out, lock, state, workers, scheduler, client, chunk_size, figures, timeout, progress,
                say) -> SweepResult:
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
            with dask_client(n_workers if scheduler is None else None, scheduler, timeout, check=False) as cl:
                computed = compute_chunks(spec, out, chunks, cl, progress)
        rows = load_chunks(spec, out)
    compute_wall = time.perf_counter() - wall0
    missing = [i for i in range(spec.samples) if i not in rows]
    if missing:
        raise FlmgenError(f"the sweep lacks {len(missing)} sample(s) after running (first {missing[0]}); rerun it")
    return _assemble(spec, out, lock, [rows[i] for i in range(spec.samples)], figures, computed, reused,
                     compute_wall, n_workers, state)


def _assemble(spec, out, lock, rows, figures, computed, reused, compute_wall, n_workers, state) -> SweepResult:
    summary = summarise(spec, rows)
    worst, median = worst_and_median(rows, spec.rank_by)
    trajs = {}
    from flmgen.sim import parametric_loop as paramloop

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
                          "ran (severity: diverged 2, care_failed 1, ok 0; NaN = +inf; ties: lower index); "
                          "median = lower median of the ok samples in that order")
    summary["run"] = {"computed_this_run": computed, "reused_from_chunks": reused, "compute_wall_s": compute_wall,
                      "workers": n_workers, "state": state}
    header, body = table(spec, rows)
    with atomic_folder(out, WHAT) as tmp:
        lock.renew(tmp / LOCK_FILE)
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
            from flmgen.plots.sweep_figures import write_sweep_figures

            write_sweep_figures(tmp, spec, header, body, trajs)
    lock.settle()
    left = sorted((r["index"], float(r.get("metrics", {}).get(LEFT_VALIDITY_T, math.nan)))
                  for r in rows if r["status"] == "left_validity")
    return SweepResult(out=Path(out), summary=summary, computed=computed, reused=reused, state=state,
                       left_validity=left)
