"""flmgen.model.cbuild: compiler discovery, cached atomic builds, clear errors; strict C of the solver."""

from __future__ import annotations

import ctypes
import subprocess

import pytest

from flmgen.errors import CompilerError
from flmgen.model import cbuild

CSRC = cbuild.Path(cbuild.__file__).resolve().parents[1] / "csrc"

ADD_C = "double add(double a, double b) { return a + b; }\n"


def _count_compiles(monkeypatch):
    calls = []
    real = subprocess.run

    def run(argv, *args, **kwargs):
        if "--version" not in argv:
            calls.append(argv)
        return real(argv, *args, **kwargs)

    monkeypatch.setattr(cbuild.subprocess, "run", run)
    return calls


def test_build_is_cached_and_keyed_by_source_and_flags(tmp_path, monkeypatch):
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    cache = tmp_path / "cache"
    calls = _count_compiles(monkeypatch)
    first = cbuild.build_shared([src], "add", directory=cache)
    lib = ctypes.CDLL(str(first))
    lib.add.restype = ctypes.c_double
    lib.add.argtypes = [ctypes.c_double, ctypes.c_double]
    assert lib.add(1.5, 2.25) == 3.75
    mtime = first.stat().st_mtime_ns
    second = cbuild.build_shared([src], "add", directory=cache)
    assert second == first and second.stat().st_mtime_ns == mtime
    assert len(calls) == 1  # the second build reused the cache
    other_flags = cbuild.build_shared([src], "add", flags=("-std=c99", "-O0"), directory=cache)
    src.write_text(ADD_C + "double sub(double a, double b) { return a - b; }\n")
    other_src = cbuild.build_shared([src], "add", directory=cache)
    assert len({first, other_flags, other_src}) == 3 and len(calls) == 3
    # atomic placement leaves no temporary files behind
    assert sorted(p.name for p in cache.iterdir() if p.name.startswith(".")) == []


def test_default_cache_dir_from_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("FLMGEN_CACHE", str(tmp_path / "c"))
    assert cbuild.cache_dir() == tmp_path / "c"
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    assert cbuild.build_shared([src], "add").parent == tmp_path / "c"
    monkeypatch.delenv("FLMGEN_CACHE")
    assert cbuild.cache_dir().parts[-2:] == (".cache", "flmgen")


def test_header_change_invalidates_cache(tmp_path):
    (tmp_path / "k.h").write_text("#define K 2.0\n")
    src = tmp_path / "k.c"
    src.write_text('#include "k.h"\ndouble k(void) { return K; }\n')
    a = cbuild.build_shared([src], "k", directory=tmp_path / "cache")
    (tmp_path / "k.h").write_text("#define K 3.0\n")
    b = cbuild.build_shared([src], "k", directory=tmp_path / "cache")
    assert a != b


