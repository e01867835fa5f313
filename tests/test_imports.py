"""Imports go one way: every module imports on its own, the runtime without sympy, and the import graph has no cycle."""

from __future__ import annotations

import ast
import os
import pkgutil
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import ROOT

#: a meta-path finder that makes sympy unimportable, put in front of every other
BLOCK_SYMPY = """
import importlib.abc, sys
class _NoSympy(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "sympy" or name.startswith("sympy."):
            raise ImportError(f"sympy is blocked in this test ({name})")
        return None
sys.meta_path.insert(0, _NoSympy())
"""


def _modules() -> list[str]:
    import flmgen.derive  # installed from the top-level derive/ folder (package-dir mapping)

    names = {"flmgen", "flmgen.derive"}
    for pkg in (flmgen, flmgen.derive):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            names.add(info.name)
    return sorted(names)


def _runtime_modules() -> list[str]:
    """Every module of flmgen outside the symbolic pipeline (flmgen.derive)."""
    return [m for m in _modules() if m != "flmgen.derive" and not m.startswith("flmgen.derive.")]


#: imports every module named on the command line in a child forked from one interpreter that holds the
#: third-party libraries flmgen uses and none of flmgen's own modules: each child starts with no flmgen
#: module loaded, so a module that works only after another flmgen module was imported fails, as in a fresh
#: interpreter, without paying numpy's, scipy's, sympy's and matplotlib's import once per module
FORKED_IMPORTS = """
import importlib, os, sys
import click, jinja2, matplotlib, numpy, scipy.integrate, scipy.interpolate, scipy.linalg, scipy.optimize, sympy
matplotlib.use("Agg")
import matplotlib.pyplot
loaded = sorted(m for m in sys.modules if m == "flmgen" or m.startswith("flmgen."))
if loaded:
    sys.exit(f"flmgen modules loaded before the fork: {loaded}")
bad = []
for name in sys.argv[1:]:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            importlib.import_module(name)
            code = 0
        except BaseException as exc:
            os.write(w, f"{type(exc).__name__}: {exc}".encode())
            code = 1
        os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as fh:
        message = fh.read().decode(errors="replace")
    _, status = os.waitpid(pid, 0)
    if status != 0:
        bad.append(f"{name}: {message or f'exit status {status}'}")
print("\\n".join(bad))
"""


@pytest.mark.slow  # one child process per module
def test_every_module_imports_alone_in_a_fresh_interpreter():
    mods = _modules()
    assert {"flmgen.cli.main", "flmgen.cli.derive", "flmgen.cli.simulate", "flmgen.cli.audit_paper",
            "flmgen.cli.compare_paper", "flmgen.model.loader", "flmgen.model.compiled", "flmgen.derive.api"} <= set(mods)
    if hasattr(os, "fork"):
        out = subprocess.run([sys.executable, "-c", FORKED_IMPORTS, *mods], capture_output=True, text=True,
                             timeout=600)
        assert out.returncode == 0, out.stderr
        assert out.stdout.strip() == "", f"modules that do not import on their own:\n{out.stdout}"
        return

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


def test_every_runtime_module_imports_with_sympy_unimportable():
    mods = _runtime_modules()
    assert "flmgen.export.fmu" in mods and "flmgen.cli.main" in mods and "flmgen.paper.compiled" in mods
    code = BLOCK_SYMPY + "import importlib, sys\nbad = []\nfor name in sys.argv[1:]:\n" \
        "    try:\n        importlib.import_module(name)\n    except Exception as exc:\n" \
        "        bad.append(f'{name}: {type(exc).__name__}: {exc}')\nprint('\\n'.join(bad))\n"
    out = subprocess.run([sys.executable, "-c", code, *mods], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"runtime modules that need sympy:\n{out.stdout}"


def test_the_fmu_export_runs_with_sympy_unimportable(tmp_path):
    """The export takes the output gradients from the model's linearize, not from model.json's expressions."""
    code = BLOCK_SYMPY + f"from flmgen.export.fmu import export_fmu\nprint(export_fmu({str(ROOT / 'generated' / 'flm2')!r}, " \
        f"{str(tmp_path)!r}))\n"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert Path(out.stdout.strip()).is_file()


# --- the import graph ----------------------------------------------------------------------------------------

def _sources() -> dict[str, Path]:
    """Module name -> file of every module of the packages pyproject.toml lists (its package-dir mapping)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    dirs = cfg.get("package-dir", {})
    roots = {"flmgen": ROOT / "flmgen", **{name: ROOT / folder for name, folder in dirs.items() if name}}
    mods: dict[str, Path] = {}
    for pkg, folder in roots.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = list(rel.parts[:-1] if rel.name == "__init__" else rel.parts)
            mods[".".join([pkg, *parts])] = path
    return mods


def import_graph(mods: dict[str, Path]) -> dict[str, dict[str, int]]:
    """``module -> {imported module: line}`` from the AST: every ``import`` and ``from ... import``, at any
    depth (inside functions too), resolved to the project's modules; a module importing one of its own
    parent packages is not an edge (a package's ``__init__`` runs before its modules anyway)."""
    graph: dict[str, dict[str, int]] = {m: {} for m in mods}
    for mod, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = mod.split(".")
                    keep = len(pkg) - node.level + (1 if path.name == "__init__.py" else 0)
                    base = ".".join(pkg[:keep] + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for target in names:
                if target in mods and target != mod and not mod.startswith(target + "."):
                    graph[mod].setdefault(target, node.lineno)
    return graph


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, edges = work[-1]
            w = next(edges, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    comps.append(sorted(comp))
    return sorted(comps)


def test_the_cycle_finder_finds_a_cycle_and_only_cycles():
    graph = {"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}, "e": {}}
    assert import_cycles(graph) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b": 1}, "b": {}}) == []


def test_the_import_graph_of_derive_and_flmgen_has_no_cycle():
    mods = _sources()
    assert "flmgen.derive.api" in mods and "flmgen.model.loader" in mods
    graph = import_graph(mods)
    cycles = import_cycles(graph)
    lines = []
    for comp in cycles:
        lines.append(" , ".join(comp))
        lines += [f"    {mods[a].relative_to(ROOT)}:{graph[a][b]} imports {b}" for a in comp for b in sorted(graph[a])
                  if b in comp]
    assert not cycles, f"{len(cycles)} import cycle(s):\n" + "\n".join(lines)
