"""What ``flmgen animate`` and ``flmgen modes`` draw from and write to.

* The model of a result: ``metrics.json`` records the model's folder and
  description hash; ``animate`` draws with the model found there only when it is
  the one that produced the result (exit 2 otherwise), by name only for results
  that record no folder (with a notice), and ``--model`` overrides.
* ``--out``: a file flmgen did not write is never overwritten (``--force`` does);
  a write is atomic, and a killed one leaves the previous file.
* A damaged case CSV is one ``error:`` line naming the file and line, exit 2.
* A run marked incomplete in ``metrics.json`` is drawn, with a notice.

Models are derived (1 mode, about 2 s) and simulated (0.02 s) for real into
``tmp_path``; the trajectories of the CSV tests are written here.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from flmgen.cli.main import main
from flmgen.model.loader import load_model

FLMGEN = [sys.executable, "-c", "import sys; from flmgen.cli.main import main; sys.exit(main())"]
NAMES = ["theta", "theta_dot", "delta1", "delta1_dot", "delta2", "delta2_dot"]
FAST = ["--fps", "5", "--duration", "0.2", "--dpi", "30"]


def invoke(*args, cwd=None):
    if cwd is None:
        return CliRunner().invoke(main, [str(a) for a in args])
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return CliRunner().invoke(main, [str(a) for a in args])
    finally:
        os.chdir(old)


def _error_line(res) -> str:
    """The run's one ``error:`` line (and that there is exactly one, with no traceback or NumPy text)."""
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, res.output
    assert "Traceback" not in res.output and "internal error" not in res.output
    return lines[0]


# --- the model a result is drawn with -------------------------------------------------------------

BEAM = """[beam]
length = {length}
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
[hub]
inertia = 5.8598e-4
"""


def _derive(root: Path, length: float = 0.9) -> Path:
    params = root / f"beam-{length}.toml"
    params.write_text(BEAM.format(length=length))
    res = invoke("derive", "--modes", "1", "--params", params, "--name", "m1", "--out", root / "models", "-q")
    assert res.exit_code == 0, res.output
    return root / "models" / "m1"


def _simulate(root: Path, model: str | Path, out: Path) -> dict:
    res = invoke("simulate", "--model", model, "--case", "sdre", "--duration", "0.02", "--no-figures", "-q",
                 "--out", out, cwd=root)
    assert res.exit_code == 0, res.output
    return json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def derived(tmp_path_factory):
    """A model m1 derived into ROOT/models and a run of it in ROOT/run (the model given relative to ROOT)."""
    root = tmp_path_factory.mktemp("prov")
    folder = _derive(root)
    metrics = _simulate(root, "models/m1", root / "run")
    return root, folder, metrics


def test_metrics_record_the_models_folder_and_description_hash(derived):
    root, folder, metrics = derived
    desc = json.loads((folder / "model.json").read_text())
    assert metrics["model"]["name"] == "m1"
    assert metrics["model"]["path"] == os.path.abspath(folder)  # absolute: the run was given models/m1
    assert metrics["model"]["description_hash"] == desc["content_hash"]
    assert metrics["model"]["source_hash"] == desc["input_hash"]


def test_animate_draws_with_the_recorded_model_from_another_folder(derived, tmp_path, monkeypatch):
    """The recorded folder is used, not the name: from elsewhere no model 'm1' could be found by name."""
    root, _, _ = derived
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FLMGEN_GENERATED", str(tmp_path / "none"))
    out = tmp_path / "a.gif"
    res = invoke("animate", root / "run", *FAST, "--out", out)
    assert res.exit_code == 0, res.output
    assert "warning:" not in res.output and out.is_file()


def test_animate_refuses_a_model_rederived_since_the_run(tmp_path):
    folder = _derive(tmp_path)
    metrics = _simulate(tmp_path, folder, tmp_path / "run")
    old_hash = metrics["model"]["description_hash"]
    _derive(tmp_path, length=0.8)  # same name, same states, another beam
    new_hash = json.loads((folder / "model.json").read_text())["content_hash"]
    assert new_hash != old_hash
    out = tmp_path / "a.gif"
    line = _error_line(invoke("animate", tmp_path / "run", *FAST, "--out", out))
    assert old_hash in line and new_hash in line and os.path.abspath(folder) in line and "--model" in line
    assert not out.exists()
    # --model still draws it, saying that it is not the run's model
    res = invoke("animate", tmp_path / "run", *FAST, "--out", out, "--model", folder)
    assert res.exit_code == 0, res.output
    assert "warning:" in res.output and old_hash[:12] in res.output and out.is_file()


