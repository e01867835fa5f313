"""The embedded-step harness (tests/csrc/step_harness.c) under AddressSanitizer and UndefinedBehaviorSanitizer,
shared by the tests of the one-input and the several-input steps: build it for a model folder, feed it
records, check that neither sanitizer reported anything."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from conftest import C_WARNINGS, TESTS

from flmgen.errors import CompilerError
from flmgen.model.cbuild import build_executable

SAN = ("-std=c99", "-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
       "-fno-sanitize-recover=all")


def fmt(v) -> str:
    """A record field: the double *v* as text that reads back exactly."""
    return repr(float(v))


def build(folder: Path, name: str, tmp: Path) -> Path:
    """The harness for the model *name* in *folder*, built in *tmp* with the sanitizers and the warnings
    the generated C must compile without (the test is skipped where the compiler cannot sanitize)."""
    probe = tmp / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    try:
        exe = build_executable([probe], "san_probe", flags=SAN, directory=tmp)
        subprocess.run([str(exe)], check=True, capture_output=True, timeout=60)
    except (CompilerError, subprocess.CalledProcessError, OSError) as exc:
        pytest.skip(f"the C compiler cannot build/run with -fsanitize=address,undefined: {exc}")
    flags = (*SAN, *C_WARNINGS, f"-DH_PREFIX={name}", f"-DH_UPREFIX={name.upper()}", f'-DH_SDRE_H="{name}_sdre.h"',
             f'-DH_MODEL_H="{name}.h"')
    return build_executable([TESTS / "csrc" / "step_harness.c", folder / f"{name}.c", folder / f"{name}_sdre.c"],
                            f"{name}_step_harness", flags=flags, include_dirs=[folder], directory=tmp)


def run(exe: Path, records: list[str]) -> str:
    """The harness's stdout for *records*; fails the test on a non-zero exit or any sanitizer report."""
    env = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0",
               UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1")
    proc = subprocess.run([str(exe)], input="\n".join(records) + "\n", capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode == 0, f"harness failed (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr[-4000:]}"
    assert "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, proc.stderr[-4000:]
    return proc.stdout