def test_missing_compiler_named_by_cc(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    with pytest.raises(CompilerError, match="no C compiler found.*no-such-compiler-xyz"):
        cbuild.build_shared([src], "add", directory=tmp_path)


def test_no_compiler_on_path(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(CompilerError, match="no C compiler found.*cc, gcc, clang") as exc:
        cbuild.find_compiler()
    assert isinstance(exc.value, OSError)


def test_broken_source_reports_compiler_message(tmp_path):
    src = tmp_path / "broken.c"
    src.write_text("double f(void) { return undeclared_identifier_q7; }\n")
    with pytest.raises(CompilerError, match="C compilation failed") as exc:
        cbuild.build_shared([src], "broken", directory=tmp_path / "cache")
    assert "undeclared_identifier_q7" in str(exc.value)
    assert not any((tmp_path / "cache").iterdir())  # nothing half-built left


def test_missing_source(tmp_path):
    with pytest.raises(CompilerError, match="not found"):
        cbuild.build_shared([tmp_path / "nope.c"], "nope", directory=tmp_path)


def test_executable(tmp_path):
    src = tmp_path / "main.c"
    src.write_text('#include <stdio.h>\n#include <math.h>\n'
                   'int main(void) { printf("%.3f\\n", sqrt(2.0)); return 0; }\n')
    exe = cbuild.build_executable([src], "main", directory=tmp_path / "cache")
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "1.414"


@pytest.mark.parametrize("nmax", [None, 6, 1])
def test_care_compiles_strictly(tmp_path, nmax):
    flags = list(cbuild.STRICT_FLAGS) + ([f"-DCARE_NMAX={nmax}"] if nmax else [])
    cbuild.build_shared([CSRC / "care.c"], "care_strict", flags=flags, directory=tmp_path)


def test_care_embeds_as_private_copy(tmp_path):
    # how generated NAME_sdre.c includes the solver with fixed sizes
    src = tmp_path / "embed.c"
    src.write_text(
        "#define CARE_NMAX 2\n#define CARE_API static\n#define CARE_MINIMAL\n"
        '#include "care.c"\n#include <stdio.h>\n'
        "int main(void) {\n"
        "    static care_workspace ws; care_info info;\n"
        "    memset(&ws, 0x5a, sizeof ws); /* garbage: initialised on first use */\n"
        "    if (care_solve(2, 1, (const double[4]){0, 1, 0, 0}, (const double[2]){0, 1},\n"
        "                   (const double[4]){1, 0, 0, 1}, (const double[1]){1}, NULL,\n"
        "                   (double[4]){0}, &ws, &info) != CARE_OK) return 3;\n"
        "    const double A[4] = {0, 1, 0, 0}, B[2] = {0, 1}, H[2] = {1, 0};\n"
        "    const double Q[4] = {1, 0, 0, 1}, R[1] = {1};\n"
        "    double P[4];\n"
        "    care_workspace_init(&ws);\n"
        "    if (care_solve(2, 1, A, B, Q, R, NULL, P, &ws, &info) != CARE_OK) return 1;\n"
        "    if (care_solve_filter(2, 1, A, H, Q, R, P, P, &ws, &info) != CARE_OK) return 2;\n"
        '    printf("%.12f %.12f %.12f %d\\n", P[0], P[1], P[3], info.method);\n'
        "    return 0;\n}\n")
    exe = cbuild.build_executable([src], "embed", flags=cbuild.STRICT_FLAGS,
                                  include_dirs=[CSRC], directory=tmp_path / "cache")
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    # double integrator, Q = I, R = 1: P = [[s3, 1], [1, s3]]; the filter dual with
    # H = [1 0] is the same problem with the states swapped, so the same P
    s3 = 3**0.5
    assert [float(v) for v in out[:3]] == pytest.approx([s3, 1.0, s3], rel=1e-10)
    assert out[3] == "0"  # the control solution was a good warm start for the dual


# --- nothing in the cache is trusted blindly ----------------------------------
def _fake_cc(tmp_path, monkeypatch, body: str):
    """Point $CC at a shell script; *body* runs with $out set to the -o argument."""
    script = tmp_path / "fakecc"
    script.write_text('#!/bin/sh\nif [ "$1" = "--version" ]; then echo "fakecc 1.0"; exit 0; fi\n'
                      'out=""; prev=""\nfor a in "$@"; do [ "$prev" = "-o" ] && out="$a"; prev="$a"; done\n'
                      + body + "\n")
    script.chmod(0o755)
    monkeypatch.setenv("CC", str(script))
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    return src


@pytest.mark.parametrize("body,words", [
    ('echo "fakecc: pretended to compile" >&2; exit 0', "is empty"),
    ('echo "fakecc: wrote rubbish"; printf "garbage" > "$out"; exit 0', "not an executable or library"),
])
def test_a_compiler_that_lies_is_a_compiler_error_with_its_output(tmp_path, monkeypatch, body, words):
    src = _fake_cc(tmp_path, monkeypatch, body)
    cache = tmp_path / "cache"
    with pytest.raises(CompilerError, match="exited 0 but its output is unusable") as exc:
        cbuild.build_shared([src], "add", directory=cache)
    assert words in str(exc.value) and "fakecc: " in str(exc.value)
    assert list(cache.iterdir()) == []  # nothing cached
    with pytest.raises(CompilerError, match="exited 0 but its output is unusable"):
        cbuild.build_executable([src], "add", directory=cache)


def test_a_library_without_the_named_symbols_is_rejected(tmp_path, monkeypatch):
    real = cbuild.find_compiler()[0]
    src = _fake_cc(tmp_path, monkeypatch, f'exec {real} -shared -fPIC -o "$out" -x c /dev/null')
    with pytest.raises(CompilerError, match="lacks the symbol"):
        cbuild.build_shared([src], "add", directory=tmp_path / "cache", symbols=("add",))


def _add(path):
    lib = ctypes.CDLL(str(path))
    lib.add.restype = ctypes.c_double
    lib.add.argtypes = [ctypes.c_double, ctypes.c_double]
    return lib.add(1.5, 2.25)


@pytest.mark.parametrize("damage", ["truncate", "empty", "other library"])
def test_a_damaged_cached_library_is_rebuilt_once(tmp_path, monkeypatch, damage):
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    cache = tmp_path / "cache"
    first = cbuild.build_shared([src], "add", directory=cache, symbols=("add",))
    good = first.read_bytes()
    if damage == "truncate":
        first.write_bytes(good[:200])
    elif damage == "empty":
        first.write_bytes(b"")
    else:
        other = tmp_path / "other.c"
        other.write_text("double other(void) { return 1.0; }\n")
        first.write_bytes(cbuild.build_shared([other], "other", directory=tmp_path / "c2").read_bytes())
    calls = _count_compiles(monkeypatch)
    again = cbuild.build_shared([src], "add", directory=cache, symbols=("add",))
    assert again == first and len(calls) == 1
    assert _add(again) == 3.75
    cbuild.build_shared([src], "add", directory=cache, symbols=("add",))
    assert len(calls) == 1  # the repaired entry is reused


def test_read_only_cache_falls_back_to_a_private_cache_with_a_notice(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    monkeypatch.setenv("FLMGEN_CACHE", str(blocker / "cache"))  # cannot be created, even as root
    monkeypatch.setattr(cbuild, "_private_cache", None)
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    lib = cbuild.build_shared([src], "add", symbols=("add",))
    assert _add(lib) == 3.75
    assert not str(lib).startswith(str(blocker))
    err = capsys.readouterr().err
    assert err.count("notice: build cache") == 1 and "private temporary cache" in err
    assert cbuild.build_shared([src], "add") == lib  # reused, no second notice
    assert capsys.readouterr().err == ""
    assert blocker.read_text() == "not a folder\n"


def test_an_unwritable_explicit_folder_is_a_compiler_error(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    src = tmp_path / "add.c"
    src.write_text(ADD_C)
    with pytest.raises(CompilerError, match="cannot write to the build folder"):
        cbuild.build_shared([src], "add", directory=blocker / "cache")


def test_a_truncated_cached_solver_does_not_break_later_runs(tmp_path):
    """End to end, in fresh processes: the CARE solver's cached library truncated between runs
    (today: ``OSError: file too short`` on every later run) is rebuilt and solves."""
    import os
    import sys

    env = {**os.environ, "FLMGEN_CACHE": str(tmp_path / "cache")}
    code = ("import numpy as np; from flmgen.control.riccati import solve_care, library_path; "
            "P, s = solve_care(-np.eye(2), np.ones((2, 1)), np.eye(2), np.eye(1)); "
            "print(library_path(), int(s), float(P[0, 0]))")
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    path, status, p00 = first.stdout.split()
    lib = cbuild.Path(path)
    lib.write_bytes(lib.read_bytes()[:300])
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert second.returncode == 0, second.stderr
    assert second.stdout.split() == [path, status, p00] and status == "0"