def test_animate_refuses_when_the_recorded_folder_is_gone(derived, tmp_path):
    import shutil

    root, _, _ = derived
    run = tmp_path / "run"
    shutil.copytree(root / "run", run)
    m = json.loads((run / "metrics.json").read_text())
    m["model"]["path"] = str(tmp_path / "moved" / "m1")
    (run / "metrics.json").write_text(json.dumps(m))
    line = _error_line(invoke("animate", run, *FAST, "--out", tmp_path / "a.gif"))
    assert str(tmp_path / "moved" / "m1") in line and "--model" in line


def test_a_result_without_a_recorded_folder_is_drawn_by_name_with_a_notice(derived, tmp_path, monkeypatch):
    """A metrics.json written before the model's folder was recorded: the name is looked up, and said so."""
    import shutil

    root, folder, _ = derived
    run = tmp_path / "run"
    shutil.copytree(root / "run", run)
    m = json.loads((run / "metrics.json").read_text())
    del m["model"]["path"], m["model"]["description_hash"]
    (run / "metrics.json").write_text(json.dumps(m))
    monkeypatch.setenv("FLMGEN_GENERATED", str(folder.parent))
    res = invoke("animate", run, *FAST, "--out", tmp_path / "a.gif")
    assert res.exit_code == 0, res.output
    assert "warning:" in res.output and "by name" in res.output and os.path.abspath(folder) in res.output
    # ... and a recorded source hash that the model found by name does not have is refused
    m["model"]["source_hash"] = "0" * 64
    (run / "metrics.json").write_text(json.dumps(m))
    line = _error_line(invoke("animate", run, *FAST, "--out", tmp_path / "b.gif"))
    assert "0" * 64 in line and "--model" in line


def test_model_override_must_fit_the_csv(derived, tmp_path):
    root, _, _ = derived
    line = _error_line(invoke("animate", root / "run", *FAST, "--model", "flm2", "--out", tmp_path / "a.gif"))
    assert "delta2" in line and "--model" in line and not (tmp_path / "a.gif").exists()


# --- --out: never overwrite a file flmgen did not write ------------------------------------------------

def _users_gif(path: Path) -> bytes:
    frames = [Image.fromarray(np.full((8, 8, 3), 60 * i, np.uint8)).quantize(colors=4) for i in range(2)]
    frames[0].save(path, format="GIF", save_all=True, append_images=frames[1:], duration=100,
                   comment=b"my holiday")
    return path.read_bytes()


