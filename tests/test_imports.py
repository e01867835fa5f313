"""Imports go one way: every module of the package imports on its own in a fresh interpreter."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor


def _modules() -> list[str]:
    import flmgen.derive  # installed from the top-level derive/ folder (package-dir mapping)

    names = {"flmgen", "flmgen.derive"}
    for pkg in (flmgen, flmgen.derive):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            names.add(info.name)
    return sorted(names)


def test_every_module_imports_alone_in_a_fresh_interpreter():
    mods = _modules()
    assert {"flmgen.cli.main", "flmgen.cli.derive", "flmgen.cli.simulate", "flmgen.cli.audit_paper",
            "flmgen.cli.compare_paper", "flmgen.model.loader", "flmgen.model.compiled", "flmgen.derive.api"} <= set(mods)

    def run(name):
        proc = subprocess.run([sys.executable, "-c", f"import {name}"], capture_output=True, text=True, timeout=120)
        return name, proc.returncode, proc.stderr.strip().splitlines()[-1:] if proc.stderr else []

    with ThreadPoolExecutor(max_workers=4) as pool:
        bad = [(n, err) for n, rc, err in pool.map(run, mods) if rc != 0]
    assert not bad, f"modules that do not import on their own: {bad}"


def test_the_runtime_does_not_import_sympy():
    code = "import sys, flmgen.model.loader, flmgen.sim.scenario, flmgen.control.sdre, flmgen.control.kalman; print('sympy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr
