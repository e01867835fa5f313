"""``flmgen sweep`` against hostile input: a --scheduler that is no Dask scheduler, specs that make no sense
for their model, two sweeps into one folder, and samples whose state leaves the model's validity region.

Every command runs either through CliRunner or as a subprocess with a timeout, so a hang fails the test
instead of stalling the suite.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.errors import ModelValidityError, ParameterError

distributed = pytest.importorskip("distributed")

from flmgen.sweep import run as sw  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
#: a bound on any one command here (they take seconds); reaching it is a hang, and fails the test
HANG_S = 180


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    """flm2p: Table 1 with a tip payload, parametric (2 modes; parameters: the beam, hub_inertia, payload_mass)."""
    out = tmp_path_factory.mktemp("models")
    res = CliRunner().invoke(main, ["derive", "--modes", "2", "--parametric", "--params",
                                    str(ROOT / "examples" / "sweep_beam.toml"), "--name", "flm2p", "--out", str(out),
                                    "-q"])
    assert res.exit_code == 0, res.output
    return out / "flm2p"


def spec_text(model: Path, samples: int = 4, duration: float = 0.05, extra: str = "", rank_by: str | None = None,
              case: str = "kf-full") -> str:
    return (f'[model]\npath = "{model}"\n[scenario]\ncase = "{case}"\nduration = {duration}\n'
            f"[sampling]\nsamples = {samples}\nseed = 3\n" + (f'rank_by = "{rank_by}"\n' if rank_by else "")
            + '[parameters.payload_mass]\ndistribution = "uniform"\nlow = 0.0\nhigh = 0.5\n' + extra)


def write(folder: Path, text: str, name: str = "spec.toml") -> Path:
    p = folder / name
    p.write_text(text)
    return p


def env() -> dict:
    e = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    e.pop("FLMGEN_FAULT_INJECT", None)
    return e


def cli(*args, extra_env: dict | None = None, timeout: float = HANG_S) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from flmgen.cli.main import main; main()", "sweep", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env={**env(), **(extra_env or {})})


def error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith(("error:", "internal error:"))]


# --------------------------------------------------------------------------- --scheduler: not a Dask scheduler

class PlainServer:
    """A TCP server on a free loopback port that is no Dask scheduler.

    *mode*: ``garbage`` streams random bytes, ``banner`` sends a text greeting (as SSH or SMTP servers do) and
    keeps the connection open, ``nothing`` accepts and stays silent, ``close`` closes each connection at once,
    ``stall`` sends a plausible 8-byte length prefix and nothing else, ``frames`` a length prefix and that many
    random bytes (no Dask message).
    """

    def __init__(self, mode: str):
        self.mode = mode
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.stop = threading.Event()
        self.conns: list[socket.socket] = []
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        rng = np.random.default_rng(7)
        with contextlib.suppress(OSError):
            if self.mode == "close":
                conn.close()
                return
            if self.mode == "garbage":
                while not self.stop.is_set():
                    conn.sendall(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
            elif self.mode == "banner":
                conn.sendall(b"SSH-2.0-OpenSSH_9.6 not a scheduler\r\n")
            elif self.mode == "stall":
                conn.sendall(struct.pack("Q", 40))
            elif self.mode == "frames":
                conn.sendall(struct.pack("Q", 32) + rng.integers(0, 256, 32, dtype=np.uint8).tobytes())
            self.stop.wait(HANG_S)

    def close(self) -> None:
        self.stop.set()
        self.sock.close()
        for c in self.conns:
            with contextlib.suppress(OSError):
                c.close()


@pytest.mark.parametrize("mode", ["garbage", "banner", "nothing", "close", "stall", "frames"])
def test_a_server_that_is_no_dask_scheduler_is_exit_2_within_the_timeout_and_writes_nothing(tmp_path, model, mode):
    server = PlainServer(mode)
    try:
        spec = write(tmp_path, spec_text(model))
        out = tmp_path / "out"
        res = cli(spec, "--out", out, "--scheduler", server.address, "--connect-timeout", 2)
    finally:
        server.close()
    assert res.returncode == 2, (res.returncode, res.stderr)
    errs = error_lines(res.stderr)
    assert len(errs) == 1 and errs[0].startswith(f"error: no Dask scheduler at {server.address}"), res.stderr
    assert "2 s" in errs[0] and "--connect-timeout" in errs[0]  # what was tried, for how long
    assert "Traceback" not in res.stderr
    assert not out.exists()


def test_a_port_nobody_listens_on_is_exit_2_and_the_default_timeout_is_10_s(tmp_path, model):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    spec = write(tmp_path, spec_text(model))
    res = cli(spec, "--out", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", 1)
    assert res.returncode == 2, res.stderr
    errs = error_lines(res.stderr)
    assert len(errs) == 1 and errs[0].startswith(f"error: no Dask scheduler at tcp://127.0.0.1:{port}")
    assert "refused" in errs[0] and "1 s" in errs[0]
    assert not (tmp_path / "out").exists()
    server = PlainServer("close")  # ends at once, whatever the timeout: the message states the default
    try:
        res = cli(spec, "--out", tmp_path / "out", "--scheduler", server.address)
    finally:
        server.close()
    assert res.returncode == 2 and "10 s (--connect-timeout)" in res.stderr, res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, words", [
    (["--connect-timeout", "0"], "--connect-timeout must be"),
    (["--connect-timeout", "nan"], "--connect-timeout must be"),
    (["--connect-timeout", "-1"], "--connect-timeout must be"),
    (["--connect-timeout", "5"], "--connect-timeout applies to --scheduler"),
    (["--scheduler", "tcp://127.0.0.1:notaport"], "--scheduler"),
    (["--scheduler", "bogus://127.0.0.1:1"], "--scheduler"),
])
def test_bad_connection_options_are_exit_2(tmp_path, model, args, words):
    spec = write(tmp_path, spec_text(model))
    res = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "out"), *args])
    assert res.exit_code == 2, res.output
    assert words in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def test_a_real_tcp_scheduler_is_accepted_and_a_worker_address_is_not(tmp_path, model):
    spec = write(tmp_path, spec_text(model, samples=3))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp://",
                                  dashboard_address="127.0.0.1:0") as cluster:
        addr = cluster.scheduler.address
        assert addr.startswith("tcp://")
        res = cli(spec, "--out", tmp_path / "out", "--scheduler", addr, "--connect-timeout", 5, "--no-figures")
        assert res.returncode == 0, res.stderr
        _, rows = _read(tmp_path / "out" / "samples.csv")
        assert [int(r["index"]) for r in rows] == [0, 1, 2]
        worker = next(iter(cluster.scheduler.workers))
        res = cli(spec, "--out", tmp_path / "w", "--scheduler", worker, "--connect-timeout", 5)
    assert res.returncode == 2, res.stderr
    assert f"error: no Dask scheduler at {worker}" in res.stderr and "Worker" in res.stderr
    assert not (tmp_path / "w").exists()


def _read(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return (list(rows[0]) if rows else []), rows


# --------------------------------------------------------------------------- the spec makes sense for its model

def _invoke(tmp_path: Path, text: str, *args) -> tuple[object, Path]:
    spec = write(tmp_path, text, "nonsense.toml")
    res = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "out"), "--workers", "1",
                                    "--no-figures", *args])
    return res, spec


def _assert_refused(res, spec: Path, tmp_path: Path, *words: str) -> None:
    assert res.exit_code == 2, res.output
    errs = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errs) == 1, res.output
    assert str(spec) in errs[0], errs[0]  # the spec file
    for w in words:
        assert w in errs[0], (w, errs[0])
    assert "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def test_a_non_parametric_model_is_refused_naming_model_path(tmp_path):
    res, spec = _invoke(tmp_path, spec_text(ROOT / "generated" / "flm2"))
    _assert_refused(res, spec, tmp_path, "'model.path'", "not parametric", "--parametric")


def test_a_chain_is_refused_naming_model_path(tmp_path):
    res, spec = _invoke(tmp_path, spec_text(ROOT / "generated" / "arm2"))
    _assert_refused(res, spec, tmp_path, "'model.path'", "chain")


@pytest.mark.parametrize("name, words", [
    ("gravity", "flm2p has no parameter 'gravity'"),
    ("kelvin_voigt", "flm2p has no parameter 'kelvin_voigt'"),
    ("payload_inertia", "flm2p has no parameter 'payload_inertia'"),
    ("damping_ratios", "'parameters.damping_ratios'"),
    ("lenght", "'parameters.lenght'"),
])
def test_a_parameter_the_model_does_not_have_is_refused(tmp_path, model, name, words):
    extra = f'[parameters.{name}]\ndistribution = "uniform"\nlow = 0.001\nhigh = 0.002\n'
    res, spec = _invoke(tmp_path, spec_text(model, extra=extra))
    _assert_refused(res, spec, tmp_path, words)
    assert "payload_mass" in res.output  # the model's parameters are listed


@pytest.mark.parametrize("extra, words", [
    # one value beyond the limits resolve_params enforces: every parameter in [1e-60, 1e60]
    ('[parameters.youngs_modulus]\ndistribution = "uniform"\nlow = 1e9\nhigh = 1e61\n',
     ("'parameters.youngs_modulus.high'", "1e+61")),
    ('[parameters.length]\ndistribution = "grid"\nvalues = [1e-70, 0.9]\n', ("'parameters.length.values'",)),
    # a normal without bounds reaches values beyond them (cut at 8 std): the cut is named
    ('[parameters.density]\ndistribution = "normal"\nmean = 1e60\nrel_std = 0.1\nlower = 1e3\n',
     ("'parameters.density.upper'",)),
    # eta = I_H / (rho A L^3) <= 1e12
    ('[parameters.hub_inertia]\ndistribution = "uniform"\nlow = 1e-4\nhigh = 1e12\n',
     ("'parameters.hub_inertia.high'", "eta")),
    # each bound valid alone, the combination not: rho A = density width height above 1e60
    ('[parameters.density]\ndistribution = "uniform"\nlow = 1e3\nhigh = 1e40\n'
     '[parameters.width]\ndistribution = "uniform"\nlow = 0.003\nhigh = 1e30\n',
     ("parameters.density", "parameters.width", "rho*A")),
])
def test_ranges_beyond_the_models_parameter_limits_are_refused(tmp_path, model, extra, words):
    res, spec = _invoke(tmp_path, spec_text(model, extra=extra))
    _assert_refused(res, spec, tmp_path, *words)


def test_each_bound_of_the_joint_case_alone_is_accepted(model):
    base = {"model": {"path": str(model)}, "scenario": {"duration": 0.05}, "sampling": {"samples": 2, "seed": 1}}
    for name, high in (("density", 1e40), ("width", 1e30)):
        low = {"density": 1e3, "width": 0.003}[name]
        sw.spec_from_mapping({**base, "parameters": {name: {"distribution": "uniform", "low": low, "high": high}}})


@pytest.mark.parametrize("rank_by, case, words", [
    ("decay_9", "kf-full", ("'sampling.rank_by'", "decay_9", "decay_1, decay_2")),
    ("decay_0", "kf-full", ("'sampling.rank_by'", "decay_0")),
    ("estimation_rms", "sdre", ("'sampling.rank_by'", "estimation_rms", "sdre")),
])
def test_rank_keys_the_model_has_no_metric_for_are_refused(tmp_path, model, rank_by, case, words):
    res, spec = _invoke(tmp_path, spec_text(model, rank_by=rank_by, case=case))
    _assert_refused(res, spec, tmp_path, *words)


@pytest.mark.parametrize("rank_by", ["decay_1", "decay_2", "decay_max", "settling_time", "care_failures",
                                     "estimation_rms"])
def test_the_models_rank_keys_are_accepted(model, rank_by):
    spec = sw.spec_from_mapping({"model": {"path": str(model)}, "sampling": {"samples": 2, "seed": 1,
                                                                              "rank_by": rank_by},
                                 "parameters": {"payload_mass": {"distribution": "uniform", "low": 0, "high": 1}}})
    assert spec.rank_by == rank_by


def test_the_spec_is_validated_before_a_cluster_is_contacted(tmp_path, model):
    server = PlainServer("nothing")  # would stall a connection attempt for the whole timeout
    try:
        spec = write(tmp_path, spec_text(model, rank_by="decay_9"))
        res = cli(spec, "--out", tmp_path / "out", "--scheduler", server.address, "--connect-timeout", 60)
    finally:
        server.close()
    assert res.returncode == 2 and "'sampling.rank_by'" in res.stderr and "Dask" not in res.stderr, res.stderr
    assert not server.conns  # never connected
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- one sweep per folder

def _locked(path: Path) -> bool:
    """True if some process holds an exclusive flock on *path* (tested from here, independently)."""
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


@pytest.mark.slow  # a real sweep running in another process
def test_a_second_sweep_into_the_same_folder_is_refused_while_the_first_runs(tmp_path, model):
    spec = write(tmp_path, spec_text(model, samples=6, duration=1.0))
    out = tmp_path / "out"
    args = [sys.executable, "-c", "from flmgen.cli.main import main; main()", "sweep", str(spec), "--out", str(out),
            "--workers", "1", "--chunk-size", "1", "--no-figures"]
    first = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
    try:
        lock = out / sw.LOCK_FILE
        while first.poll() is None and not _locked(lock):
            time.sleep(0.05)
        assert first.poll() is None, first.communicate()
        chunks_before = sorted(p.name for p in (out / "chunks").iterdir())
        second = cli(spec, "--out", out, "--workers", 1, "--chunk-size", 1, "--no-figures")
        restart = cli(spec, "--out", out, "--workers", 1, "--restart")
        stdout, stderr = first.communicate(timeout=HANG_S)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    for res in (second, restart):
        assert res.returncode == 2, res.stderr
        errs = error_lines(res.stderr)
        assert len(errs) == 1 and "another flmgen sweep writes" in errs[0] and str(out) in errs[0], res.stderr
        assert "starting a local Dask cluster" not in res.stderr  # refused before any work
    assert first.returncode == 0, stderr
    assert "computed 6, reused 0" in stdout  # the first one did all the work, undisturbed
    assert set(chunks_before) <= {p.name for p in (out / "chunks").iterdir()}
    assert not _locked(out / sw.LOCK_FILE)  # released at the end
    third = cli(spec, "--out", out, "--workers", 1, "--no-figures")
    assert third.returncode == 0 and "computed 0, reused 6" in third.stdout, third.stderr


def test_the_lock_of_a_killed_sweep_is_released(tmp_path, model):
    spec = write(tmp_path, spec_text(model, samples=4))
    out = tmp_path / "out"
    killed = cli(spec, "--out", out, "--workers", 1, "--chunk-size", 1, "--no-figures",
                 extra_env={"FLMGEN_FAULT_INJECT": "sweep:chunks:1"})
    assert killed.returncode == -9, killed.stderr
    assert (out / sw.LOCK_FILE).is_file() and not _locked(out / sw.LOCK_FILE)
    again = cli(spec, "--out", out, "--workers", 1, "--chunk-size", 1, "--no-figures")
    assert again.returncode == 0, again.stderr
    assert "computed 3, reused 1" in again.stdout


def test_the_library_refuses_a_second_run_while_one_computes(tmp_path, model, monkeypatch):
    spec = sw.load_spec(write(tmp_path, spec_text(model, samples=2)))
    out = tmp_path / "out"
    seen = []

    def compute(spec_, out_, chunks, client, progress=None):
        seen.append(_locked(out_ / sw.LOCK_FILE))
        with pytest.raises(ParameterError, match="another flmgen sweep writes"):
            sw.run_sweep(spec_, out_, client=object(), figures=False)
        return real(spec_, out_, chunks, client, progress)

    real = sw.compute_chunks
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0") as cl, distributed.Client(cl) as client:
        monkeypatch.setattr(sw, "compute_chunks", compute)
        res = sw.run_sweep(spec, out, client=client, figures=False)
    assert seen == [True] and res.computed == 2
    assert (out / sw.LOCK_FILE).is_file() and not _locked(out / sw.LOCK_FILE)


# --------------------------------------------------------------------------- samples that leave the validity region

class _ValidityLoop:
    """A runner following the paramloop API: every third sample's state leaves the validity region."""

    T = 0.0421

    def run(self, params, *, case="kf-full", duration=2.0, reference=math.pi / 2, seed=0, keep_trajectory=False):
        if seed % 3 == 0:
            raise ModelValidityError(f"the state left the model's validity region at t = {self.T} s "
                                     "(M(q) is not positive definite)", state=np.zeros(6), t=self.T)
        m = {"settling_time": 1.0 + seed % 5, "overshoot": 0.0, "peak_torque": 5.0, "decay_1": 1.0, "decay_2": 1.0,
             "estimation_rms": 1e-4, "care_failures": 0, "diverged": False}
        traj = {"t": np.linspace(0, duration, 3), "x": np.zeros((3, 6)), "u": np.zeros(3), "xhat": None}
        return {"status": "ok", "message": "", "metrics": m, "trajectory": traj if keep_trajectory else None}