def _users_png(path: Path) -> bytes:
    from matplotlib.figure import Figure

    Figure(figsize=(1, 1)).savefig(path, format="png")  # like a user's own matplotlib figure
    return path.read_bytes()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A made-up run of flm2."""
    folder = tmp_path_factory.mktemp("out") / "res"
    write_case(folder, "sdre", trajectory_rows())
    return folder


def test_animate_refuses_to_overwrite_a_users_file_and_force_overwrites(run_dir, tmp_path):
    from flmgen.plots.owned_files import is_flmgen_file

    for name, make in (("mine.gif", _users_gif), ("mine.png.gif", _users_png)):
        out = tmp_path / name
        before = make(out)
        line = _error_line(invoke("animate", run_dir, *FAST, "--out", out))
        assert str(out) in line and "not written by flmgen" in line and "--force" in line
        assert out.read_bytes() == before
    out = tmp_path / "notes.gif"  # not even an image
    out.write_text("my notes\n")
    _error_line(invoke("animate", run_dir, *FAST, "--out", out))
    assert out.read_text() == "my notes\n"
    res = invoke("animate", run_dir, *FAST, "--out", out, "--force")
    assert res.exit_code == 0, res.output
    assert is_flmgen_file(out) and Image.open(out).format == "GIF"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.gif", "mine.png.gif", "notes.gif"]


def test_animate_replaces_its_own_file_and_marks_it(run_dir, tmp_path):
    from flmgen.plots.owned_files import file_comment

    out = tmp_path / "arm.gif"
    assert invoke("animate", run_dir, *FAST, "--out", out).exit_code == 0
    assert file_comment(out).startswith("written by flmgen animate")
    assert Image.open(out).info["comment"].decode().startswith("written by flmgen animate")  # what viewers show
    res = invoke("animate", run_dir, "--fps", "10", "--duration", "0.2", "--dpi", "30", "--out", out)
    assert res.exit_code == 0, res.output
    assert Image.open(out).n_frames == 3


def test_modes_refuses_to_overwrite_a_users_png_and_force_overwrites(tmp_path):
    from flmgen.plots.owned_files import file_comment

    out = tmp_path / "modes.png"
    before = _users_png(out)
    line = _error_line(invoke("modes", "--model", "flm2", "--out", out))
    assert str(out) in line and "not written by flmgen" in line and "--force" in line
    assert out.read_bytes() == before
    res = invoke("modes", "--model", "flm2", "--out", out, "--force")
    assert res.exit_code == 0, res.output
    assert file_comment(out).startswith("written by flmgen modes")
    assert Image.open(out).text["Comment"].startswith("written by flmgen modes")
    res = invoke("modes", "--model", "flm2_hub", "--out", out)  # its own file: replaced without --force
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["modes.png"]


def test_out_that_is_not_a_regular_file_is_refused_even_with_force(run_dir, tmp_path):
    fifo = tmp_path / "pipe.gif"
    os.mkfifo(fifo)
    line = _error_line(invoke("animate", run_dir, *FAST, "--out", fifo, "--force"))
    assert "not a regular file" in line and stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_symlinked_out_replaces_the_file_it_points_to(run_dir, tmp_path):
    target = tmp_path / "real.gif"
    assert invoke("animate", run_dir, *FAST, "--out", target).exit_code == 0
    link = tmp_path / "link.gif"
    link.symlink_to(target)
    res = invoke("animate", run_dir, "--fps", "10", "--duration", "0.2", "--dpi", "30", "--out", link)
    assert res.exit_code == 0, res.output
    assert link.is_symlink() and Image.open(target).n_frames == 3
    users = tmp_path / "users.gif"
    before = _users_gif(users)
    link.unlink()
    link.symlink_to(users)
    _error_line(invoke("animate", run_dir, *FAST, "--out", link))
    assert users.read_bytes() == before


def _run_killed(args, cwd, fault=True):
    env = {k: v for k, v in os.environ.items() if k != "FLMGEN_FAULT_INJECT"}
    if fault:
        env["FLMGEN_FAULT_INJECT"] = "swap:file-written"
    env["OPENBLAS_NUM_THREADS"] = "1"
    return subprocess.run([*FLMGEN, *map(str, args)], env=env, cwd=cwd, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("command", ["animate", "modes"])
def test_a_killed_write_leaves_the_previous_file_and_the_next_run_cleans_up(run_dir, tmp_path, command):
    out = tmp_path / ("arm.gif" if command == "animate" else "modes.png")
    args = ["animate", run_dir, *FAST, "--out", out] if command == "animate" else ["modes", "--model", "flm2",
                                                                                   "--out", out]
    first = _run_killed(args, tmp_path, fault=False)
    assert first.returncode == 0, first.stderr
    before = out.read_bytes()
    other = ["animate", run_dir, "--fps", "10", "--duration", "0.2", "--dpi", "30", "--out", out] \
        if command == "animate" else ["modes", "--model", "flm2_hub", "--out", out]
    killed = _run_killed(other, tmp_path)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert out.read_bytes() == before  # the previous file, whole
    (left,) = [p for p in tmp_path.iterdir() if p != out]  # the killed run's complete temporary file
    assert left.name.startswith(f".{out.name}.flmgen-tmp-")
    again = _run_killed(other, tmp_path, fault=False)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name] and out.read_bytes() != before


def test_a_temporary_file_of_a_live_writer_is_not_removed(tmp_path):
    """Clean-up removes only leftovers no process holds (a writer keeps its temporary file locked)."""
    import fcntl

    from flmgen.plots.owned_files import atomic_file

    live = tmp_path / ".a.gif.flmgen-tmp-live0001"
    live.write_bytes(b"half")
    fd = os.open(live, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        with atomic_file(tmp_path / "b.gif", what="flmgen animate") as tmp:
            tmp.write_bytes(b"GIF89a")
        assert live.read_bytes() == b"half"
    finally:
        os.close(fd)
    with atomic_file(tmp_path / "b.gif", what="flmgen animate", force=True) as tmp:
        tmp.write_bytes(b"GIF89a")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.gif"]


def _box(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", 8 + len(payload)) + kind + payload


def _mp4(comment: str | None) -> bytes:
    """An ISO base-media file laid out as ffmpeg's mp4 muxer writes ``-metadata comment=...``:
    moov/udta/meta (full box, hdlr mdir)/ilst/(c)cmt/data (type 1 = UTF-8, locale 0)."""
    items = b"" if comment is None else _box(b"\xa9cmt", _box(b"data", struct.pack(">II", 1, 0) + comment.encode()))
    meta = _box(b"meta", b"\0\0\0\0" + _box(b"hdlr", b"\0" * 8 + b"mdirappl" + b"\0" * 9) + _box(b"ilst", items))
    moov = _box(b"moov", _box(b"mvhd", b"\0" * 100) + _box(b"udta", meta))
    return _box(b"ftyp", b"isom\0\0\x02\0isomiso2avc1mp41") + _box(b"mdat", b"\0" * 64) + moov


def test_mp4_ownership_is_read_from_its_comment(tmp_path):
    from flmgen.plots.owned_files import is_flmgen_file

    ours, theirs, bare = tmp_path / "a.mp4", tmp_path / "b.mp4", tmp_path / "c.mp4"
    ours.write_bytes(_mp4("written by flmgen animate (flmgen 0.1.0)"))
    theirs.write_bytes(_mp4("my holiday"))
    bare.write_bytes(_mp4(None))
    assert is_flmgen_file(ours) and not is_flmgen_file(theirs) and not is_flmgen_file(bare)
    cut = tmp_path / "d.mp4"
    cut.write_bytes(ours.read_bytes()[:-20])  # a truncated file is not recognised (and does not raise)
    assert not is_flmgen_file(cut)


FAKE_FFMPEG = """#!{python}
import struct, sys
args = sys.argv[1:]
comment = args[args.index("-metadata") + 1].split("=", 1)[1] if "-metadata" in args else None
sys.stdin.buffer.read()
def box(k, p):
    return struct.pack(">I", 8 + len(p)) + k + p
