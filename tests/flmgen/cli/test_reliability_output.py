"""Output folders: never delete user data, refuse bad --out early, survive SIGKILL, serialise writers.

Crash safety is tested with real processes (tests/atomic_writer.py and the real
CLI) that SIGKILL themselves at the named points of flmgen.atomic.FAULT_POINTS
(``FLMGEN_FAULT_INJECT``); no mocks of the file system.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from flmgen.cli.main import main

HERE = Path(__file__).resolve().parents[2]  # tests/
WRITER = HERE / "atomic_writer.py"
FLMGEN = [sys.executable, "-c", "import sys; from flmgen.cli.main import main; sys.exit(main())"]
SIM = ["simulate", "--case", "sdre", "--no-figures", "-q"]


def _no_run(*args, **kwargs):
    raise AssertionError("the simulation ran although --out should have been refused first")


@pytest.fixture
def no_simulation(monkeypatch):
    """Make any simulation an internal error (exit 1): a refusal must come first (exit 2)."""
    import flmgen.paper.compare
    import flmgen.sim.scenario

    monkeypatch.setattr(flmgen.sim.scenario, "run_scenario", _no_run)
    monkeypatch.setattr(flmgen.paper.compare, "run_comparison", _no_run)


def _refused(res, folder_words):
    assert res.exit_code == 2, res.output
    assert res.output.startswith("error:") and folder_words in res.output, res.output
    assert "internal error" not in res.output and "Traceback" not in res.output


def _user_folder(root: Path) -> Path:
    """The issue's reproduction: V/src/ and V/precious.txt belong to the user."""
    (root / "V" / "src").mkdir(parents=True)
    (root / "V" / "src" / "code.c").write_text("int main(void) { return 0; }\n")
    (root / "V" / "precious.txt").write_text("x\n")
    return root / "V"


def _user_files_intact(v: Path) -> None:
    assert (v / "precious.txt").read_text() == "x\n"
    assert (v / "src" / "code.c").is_file()
    assert sorted(p.name for p in v.iterdir()) == ["precious.txt", "src"]


# --------------------------------------------------------------------------- user data

def test_simulate_refuses_a_users_folder_before_running(tmp_path, monkeypatch, no_simulation):
    monkeypatch.chdir(tmp_path)
    v = _user_folder(tmp_path)
    res = CliRunner().invoke(main, [*SIM, "--duration", "0.01", "--out", "V"])
    _refused(res, "output folder V exists, is not empty and was not written by flmgen")
    assert ".flmgen-output" in res.output and "move your files" in res.output
    _user_files_intact(v)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["V"]


def test_compare_paper_refuses_a_users_folder_before_running(tmp_path, no_simulation):
    v = _user_folder(tmp_path)
    res = CliRunner().invoke(main, ["compare-paper", "--case", "sdre", "--duration", "0.01", "--no-figures",
                                    "-q", "--out", str(v)])
    _refused(res, f"output folder {v} exists, is not empty")
    _user_files_intact(v)


def test_derive_refuses_a_model_folder_holding_user_files(tmp_path, monkeypatch):
    import flmgen.derive.api

    monkeypatch.setattr(flmgen.derive.api, "build_description", _no_run)  # refused before deriving
    d = tmp_path / "DIR"
    _user_folder(d)
    src = d / "V" / "src"
    res = CliRunner().invoke(main, ["derive", "--modes", "1", "--name", "src", "--out", str(d / "V"), "-q"])
    _refused(res, f"output folder {src} exists, is not empty")
    assert (src / "code.c").is_file() and sorted(p.name for p in src.iterdir()) == ["code.c"]
    assert sorted(p.name for p in (d / "V").iterdir()) == ["precious.txt", "src"]


def test_a_user_file_added_to_a_marked_folder_does_not_protect_it_but_foreign_leftovers_stay(tmp_path):
    """The marker means 'flmgen's whole folder' (as the marker text says); recovery never deletes a
    leftover-looking folder that is not flmgen's."""
    from flmgen.atomic import MARKER, atomic_folder, marker_text

    out = tmp_path / "res"
    with atomic_folder(out, "flmgen simulate") as tmp:
        (tmp / "m.txt").write_text("1")
    assert (out / MARKER).read_text() == marker_text("flmgen simulate")
    foreign = tmp_path / ".res.tmp-mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with atomic_folder(out, "flmgen simulate") as tmp:
        (tmp / "m.txt").write_text("2")
    assert (out / "m.txt").read_text() == "2"
    assert (foreign / "notes.txt").read_text() == "mine"