@pytest.fixture()
def local_client():
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address="127.0.0.1:0") as cl, distributed.Client(cl) as c:
        yield c


def test_a_sample_that_leaves_the_validity_region_is_its_own_row_kind(tmp_path, model, local_client, monkeypatch):
    from flmgen.sim import parametric_loop as paramloop

    monkeypatch.setattr(paramloop, "load", lambda model_dir: _ValidityLoop())
    spec = sw.load_spec(write(tmp_path, spec_text(model, samples=12)))
    res = sw.run_sweep(spec, tmp_path / "out", client=local_client, chunk_size=5, figures=False)
    header, rows = _read(tmp_path / "out" / "samples.csv")
    bad = [r for r in rows if int(r["seed"]) % 3 == 0]
    good = [r for r in rows if int(r["seed"]) % 3 != 0]
    assert bad and good and len(rows) == 12
    for r in bad:
        assert r["status"] == "left_validity"
        assert float(r["left_validity_t"]) == _ValidityLoop.T
        assert "validity region" in r["message"] and "ModelValidityError" in r["message"]
    for r in good:
        assert r["status"] == "ok" and math.isnan(float(r["left_validity_t"]))
        assert float(r["settling_time"]) == 1.0 + int(r["seed"]) % 5  # the other samples are kept whole
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["counts"]["left_validity"] == len(bad) and s["counts"]["ok"] == len(good)
    assert s["failures"]["left_validity"] == len(bad)
    assert res.left_validity == sorted((int(r["index"]), _ValidityLoop.T) for r in bad)
    assert s["worst"]["status"] == "ok" and s["median"]["status"] == "ok"  # ranked among the samples that ran