items = b"" if comment is None else box(b"\\xa9cmt", box(b"data", struct.pack(">II", 1, 0) + comment.encode()))
moov = box(b"moov", box(b"udta", box(b"meta", b"\\0\\0\\0\\0" + box(b"ilst", items))))
open(args[-1], "wb").write(box(b"ftyp", b"isom\\0\\0\\2\\0isom") + box(b"mdat", b"") + moov)
"""


def test_mp4_written_through_ffmpeg_carries_the_comment_and_is_replaced_next_time(run_dir, tmp_path, monkeypatch):
    """ffmpeg is asked for the comment (a stand-in ffmpeg writes it where ffmpeg's mp4 muxer does)."""
    from flmgen.plots.owned_files import file_comment

    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "ffmpeg").write_text(FAKE_FFMPEG.format(python=sys.executable))
    (bindir / "ffmpeg").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "arm.mp4"
    assert invoke("animate", run_dir, *FAST, "--out", out).exit_code == 0
    assert file_comment(out).startswith("written by flmgen animate")
    assert invoke("animate", run_dir, *FAST, "--out", out).exit_code == 0  # its own: replaced
    out.write_bytes(_mp4("my holiday"))
    _error_line(invoke("animate", run_dir, *FAST, "--out", out))
    assert file_comment(out) == "my holiday"