def test_flmgen_folders_are_replaced_and_marked(tmp_path):
    out = tmp_path / "res"
    for duration in ("0.01", "0.02"):
        res = CliRunner().invoke(main, [*SIM, "--duration", duration, "--out", str(out)])
        assert res.exit_code == 0, res.output
    assert json.loads((out / "metrics.json").read_text())["scenario"]["duration"] == 0.02
    assert (out / ".flmgen-output").read_text().startswith("written by flmgen simulate;")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_derive_marks_its_model_folder_deterministically(tmp_path):
    from flmgen.atomic import MARKER, marker_text
    from flmgen.derive.api import derive_model

    a = derive_model(1, out_dir=tmp_path / "a")
    assert (a.folder / MARKER).read_text() == marker_text("flmgen derive")
    assert "\n" not in marker_text("flmgen derive")[:-1] and str(os.getpid()) not in marker_text("x")
    # a model folder of an older flmgen (no marker, __pycache__ from importing it) is migrated
    (a.folder / MARKER).unlink()
    (a.folder / "__pycache__").mkdir()
    (a.folder / "__pycache__" / "flm1.cpython-311.pyc").write_bytes(b"\0")
    b = derive_model(1, out_dir=tmp_path / "a")
    assert b.changed and (b.folder / MARKER).is_file() and not (b.folder / "__pycache__").exists()
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["flm1"]


def test_legacy_recognition_is_strict(tmp_path):
    from flmgen.atomic import is_flmgen_folder

    old = tmp_path / "res"
    old.mkdir()
    (old / "metrics.json").write_text(json.dumps({"model": {}, "scenario": {}, "cases": {}}))
    (old / "sdre.csv").write_text("t,u\n")
    (old / "fig3_hub_angle.png").write_bytes(b"png")
    assert is_flmgen_folder(old)  # what an older flmgen simulate wrote
    (old / "precious.txt").write_text("x")
    assert not is_flmgen_folder(old)  # one user file: no longer flmgen's
    model = tmp_path / "flm9"
    model.mkdir()
    (model / "model.json").write_text(json.dumps({"name": "flm9", "generator": {"name": "flmgen"}}))
    (model / "flm9.py").write_text("")
    assert is_flmgen_folder(model)
    (model / "model.json").write_text(json.dumps({"name": "flm9", "generator": {"name": "other"}}))
    assert not is_flmgen_folder(model)


# --------------------------------------------------------------------------- refused locations

@pytest.mark.parametrize("which", [".", "..", "/", "home", "cwd", "ancestor"])
def test_protected_out_is_refused_before_running(tmp_path, monkeypatch, no_simulation, which):
    work = tmp_path / "a" / "b" / "work"
    work.mkdir(parents=True)
    home = tmp_path / "home"
    home.mkdir()
    (home / ".bashrc").write_text("# mine\n")
    monkeypatch.setenv("HOME", str(home))
    os.symlink(tmp_path / "a", tmp_path / "link")
    monkeypatch.chdir(tmp_path / "link" / "b" / "work")  # resolved through a symlink
    out = {".": ".", "..": "..", "/": "/", "home": str(home), "cwd": str(work),
           "ancestor": str(tmp_path / "link")}[which]
    res = CliRunner().invoke(main, [*SIM, "--duration", "0.01", "--out", out])
    _refused(res, f"refusing to use {out} ")
    assert "give a new or dedicated folder" in res.output
    assert (home / ".bashrc").is_file() and work.is_dir() and (tmp_path / "a" / "b").is_dir()


def test_compare_paper_refuses_dot(tmp_path, monkeypatch, no_simulation):
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, ["compare-paper", "--case", "sdre", "-q", "--out", "."])
    _refused(res, "it is the working directory")


def _unwritable_locations(tmp_path: Path) -> list[Path]:
    """Places where nothing can be created, even by root: below a file, below /proc; below a
    chmod 0500 folder only when not running as root (root ignores the mode bits)."""
    f = tmp_path / "file.txt"
    f.write_text("")
    places = [f / "out", Path("/proc/flmgen-no-such/out")]
    if os.geteuid() != 0:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        places.append(ro / "out")
    return places