def test_the_command_exits_non_zero_after_writing_everything(tmp_path, model, local_client, monkeypatch):
    from flmgen.sim import parametric_loop as paramloop

    monkeypatch.setattr(paramloop, "load", lambda model_dir: _ValidityLoop())
    monkeypatch.setattr(sw, "dask_client", lambda *a, **k: contextlib.nullcontext(local_client))
    spec = write(tmp_path, spec_text(model, samples=7))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 3, res.output  # results written, flagged (EXIT_INCOMPLETE)
    _, rows = _read(out / "samples.csv")
    n_bad = sum(int(r["seed"]) % 3 == 0 for r in rows)
    assert len(rows) == 7 and 0 < n_bad < 7
    errs = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert errs == [errs[0]] and res.output.rstrip().splitlines()[-1] == errs[0]  # one line, the last
    assert f"{n_bad} of 7 samples left the model's validity region" in errs[0]
    assert str(out) in errs[0] and "left_validity" in errs[0]
    for f in ("samples.csv", "summary.json", "median.csv", "hist.png"):
        assert (out / f).is_file(), f
    # a rerun computes nothing and says the same
    again = CliRunner().invoke(main, ["sweep", str(spec), "--out", str(out), "--workers", "1"])
    assert again.exit_code == 3 and "computed 0, reused 7" in again.output and errs[0] in again.output