# --- damaged CSVs -------------------------------------------------------------------------------------

def trajectory_rows(t_end: float = 1.0, dt: float = 0.01) -> np.ndarray:
    t = np.arange(0.0, t_end + dt / 2, dt)
    theta = 1.57 * (1 - np.cos(np.pi * t)) / 2
    d1 = 0.004 * np.sin(2 * np.pi * 3 * t) * np.exp(-t)
    d2 = 2e-4 * np.cos(2 * np.pi * 11 * t)
    return np.column_stack([t, np.sin(5 * t), theta, np.gradient(theta, t), d1, np.gradient(d1, t), d2,
                            np.gradient(d2, t)])


def write_case(folder: Path, case: str, rows: np.ndarray, case_metrics: dict | None = None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    np.savetxt(folder / f"{case}.csv", rows, delimiter=",", header=",".join(["t", "u", *NAMES]), comments="",
               fmt="%.10g")
    model = load_model("flm2")
    metrics = {"model": {"name": "flm2", **recorded(model), "n_modes": 2, "source_hash": model.source_hash},
               "scenario": {"reference": 1.57, "duration": 1.0},
               "cases": {case: case_metrics or {}}}
    (folder / "metrics.json").write_text(json.dumps(metrics))
    return folder / f"{case}.csv"


def recorded(model) -> dict:
    """The folder and description hash flmgen simulate records for *model* (read here from model.json)."""
    folder = os.path.abspath(model.folder)
    return {"path": folder, "description_hash": json.loads(Path(folder, "model.json").read_text())["content_hash"]}


def _csv(tmp_path) -> tuple[Path, list[str]]:
    path = write_case(tmp_path / "res", "sdre", trajectory_rows())
    return path, path.read_text().splitlines(keepends=True)


def _animate_csv_error(tmp_path) -> str:
    return _error_line(invoke("animate", tmp_path / "res", *FAST, "--out", tmp_path / "a.gif"))


def test_a_csv_cut_off_mid_row_names_the_file_and_line(tmp_path):
    path, lines = _csv(tmp_path)
    text = "".join(lines)
    cut = len(text) - len(lines[-1]) - len(lines[-2]) // 2  # half of the second-to-last row, no newline
    path.write_text(text[:cut])
    line = _animate_csv_error(tmp_path)
    n = len(lines) - 1  # the cut row's line number
    assert str(path) in line and f"line {n}" in line and "truncated" in line
    assert "could not convert" not in line and "number of columns" not in line.lower()


def test_a_csv_cut_off_inside_its_last_number(tmp_path):
    path, lines = _csv(tmp_path)
    path.write_text("".join(lines)[:-4])  # "...,-0.7522817673\n" -> "...,-0.75228176": the column count is right
    line = _animate_csv_error(tmp_path)
    assert f"line {len(lines)}" in line and "truncated" in line


def test_a_csv_cut_off_at_a_row_end_is_drawn_with_a_notice(tmp_path):
    path, lines = _csv(tmp_path)
    m = json.loads((path.parent / "metrics.json").read_text())
    m["scenario"]["options"] = {"record_rate_hz": 100.0}
    (path.parent / "metrics.json").write_text(json.dumps(m))
    path.write_text("".join(lines[:52]))  # the header and 0..0.5 s of a 1 s run
    res = invoke("animate", path.parent, *FAST, "--out", tmp_path / "a.gif")
    assert res.exit_code == 0, res.output
    assert "warning: sdre.csv ends at t = 0.5 s but the run lasted 1 s" in res.output
    path.write_text("".join(lines))
    res = invoke("animate", path.parent, *FAST, "--out", tmp_path / "a.gif")
    assert res.exit_code == 0 and "warning:" not in res.output


def test_a_row_with_the_wrong_column_count(tmp_path):
    path, lines = _csv(tmp_path)
    lines[10] = ",".join(lines[10].split(",")[:-2]) + "\n"
    path.write_text("".join(lines))
    line = _animate_csv_error(tmp_path)
    assert str(path) in line and "line 11" in line and "6 columns" in line and "8" in line


def test_a_non_numeric_value_names_line_and_column(tmp_path):
    path, lines = _csv(tmp_path)
    fields = lines[5].split(",")
    fields[4] = "abc"
    lines[5] = ",".join(fields)
    path.write_text("".join(lines))
    line = _animate_csv_error(tmp_path)
    assert str(path) in line and "line 6" in line and "delta1" in line and "'abc'" in line


@pytest.mark.parametrize("text, words", [
    ("", "is empty"),
    ("\n\n", "is empty"),
    ("t,u,theta,theta_dot,delta1,delta1_dot,delta2,delta2_dot\n", "no data rows"),
    ("time,u,theta,theta_dot\n0,0,0,0\n0.1,0,0,0\n", "column 1 of the header"),
    ("t,theta,theta_dot\n0,0,0\n0.1,0,0\n", "input column"),
    ("t,u\n0,0\n0.1,0\n", "no state columns"),
    ("t,u,theta,theta\n0,0,0,0\n0.1,0,0,0\n", "twice"),
    ("t,u,theta,\n0,0,0,0\n0.1,0,0,0\n", "empty column name"),
    ("t,u,theta,theta_dot\n0,0,0,0\n", "at least 2"),
    ("t,u,theta,theta_dot\n0,0,0,0\n0,0,0,0\n", "line 3"),
    ("t,u,theta,theta_dot\n0,0,0,0\n0.1,0,nan,0\n", "line 3"),
    ("\x89PNG\r\n\x1a\n\x00\x00", "not a text CSV"),
])
def test_malformed_csvs_are_one_clear_error(tmp_path, text, words):
    path = write_case(tmp_path / "res", "sdre", trajectory_rows())
    path.write_bytes(text.encode("latin-1"))
    line = _animate_csv_error(tmp_path)
    assert str(path) in line and words in line


def test_missing_state_columns_are_named(tmp_path):
    path, lines = _csv(tmp_path)
    path.write_text("".join(",".join(ln.rstrip("\n").split(",")[:6]) + "\n" for ln in lines))
    line = _animate_csv_error(tmp_path)
    assert "lacks" in line and "delta2, delta2_dot" in line and "sdre.csv" in line


def test_a_long_csv_is_read_whole(tmp_path):
    from flmgen.plots.results import load_results

    rows = trajectory_rows(8.0, 1e-4)  # a full paper run at 10 kHz
    path = write_case(tmp_path / "res", "sdre", rows)
    res = load_results(tmp_path / "res", "sdre")
    np.testing.assert_array_equal(res.t, np.loadtxt(path, delimiter=",", skiprows=1)[:, 0])
    assert res.x.shape == (len(rows), 6)


# --- incomplete runs ----------------------------------------------------------------------------------

def test_an_incomplete_run_is_drawn_up_to_its_stop_with_a_notice(tmp_path):
    rows = trajectory_rows()
    stop = 0.42
    write_case(tmp_path / "res", "sdre", rows[rows[:, 0] <= stop + 1e-9],
               {"incomplete": True, "stopped": {"t": stop, "reason": "the state left the model's validity region"}})
    out = tmp_path / "a.gif"
    res = invoke("animate", tmp_path / "res", "--fps", "10", "--dpi", "30", "--out", out)
    assert res.exit_code == 0, res.output
    assert "warning: the run is incomplete" in res.output and "0.42" in res.output and "validity region" in res.output
    assert Image.open(out).n_frames == 5  # t = 0, 0.1, .., 0.4 s: up to the last row written
    # a complete run says nothing of the kind
    write_case(tmp_path / "full", "sdre", rows)
    res = invoke("animate", tmp_path / "full", *FAST, "--out", tmp_path / "b.gif")
    assert res.exit_code == 0 and "is incomplete" not in res.output and "warning:" not in res.output


def test_an_incomplete_run_with_a_single_row_is_exit_2_saying_when_it_stopped(tmp_path):
    rows = trajectory_rows()[:1]
    write_case(tmp_path / "res", "sdre", rows, {"incomplete": True, "stopped": {"t": 0.0, "reason": "diverged"}})
    line = _animate_csv_error(tmp_path)
    assert "stopped at t = 0 s" in line and "diverged" in line