def test_unwritable_out_is_detected_before_simulating(tmp_path, no_simulation):
    places = _unwritable_locations(tmp_path)
    for out in places:
        res = CliRunner().invoke(main, [*SIM, "--duration", "0.01", "--out", str(out)])
        _refused(res, f"cannot create output folder {out}")
        res = CliRunner().invoke(main, ["compare-paper", "--case", "sdre", "-q", "--out", str(out)])
        _refused(res, f"cannot create output folder {out}")


def test_existing_file_as_out_is_refused(tmp_path, no_simulation):
    f = tmp_path / "res"
    f.write_text("mine")
    res = CliRunner().invoke(main, [*SIM, "--out", str(f)])
    _refused(res, f"output folder {f} exists and is not a folder")
    assert f.read_text() == "mine"


# --------------------------------------------------------------------------- SIGKILL at every point

def _write(dest: Path, version: str, *flags: str, fault: str | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop("FLMGEN_FAULT_INJECT", None)
    if fault:
        env["FLMGEN_FAULT_INJECT"] = f"swap:{fault}"
    return subprocess.run([sys.executable, str(WRITER), str(dest), version, *flags], env=env,
                          capture_output=True, text=True, timeout=60)


def _version(dest: Path) -> str:
    """The one version *dest* completely holds (fails on a missing, partial or mixed folder)."""
    from flmgen.atomic import MARKER, marker_text

    files = sorted(str(p.relative_to(dest)) for p in dest.rglob("*") if p.is_file())
    assert files == sorted([MARKER, "a.txt", "b.txt", "sub/c.txt"]), files
    assert (dest / MARKER).read_text() == marker_text("test writer")
    versions = {(dest / f).read_text() for f in ("a.txt", "b.txt", "sub/c.txt")}
    assert len(versions) == 1, versions
    return versions.pop()


# (mode flags, fault point, version under the name right after the kill)
KILLS = [((), "tmp-created", "old"), ((), "filled", "old"), ((), "locked", "old"),
         ((), "exchanged", "new"), ((), "removing-old", "new"),
         (("--no-exchange",), "tmp-created", "old"), (("--no-exchange",), "locked", "old"),
         (("--no-exchange",), "renamed-old", None), (("--no-exchange",), "renamed-new", "new"),
         (("--no-exchange",), "removing-old", "new")]


@pytest.mark.parametrize("flags,point,after_kill", KILLS, ids=[f"{'fallback' if f else 'exchange'}-{p}"
                                                                for f, p, _ in KILLS])
def test_sigkill_leaves_old_or_new_and_next_run_cleans_up(tmp_path, flags, point, after_kill):
    from flmgen.atomic import PARENT_LOCKS, recover

    dest = tmp_path / "out"
    assert _write(dest, "old", *flags).returncode == 0
    killed = _write(dest, "new", *flags, fault=point)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    litter = sorted(p.name for p in tmp_path.iterdir() if p.name != "out")
    if after_kill is None:
        # fallback only, killed between its two renames: the name is empty for a moment, the
        # complete old folder waits under .out.old-*; the next write into the parent restores it
        assert not dest.exists() and any(n.startswith(".out.old-") for n in litter)
        with PARENT_LOCKS.hold(tmp_path):
            assert "restored out" in recover(tmp_path)
        assert _version(dest) == "old"
    else:
        assert _version(dest) == after_kill
        assert litter, "the kill should have left a leftover for the next run to clean"
    # a write of another folder in the same parent cleans the leftovers of 'out' too
    assert _write(tmp_path / "other", "x").returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "out"]
    assert _version(dest) in {"old", "new"}
    assert _write(dest, "third", *flags).returncode == 0
    assert _version(dest) == "third"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "out"]


def test_killed_while_removing_an_unmarked_legacy_folder_is_still_cleaned(tmp_path):
    """An older flmgen's result folder (no marker) is replaced; a kill half-way through removing it
    leaves a leftover that the next run still recognises as flmgen's and removes."""
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "metrics.json").write_text(json.dumps({"model": {}, "scenario": {}, "cases": {}}))
    for name in ("sdre.csv", "sdre_extra.csv"):  # sort after metrics.json, which goes first
        (dest / name).write_text("old")
    killed = _write(dest, "new", fault="removing-old")
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert _version(dest) == "new"
    (left,) = [p for p in tmp_path.iterdir() if p.name != "out"]
    assert "metrics.json" not in {p.name for p in left.iterdir()}  # half removed
    assert _write(dest, "third").returncode == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"] and _version(dest) == "third"


