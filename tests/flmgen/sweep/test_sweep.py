"""``flmgen sweep`` (flmgen/sweep/run.py, sweep_cli.py): spec validation, deterministic sampling, Dask runs
(determinism across worker counts, resume after a kill, status rows), the table, the summary, the CLI.

Written against the runner API of :mod:`flmgen.sim.parametric_loop` only, so every test holds for the real
parametric runner as for the stand-in: nothing here assumes the parameters have (or lack) an effect.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from flmgen.cli.main import main
from flmgen.errors import ParameterError, SimulationError

distributed = pytest.importorskip("distributed")

from flmgen.sweep import run as sw  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
FLM2 = ROOT / "generated" / "flm2"
#: the swept model: flm2p, parametric, derived by _swept_model
MODEL: Path = FLM2

SPEC = """
[model]
path = "{model}"
[scenario]
case = "kf-full"
duration = {duration}
[sampling]
samples = {samples}
seed = {seed}
[parameters.youngs_modulus]
distribution = "normal"
mean = 71e9
rel_std = 0.05
lower = 60e9
upper = 80e9
[parameters.payload_mass]
distribution = "uniform"
low = 0.0
high = 0.5
[parameters.hub_inertia]
distribution = "uniform"
nominal = 5.8598e-4
rel = 0.1
"""


@pytest.fixture(scope="module", autouse=True)
def _swept_model(tmp_path_factory):
    """Sweep a parametric model (`flmgen derive --parametric`, with the example's payload)."""
    global MODEL
    out = tmp_path_factory.mktemp("models")
    res = CliRunner().invoke(main, ["derive", "--modes", "2", "--parametric", "--params",
                                    str(ROOT / "examples" / "sweep_beam.toml"), "--name", "flm2p", "--out",
                                    str(out), "-q"])
    assert res.exit_code == 0, res.output
    MODEL = out / "flm2p"
    yield
    MODEL = FLM2


def write_spec(folder: Path, samples=12, seed=5, duration=0.1, name="spec.toml", text=SPEC) -> Path:
    p = folder / name
    p.write_text(text.format(model=MODEL, samples=samples, seed=seed, duration=duration))
    return p


def read_table(path: Path) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return list(rows[0].keys()) if rows else [], rows


def read_table_bytes(data: bytes) -> list[dict]:
    return list(csv.DictReader(data.decode().splitlines()))


@pytest.fixture(scope="module")
def client():
    """Two one-thread workers in this process (no process start-up)."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address="127.0.0.1:0") as cl, \
            distributed.Client(cl) as c:
        yield c


def env():
    e = dict(os.environ, OPENBLAS_NUM_THREADS="1", MPLBACKEND="Agg")
    e.pop("FLMGEN_FAULT_INJECT", None)
    return e


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-c", "from flmgen.cli.main import main; main()", "sweep", *map(str, args)], capture_output=True,
                          text=True, timeout=300, env=kw.get("env", env()))


# --------------------------------------------------------------------------- spec validation

def _mapping(**changes):
    data = {"model": {"path": str(MODEL)}, "scenario": {"case": "kf-full", "duration": 0.1},
            "sampling": {"samples": 10, "seed": 1},
            "parameters": {"payload_mass": {"distribution": "uniform", "low": 0.0, "high": 0.5}}}
    for path, value in changes.items():
        keys = path.split("__")
        d = data
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        if value is None:
            d.pop(keys[-1], None)
        else:
            d[keys[-1]] = value
    return data


@pytest.mark.parametrize("changes, words", [
    ({"scenario__speed": 3}, "scenario.speed"),
    ({"extra": {}}, "spec.extra"),
    ({"model__path": "no_such_model_xyz"}, "model.path"),
    ({"model": None}, "[model]"),
    ({"sampling__samples": 0}, "sampling.samples"),
    ({"sampling__samples": 10**7}, "sampling.samples"),
    ({"sampling__samples": 2.5}, "sampling.samples"),
    ({"sampling__seed": -1}, "sampling.seed"),
    ({"sampling__seed": None}, "sampling.seed"),
    ({"sampling__rank_by": "wall"}, "sampling.rank_by"),
    ({"scenario__case": "all"}, "scenario.case"),
    ({"scenario__duration": float("inf")}, "scenario.duration"),
    ({"scenario__duration": 0}, "scenario.duration"),
    ({"scenario__reference": 1e3}, "scenario.reference"),
    ({"parameters": {}}, "[parameters] is empty"),
    ({"parameters__lenght": {"distribution": "uniform", "low": 0.5, "high": 1}}, "parameters.lenght"),
    ({"parameters__payload_mass__distribution": "lognormal"}, "parameters.payload_mass.distribution"),
    ({"parameters__payload_mass__high": -1.0}, "low < high"),
    ({"parameters__payload_mass__low": -0.1}, "payload_mass must be >= 0"),
    ({"parameters__payload_mass__mode": 2}, "parameters.payload_mass.mode"),
    ({"parameters__payload_mass__high": None}, "parameters.payload_mass.high"),
    ({"parameters__length": {"distribution": "normal", "mean": 0.9, "rel_std": 0.5}}, "parameters.length.lower"),
    ({"parameters__length": {"distribution": "normal", "mean": 0.9}}, "exactly one of"),
    ({"parameters__length": {"distribution": "normal", "mean": 0.9, "std": 0.01, "lower": 2.0, "upper": 3.0}},
     "almost none"),
    ({"parameters__length": {"distribution": "grid", "values": [0.8, 0.8]}}, "twice"),
    ({"parameters__length": {"distribution": "grid", "values": [0.8, 0.9, 1.0]}}, "multiple of the grid size 3"),
    ({"parameters__hub_inertia": {"distribution": "uniform", "nominal": 1e-3, "rel": 1.5}}, "hub_inertia.rel"),
])
def test_bad_specs_name_the_key(changes, words):
    with pytest.raises(ParameterError) as err:
        sw.spec_from_mapping(_mapping(**changes))
    assert words in str(err.value)


def test_a_good_spec_is_normalised_and_its_hash_ignores_sample_count_and_location(tmp_path):
    a = sw.load_spec(write_spec(tmp_path, samples=12))
    b = sw.load_spec(write_spec(tmp_path, samples=40, name="b.toml"))
    c = sw.load_spec(write_spec(tmp_path, samples=12, seed=6, name="c.toml"))
    assert a.samples == 12 and a.case == "kf-full" and a.duration == 0.1
    assert a.reference == pytest.approx(math.pi / 2)  # the default step
    assert [p.name for p in a.parameters] == ["youngs_modulus", "payload_mass", "hub_inertia"]
    hub = a.parameters[2]
    assert (hub.low, hub.high) == pytest.approx((5.8598e-4 * 0.9, 5.8598e-4 * 1.1))
    assert a.hash == b.hash and a.hash != c.hash
    with pytest.raises(ParameterError, match="not valid TOML"):
        sw.load_spec(write_spec(tmp_path, text="[model\n", name="bad.toml"))


# --------------------------------------------------------------------------- sampling

def test_samples_depend_only_on_seed_and_index_and_follow_their_distributions(tmp_path):
    spec = sw.load_spec(write_spec(tmp_path, samples=4000))
    again = sw.load_spec(write_spec(tmp_path, samples=10, name="again.toml"))
    draws = [sw.sample_params(spec, i) for i in range(4000)]
    assert draws[1234] == sw.sample_params(again, 1234)  # another spec object, another sample count
    assert [sw.sample_params(spec, i) for i in (7, 3, 7)][0] == draws[7]  # order of evaluation is irrelevant
    assert sw.sample_seed(spec, 5) == sw.sample_seed(again, 5) and sw.sample_seed(spec, 5) != sw.sample_seed(spec, 6)
    seeds = {sw.sample_seed(spec, i) for i in range(4000)}
    assert len(seeds) == 4000 and all(0 <= s < 2**63 for s in seeds)
    e = np.array([d["youngs_modulus"] for d in draws])
    m = np.array([d["payload_mass"] for d in draws])
    h = np.array([d["hub_inertia"] for d in draws])
    assert e.min() >= 60e9 and e.max() <= 80e9 and m.min() >= 0 and m.max() <= 0.5
    assert h.min() >= 5.8598e-4 * 0.9 and h.max() <= 5.8598e-4 * 1.1
    # moments, with tolerances of about 5 standard errors
    assert abs(m.mean() - 0.25) < 5 * 0.5 / math.sqrt(12 * 4000)
    assert abs(e.mean() - 71e9) < 5 * 3.55e9 / math.sqrt(4000)
    trunc_sd = 3.55e9 * 0.9498  # sd of the normal truncated at about -3.1 and +2.5 sigma
    assert abs(e.std() - trunc_sd) / trunc_sd < 0.05
    other = sw.load_spec(write_spec(tmp_path, samples=10, seed=6, name="other.toml"))
    assert sw.sample_params(other, 0) != draws[0]


def test_grids_cycle_through_the_product_with_fresh_noise_per_sample():
    data = _mapping(parameters={"length": {"distribution": "grid", "values": [0.8, 0.9]},
                                "payload_mass": {"distribution": "grid", "low": 0.0, "high": 0.5, "count": 3},
                                "hub_inertia": {"distribution": "uniform", "low": 5e-4, "high": 6e-4}})
    data["sampling"].pop("samples")
    spec = sw.spec_from_mapping(data)
    assert spec.samples == 6 and spec.grid_size == 6
    points = [(sw.sample_params(spec, i)["length"], sw.sample_params(spec, i)["payload_mass"]) for i in range(6)]
    assert points == [(0.8, 0.0), (0.8, 0.25), (0.8, 0.5), (0.9, 0.0), (0.9, 0.25), (0.9, 0.5)]
    data["sampling"]["samples"] = 12
    spec12 = sw.spec_from_mapping(data)
    assert sw.sample_params(spec12, 7)["length"] == sw.sample_params(spec12, 1)["length"]
    assert sw.sample_seed(spec12, 7) != sw.sample_seed(spec12, 1)


def test_chunk_plans_cover_the_missing_samples_exactly():
    missing = [0, 1, 2, 3, 4, 9, 10, 11, 20]
    plan = sw.plan_chunks(missing, 2)
    covered = [i for a, b in plan for i in range(a, b)]
    assert covered == missing and all(b - a <= 2 for a, b in plan)
    assert sw.default_chunk_size(200) == 15 and sw.default_chunk_size(1) == 1
    assert sw.default_chunk_size(10_000) == 100


# --------------------------------------------------------------------------- sweeps on Dask

def test_sweep_writes_the_table_summary_trajectories_and_figures(tmp_path, client):
    spec = sw.load_spec(write_spec(tmp_path, samples=10))
    out = tmp_path / "out"
    res = sw.run_sweep(spec, out, client=client, chunk_size=3)
    assert res.computed == 10 and res.reused == 0
    header, rows = read_table(out / "samples.csv")
    assert header[:6] == ["index", "seed", "status", "youngs_modulus", "payload_mass", "hub_inertia"]
    assert header[-1] == "message"
    for col in ("settling_time", "overshoot", "peak_torque", "decay_1", "decay_2", "estimation_rms",
                "care_failures", "diverged"):
        assert col in header
    assert [int(r["index"]) for r in rows] == list(range(10))
    for r in rows:
        i = int(r["index"])
        assert int(r["seed"]) == sw.sample_seed(spec, i)
        assert {k: float(r[k]) for k in ("youngs_modulus", "payload_mass", "hub_inertia")} == sw.sample_params(spec, i)
        assert r["status"] in sw.STATUSES
    s = json.loads((out / "summary.json").read_text())
    assert s["samples"] == 10 and sum(s["counts"].values()) == 10
    assert s["counts"] == {st: sum(r["status"] == st for r in rows) for st in sw.STATUSES}
    assert len(list((out / "chunks").glob("chunk-*.json"))) == 4  # 3 + 3 + 3 + 1
    assert (out / ".flmgen-output").is_file()
    for label in ("worst", "median"):
        if s[label] is not None and s[label]["trajectory"]:
            t = np.loadtxt(out / f"{label}.csv", delimiter=",", skiprows=1)
            assert t.shape[0] >= 2 and t[-1, 0] == pytest.approx(0.1)
            assert s[label]["rerun_reproduced"] is True
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "hist.png" in pngs and "scatter_peak_torque.png" in pngs
    assert all((out / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def _independent_percentile(values: list[float], q: float) -> float:
    """statistics.quantiles' inclusive method at q % (n = 100 cut points)."""
    if len(values) == 1:
        return values[0]
    return statistics.quantiles(values, n=100, method="inclusive")[int(q) - 1]


def test_summary_percentiles_and_counts_come_from_the_table(tmp_path, client):
    spec = sw.load_spec(write_spec(tmp_path, samples=9))
    out = tmp_path / "out"
    sw.run_sweep(spec, out, client=client, figures=False)
    header, rows = read_table(out / "samples.csv")
    s = json.loads((out / "summary.json").read_text())
    cols = [c for c in header if c not in ("index", "seed", "status", "message")]
    for c in cols:
        stats = s["parameters"].get(c) or s["metrics"][c]
        vals = [float(r[c]) for r in rows]
        real = [v for v in vals if not math.isnan(v)]
        fin = [v for v in real if math.isfinite(v)]
        assert stats["n"] == 9 and stats["finite"] == len(fin) and stats["nan"] == 9 - len(real)
        assert stats["inf"] == len(real) - len(fin)
        if fin and len(fin) == len(real):
            for q in sw.PERCENTILES:
                assert stats[f"p{q}"] == pytest.approx(_independent_percentile(fin, q), rel=1e-12, abs=1e-300), (c, q)
            assert stats["min"] == min(fin) and stats["max"] == max(fin)
            assert stats["mean"] == pytest.approx(statistics.fmean(fin), rel=1e-12, abs=1e-300)
        elif real and len(fin) == 0:
            assert stats["p50"] is None  # every value +inf
    f = s["failures"]
    assert f["diverged"] == sum(r["status"] == "diverged" for r in rows)
    cf = [float(r["care_failures"]) for r in rows if math.isfinite(float(r["care_failures"]))]
    assert f["samples_with_care_failures"] == sum(v > 0 for v in cf)


def test_worst_and_median_follow_the_documented_order():
    inf = math.inf

    def row(i, status="ok", settle=inf, d1=1.0, d2=1.0, torque=5.0):
        return {"index": i, "status": status, "metrics": {"settling_time": settle, "decay_1": d1, "decay_2": d2,
                                                          "peak_torque": torque}}

    rows = [row(0, d1=inf, d2=1.87), row(1, d1=inf, d2=inf, torque=1.0), row(2, d1=1.2, d2=1.3),
            row(3, d1=inf, d2=1.5, torque=9.0), row(4, status="invalid_params", d1=inf, d2=inf)]
    worst, median = sw.worst_and_median(rows, "settling_time")
    assert worst["index"] == 1  # two modes not decayed beat one, whatever the torque
    assert median["index"] == 3  # ok order: 2 (none stuck), 3 (one stuck, 1.5), 0 (one stuck, 1.87), 1
    rows.append(row(5, status="care_failed", settle=1.0, d1=0.1, d2=0.1))
    assert sw.worst_and_median(rows, "settling_time")[0]["index"] == 5  # severity first
    rows.append(row(6, status="diverged", settle=1.0, d1=0.1, d2=0.1))
    assert sw.worst_and_median(rows, "settling_time")[0]["index"] == 6
    finite = [row(i, settle=s) for i, s in enumerate([3.0, 1.0, 2.0, 2.0])]
    worst, median = sw.worst_and_median(finite, "settling_time")
    assert worst["index"] == 0 and median["index"] == 2  # ties to the lower index


def test_percentile_with_infinite_values():
    assert sw.percentile([1.0, 2.0, 3.0, 4.0], 50) == 2.5
    assert sw.percentile([1.0, 2.0, math.inf, math.inf], 50) == math.inf
    assert sw.percentile([1.0, 2.0, 3.0, math.inf], 25) == pytest.approx(1.75)
    assert math.isnan(sw.percentile([], 50))


def test_resume_computes_only_missing_chunks_and_refuses_another_spec(tmp_path, client):
    spec = sw.load_spec(write_spec(tmp_path, samples=8))
    out = tmp_path / "out"
    sw.run_sweep(spec, out, client=client, chunk_size=2, figures=False)
    first = (out / "samples.csv").read_bytes()
    (out / "chunks" / "chunk-00000004-00000006.json").unlink()
    notices = []
    res = sw.run_sweep(spec, out, client=client, chunk_size=5, figures=False, notice=notices.append)
    assert res.computed == 2 and res.reused == 6 and res.state == "resumed"
    assert "6 of 8 samples done" in notices[0]
    assert (out / "samples.csv").read_bytes() == first
    more = sw.load_spec(write_spec(tmp_path, samples=11, name="more.toml"))  # same identity, more samples
    res = sw.run_sweep(more, out, client=client, figures=False)
    assert res.computed == 3 and res.reused == 8
    assert json.loads((out / "sweep.json").read_text())["samples"] == 11
    assert read_table(out / "samples.csv")[1][:8] == read_table_bytes(first)
    other = sw.load_spec(write_spec(tmp_path, samples=8, seed=99, name="other.toml"))
    with pytest.raises(ParameterError, match="another spec.*--restart"):
        sw.run_sweep(other, out, client=client, figures=False)
    res = sw.run_sweep(other, out, client=client, figures=False, restart=True)
    assert res.state == "restarted" and res.computed == 8 and res.reused == 0


class _FakeLoop:
    """A runner following the paramloop API whose samples end in every status (and one that raises)."""

    def run(self, params, *, case="kf-full", duration=2.0, reference=math.pi / 2, seed=0, keep_trajectory=False):
        k = seed % 5
        nan = float("nan")
        base = {"settling_time": 1.0 + (seed % 7), "overshoot": 0.0, "peak_torque": 5.0, "decay_1": 1.0,
                "decay_2": 1.0, "estimation_rms": 1e-4, "care_failures": 0, "diverged": False}
        traj = {"t": np.linspace(0, duration, 5), "x": np.zeros((5, 6)), "u": np.zeros(5), "xhat": None}
        if k == 0:
            raise RuntimeError("the runner crashed")
        if k == 1:
            return {"status": "diverged", "message": "diverged at t = 0.1 s",
                    "metrics": {**base, "settling_time": nan, "diverged": True}, "trajectory": None}
        if k == 2:
            return {"status": "care_failed", "message": "no gain", "metrics": {**base, "care_failures": 3},
                    "trajectory": traj if keep_trajectory else None}
        if k == 3:
            return {"status": "invalid_params", "message": "bad", "metrics": {}, "trajectory": None}
        return {"status": "ok", "message": "", "metrics": base, "trajectory": traj if keep_trajectory else None}


def test_failing_samples_are_rows_with_their_status_never_a_crash(tmp_path, client, monkeypatch):
    from flmgen.sim import parametric_loop as paramloop

    monkeypatch.setattr(paramloop, "load", lambda model_dir: _FakeLoop())  # the workers run in this process
    spec = sw.load_spec(write_spec(tmp_path, samples=30))
    out = tmp_path / "out"
    res = sw.run_sweep(spec, out, client=client, chunk_size=7)
    _, rows = read_table(out / "samples.csv")
    expect = {0: "error", 1: "diverged", 2: "care_failed", 3: "invalid_params", 4: "ok"}
    for r in rows:
        assert r["status"] == expect[int(r["seed"]) % 5]
    assert "RuntimeError: the runner crashed" in {r["message"] for r in rows}
    s = res.summary
    assert s["counts"] == {st: sum(r["status"] == st for r in rows) for st in sw.STATUSES}
    assert s["failures"]["samples_with_care_failures"] == s["counts"]["care_failed"]
    # worst: a diverged sample (severity 2); median: an ok sample, the lower median by settling time
    assert s["worst"]["status"] == "diverged"
    ok = sorted((float(r["settling_time"]), int(r["index"])) for r in rows if r["status"] == "ok")
    assert s["median"]["index"] == ok[(len(ok) - 1) // 2][1]
    assert s["worst"]["trajectory"] is None and (out / "median.csv").is_file()


def test_a_lost_chunk_stops_the_sweep_clearly_and_a_rerun_computes_only_it(tmp_path, client, monkeypatch):
    real = sw.run_chunk

    def flaky(spec, start, stop):
        if start == 3:
            raise OSError("worker lost")
        return real(spec, start, stop)

    monkeypatch.setattr(sw, "run_chunk", flaky)
    spec = sw.load_spec(write_spec(tmp_path, samples=9))
    with pytest.raises(SimulationError, match=r"1 chunk\(s\) failed on the cluster \(samples 3-5: OSError: worker "
                                              r"lost\); the 2 finished chunk\(s\) are kept"):
        sw.run_sweep(spec, tmp_path / "out", client=client, chunk_size=3, figures=False)
    monkeypatch.setattr(sw, "run_chunk", real)
    res = sw.run_sweep(spec, tmp_path / "out", client=client, chunk_size=3, figures=False)
    assert (res.computed, res.reused) == (3, 6)


def test_an_existing_cluster_by_its_scheduler_address(tmp_path, client, monkeypatch):
    spec = sw.load_spec(write_spec(tmp_path, samples=4))
    ref = sw.run_sweep(spec, tmp_path / "ref", client=client, figures=False)
    res = sw.run_sweep(spec, tmp_path / "out", scheduler=client.scheduler.address, figures=False)
    assert res.computed == 4 and (tmp_path / "out" / "samples.csv").read_bytes() == \
        (tmp_path / "ref" / "samples.csv").read_bytes() and ref.computed == 4
    with pytest.raises(ParameterError, match="no Dask scheduler at tcp://127.0.0.1:9: nothing accepts"):
        sw.run_sweep(spec, tmp_path / "o2", scheduler="tcp://127.0.0.1:9", figures=False, connect_timeout=1)
    assert not (tmp_path / "o2").exists()


def test_a_diverging_scenario_is_a_table_of_status_rows(tmp_path, client):
    text = SPEC.replace("duration = {duration}", "duration = {duration}\nreference = 60.0")
    spec = sw.load_spec(write_spec(tmp_path, samples=4, text=text))
    res = sw.run_sweep(spec, tmp_path / "out", client=client, figures=False)
    _, rows = read_table(tmp_path / "out" / "samples.csv")
    assert len(rows) == 4 and all(r["status"] in sw.STATUSES for r in rows)
    assert sum(res.summary["counts"].values()) == 4


def test_parquet_table_when_pyarrow_is_present(tmp_path, client):
    pq = pytest.importorskip("pyarrow.parquet")
    spec = sw.load_spec(write_spec(tmp_path, samples=3))
    sw.run_sweep(spec, tmp_path / "out", client=client, figures=False)
    t = pq.read_table(tmp_path / "out" / "samples.parquet").to_pydict()
    _, rows = read_table(tmp_path / "out" / "samples.csv")
    assert t["index"] == [0, 1, 2] and t["seed"] == [int(r["seed"]) for r in rows]


# --------------------------------------------------------------------------- the command, real processes

@pytest.mark.slow  # real worker processes, a kill and a resume
def test_same_table_on_1_and_2_worker_processes_and_resume_after_sigkill(tmp_path):
    spec = write_spec(tmp_path, samples=16)
    one = cli(spec, "--out", tmp_path / "one", "--workers", 1, "--no-figures", "--chunk-size", 16)
    assert one.returncode == 0, one.stderr
    assert "computed 16, reused 0" in one.stdout
    # a sweep on 2 workers, SIGKILLed (client and cluster) after its 3rd chunk file
    killed = cli(spec, "--out", tmp_path / "two", "--workers", 2, "--no-figures", "--chunk-size", 2,
                 env={**env(), "FLMGEN_FAULT_INJECT": "sweep:chunks:3"})
    assert killed.returncode == -9, killed.stderr
    kept = {tuple(int(v) for v in p.stem.split("-")[1:]) for p in (tmp_path / "two" / "chunks").glob("chunk-*.json")}
    assert len(kept) == 3 and not (tmp_path / "two" / "samples.csv").exists()
    again = cli(spec, "--out", tmp_path / "two", "--workers", 2, "--no-figures", "--chunk-size", 2)
    assert again.returncode == 0, again.stderr
    assert f"resuming the sweep in {tmp_path / 'two'}: 6 of 16 samples done, 10 to compute" in again.stderr
    assert "computed 10, reused 6" in again.stdout
    ran = {(int(a), int(b) + 1) for a, b in re.findall(r"samples (\d+)-(\d+) done: ", again.stderr)}
    assert again.stderr.count(" done: ") == 5  # one line per chunk
    assert ran == {(a, a + 2) for a in range(0, 16, 2)} - kept  # exactly the chunks the killed run had not written
    assert (tmp_path / "two" / "samples.csv").read_bytes() == (tmp_path / "one" / "samples.csv").read_bytes()


def test_cli_errors_exit_2_with_one_line_and_write_nothing(tmp_path, monkeypatch):
    runner = CliRunner()
    spec = write_spec(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_text(spec.read_text().replace("[sampling]", "[sampling]\nsampels = 3"))
    cases = [
        ([bad, "--out", tmp_path / "o"], f"error: sweep spec {bad}: unknown key 'sampling.sampels'"),
        ([tmp_path / "missing.toml", "--out", tmp_path / "o"], "error: cannot read sweep spec"),
        ([spec, "--out", tmp_path / "o", "--workers", 0], "error: --workers must be an integer in [1, 1024], got 0"),
        ([spec, "--out", tmp_path / "o", "--workers", 2, "--scheduler", "tcp://127.0.0.1:1"], "either --workers"),
        ([spec, "--out", tmp_path / "o", "--chunk-size", 0], "error: --chunk-size must be an integer in [1, 100000]"),
    ]
    for args, words in cases:
        res = runner.invoke(main, ["sweep", *map(str, args)])
        assert res.exit_code == 2, (args, res.output)
        assert words in res.output and "Traceback" not in res.output
        assert not (tmp_path / "o").exists()
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    res = runner.invoke(main, ["sweep", str(spec), "--out", str(foreign)])
    assert res.exit_code == 2 and "was not written by flmgen" in res.output
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    monkeypatch.setitem(sys.modules, "distributed", None)  # dask not installed
    res = runner.invoke(main, ["sweep", str(spec), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "needs dask.distributed: pip install 'flmgen[sweep]'" in res.output


# --------------------------------------------------------------------------- the build cache under concurrency

BUILD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    while not Path(sys.argv[1]).exists():
        time.sleep(0.001)
    from flmgen.sim.compiled_loop import _library
    lib = _library(Path(sys.argv[2]), "flm2", 1)
    print(lib.lib._name, [int(lib.lib.flm2_sdre_sizes(i)) for i in range(5)] == list(lib.sizes))
""")


def test_concurrent_first_builds_in_one_cache_are_safe(tmp_path):
    cache, go = tmp_path / "cache", tmp_path / "go"
    e = {**env(), "FLMGEN_CACHE": str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", BUILD, str(go), str(FLM2)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=e) for _ in range(2)]
    time.sleep(1.0)  # both are waiting at the start line
    go.touch()
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), [o[1] for o in outs]
    lines = [o[0].split() for o in outs]
    assert len({ln[0] for ln in lines}) == 1 and all(ln[1] == "True" for ln in lines)  # one library, loaded
    built = sorted(p.name for p in cache.iterdir())
    assert not [n for n in built if n.endswith(".tmp")], built  # no half-written leftovers
    assert sum(n.startswith("flm2_fastloop-") for n in built) == 1
