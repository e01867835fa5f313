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


#: one call of NAME_sdre_control with the paper's config from rest towards theta_1 = 0.5 rad; prints NU and u[0]
_FIRST_STEP = r"""
#include <math.h>
#include <stdio.h>
#include H_MODEL_H
#include H_SDRE_H
#define H_CAT_(a, b) a##b
#define H_CAT(a, b) H_CAT_(a, b)
#define P(x) H_CAT(H_PREFIX, x)
#define U(x) H_CAT(H_UPREFIX, x)
int main(void)
{
    P(_sdre_workspace) ws;
    P(_sdre_config) c = P(_sdre_config_paper)();
    double x[P(_SDRE_NS)] = {0.0}, x_ref[P(_SDRE_NS)] = {0.0}, u[P(_SDRE_NU)];
    int s;
    x_ref[0] = 0.5;
    P(_sdre_init)(&ws);
    s = P(_sdre_control)(&c, x, x_ref, &ws, u);
    if (s != U(_STEP_OK) || !isfinite(u[0])) return 10 + s;
    printf("%d %.17g\n", (int)P(_SDRE_NU), u[0]);
    return 0;
}
"""


def first_step(folder: Path, name: str, tmp: Path) -> tuple[int, float]:
    """(NU, u[0]) of the embedded step of the model *name* in *folder* at its first call from rest towards
    theta_1 = 0.5 rad (the paper's config), built with the warnings the generated C must compile without;
    fails the test on a build error or a status other than STEP_OK."""
    src = tmp / "first_step.c"
    src.write_text(_FIRST_STEP)
    flags = ("-std=c99", "-O2", *C_WARNINGS, f"-DH_PREFIX={name}", f"-DH_UPREFIX={name.upper()}",
             f'-DH_SDRE_H="{name}_sdre.h"', f'-DH_MODEL_H="{name}.h"')
    exe = build_executable([src, folder / f"{name}.c", folder / f"{name}_sdre.c"], f"{name}_first_step",
                           flags=flags, include_dirs=[folder], directory=tmp)
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f"the step failed (exit {proc.returncode}): {proc.stderr}"
    nu, u0 = proc.stdout.split()
    return int(nu), float(u0)