def test_fault_points_cover_the_swap():
    from flmgen.atomic import FAULT_POINTS

    assert {p for _, p, _ in KILLS} == set(FAULT_POINTS)


def test_killed_cli_run_keeps_the_old_results_and_the_next_run_cleans_up(tmp_path):
    """A real ``flmgen simulate`` SIGKILLed right before its swap, then run again."""
    env = {k: v for k, v in os.environ.items() if k != "FLMGEN_FAULT_INJECT"}
    out = tmp_path / "res"

    def run(duration, fault=None):
        e = dict(env, FLMGEN_FAULT_INJECT=f"swap:{fault}") if fault else env
        return subprocess.run([*FLMGEN, *SIM, "--duration", duration, "--out", str(out)], env=e,
                              capture_output=True, text=True, timeout=120, cwd=tmp_path)

    assert run("0.01").returncode == 0
    killed = run("0.02", fault="locked")
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert json.loads((out / "metrics.json").read_text())["scenario"]["duration"] == 0.01
    assert sorted(p.name for p in out.iterdir()) == [".flmgen-output", "metrics.json", "sdre.csv"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".res.tmp-")]  # the killed run's
    killed = run("0.03", fault="exchanged")
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert json.loads((out / "metrics.json").read_text())["scenario"]["duration"] == 0.03
    again = run("0.02")
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "metrics.json").read_text())["scenario"]["duration"] == 0.02
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


# --------------------------------------------------------------------------- concurrency

@pytest.mark.parametrize("flags", [(), ("--no-exchange",)], ids=["exchange", "fallback"])
def test_concurrent_writers_all_succeed_and_leave_one_version(tmp_path, flags):
    """Twelve writers fill their folders, meet at a barrier, then all swap into one destination at once."""
    import time

    dest = tmp_path / "p" / "out"
    barrier = tmp_path / "barrier"
    barrier.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "FLMGEN_FAULT_INJECT"}
    n = 12
    procs = [subprocess.Popen([sys.executable, str(WRITER), str(dest), f"v{i}", "--barrier", str(barrier), *flags],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for i in range(n)]
    try:
        while len(list(barrier.glob("ready-*"))) < n and all(p.poll() is None for p in procs):
            time.sleep(0.01)
        (barrier / "go").touch()
        results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()
            p.stderr.close()
    assert [rc for rc, _ in results] == [0] * n, results
    assert _version(dest) in {f"v{i}" for i in range(n)}
    assert sorted(p.name for p in dest.parent.iterdir()) == ["out"]


def test_threads_and_nested_writes_in_one_process(tmp_path):
    """Threads writing one destination are serialised too; a write nested inside another's temporary
    folder (as compare-paper does) reuses the lock instead of deadlocking."""
    import threading

    from flmgen.atomic import MARKER, atomic_folder

    dest = tmp_path / "out"
    errors = []

    def write(i):
        try:
            with atomic_folder(dest, "test writer") as tmp:
                with atomic_folder(tmp / "sub", "test writer") as inner:
                    (inner / "c.txt").write_text(f"t{i}")
                for name in ("a.txt", "b.txt"):
                    (tmp / name).write_text(f"t{i}")
        except Exception as exc:  # noqa: BLE001 - collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not errors and not any(t.is_alive() for t in threads)
    assert (dest / "sub" / MARKER).is_file()
    (dest / "sub" / MARKER).unlink()  # the nested folder is marked as well; _version expects one marker
    assert _version(dest) in {f"t{i}" for i in range(6)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_closed_stdout_pipe_ends_quietly(tmp_path):
    """``flmgen derive ... | head -1``: the reader closes the pipe after one line; flmgen stops with the shell's
    SIGPIPE status and no error line, and the model folder is complete or absent (atomic writes)."""
    flmgen = Path(sys.executable).with_name("flmgen")
    proc = subprocess.Popen([str(flmgen), "derive", "--modes", "1", "--out", str(tmp_path / "gen")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=tmp_path)
    proc.stdout.readline()
    proc.stdout.close()  # as head does after its line
    _, err = proc.communicate(timeout=300)
    assert proc.returncode in (0, 141), err.decode()
    assert b"internal error" not in err and b"Traceback" not in err, err.decode()
    folder = tmp_path / "gen" / "flm1"
    assert not folder.exists() or (folder / "model.json").is_file()
