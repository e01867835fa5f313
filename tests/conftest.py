"""Shared fixtures: the committed default models, loaded straight from their files, and the models the
runtime tests derive, each derived once per test session (:func:`derived`)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from derive_cache import ENV, derived_text

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
GENERATED = ROOT / "generated"
#: the warnings every test compiles generated C with (embedders build with strict flags)
C_WARNINGS = ("-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic")


def one_link(n_modes: int = 2, length: float = 0.9):
    """The :class:`flmgen.model.layout.Layout` of a one-link model with *n_modes* modes (states ``theta,
    theta_dot, delta1, delta1_dot, ...``), for the tests of what only needs a layout."""
    from flmgen.model.layout import Layout

    names = ("theta", "theta_dot", *(f"delta{i + 1}{d}" for i in range(n_modes) for d in ("", "_dot")))
    return Layout(1, (0,), (tuple(2 + 2 * i for i in range(n_modes)),), (length,), names, ("tau",),
                  ("theta", "y", "tip_deflection", "tip_x", "tip_y"))


def import_generated(folder: Path):
    """Import NAME.py from a generated folder without touching sys.modules."""
    name = folder.name
    spec = importlib.util.spec_from_file_location(f"_test_{name}_{id(folder)}", folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def flm2():
    return import_generated(GENERATED / "flm2")


@pytest.fixture(scope="session")
def flm2_hub():
    return import_generated(GENERATED / "flm2_hub")


@pytest.fixture(scope="session")
def derived():
    """``derived(name, arm_toml=None, n_modes=2, **options)`` -> the folder of that model, derived once per
    test run for every worker (:func:`derive_cache.derived_text`; the same arguments give the same folder,
    shared: copy it before changing its files): *arm_toml* the arm file's text (None: Table 1), *options*
    those of :func:`flmgen.derive.api.derive_model` (``family``, ``parametric``)."""

    def derive(name: str, arm_toml: str | None = None, n_modes: int = 2, **options) -> Path:
        return derived_text(arm_toml, name, n_modes, **options)

    return derive


#: fmpy's message printer as a ctypes thunk that lives as long as the process, re-installed in fmpy's logger
#: proxy after a test's own logger (see :func:`fmu_messages`)
_FMPY_DEFAULT: list = []


@pytest.fixture
def fmu_messages():
    """``(messages, logger)``: a logger for fmpy (``simulate_fmu(..., logger=logger)``,
    ``instantiate_fmu(..., logger=logger)``) that appends every FMU log message to *messages*.

    fmpy formats the messages in a native proxy that keeps the LAST logger given to it in a process-wide
    variable, while the ctypes thunk of that logger dies with the FMU object; an FMU instantiated later
    with fmpy's default callbacks would then log through a freed thunk (a segmentation fault). So the
    teardown re-installs a logger that lives as long as the process.
    """
    pytest.importorskip("fmpy", reason="fmpy is not installed (pip install fmpy, in the test extra)")
    from ctypes import byref

    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    messages: list[str] = []

    def logger(env, name, status, category, message):
        messages.append(message.decode() if isinstance(message, bytes) else str(message))

    yield messages, logger
    if not _FMPY_DEFAULT:
        _FMPY_DEFAULT.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()  # a fresh struct: the proxy replaces its logger with itself
    callbacks.logger = _FMPY_DEFAULT[0]
    addLoggerProxy(byref(callbacks))


@pytest.fixture(scope="session")
def table1():
    """The paper's Table 1 link (a LinkSpec, modes not set)."""
    from flmgen.derive.spec.parse import load_arm

    return load_arm().links[0]


def pytest_report_header(config):
    """Name the BLAS kernels in use: numerical results (and so failures near a tolerance) depend on them."""
    import numpy  # noqa: F401  (loads numpy's and scipy's BLAS so that threadpoolctl sees them)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    kernels = sorted({f"{i.get('internal_api')} {i.get('architecture', '?')}" for i in threadpool_info()
                      if i.get("user_api") == "blas"})
    return "BLAS: " + (", ".join(kernels) or "none found")


def pytest_configure(config):
    """One derivation cache folder for the whole run (:mod:`derive_cache`): made by the controller (or the
    only process) before the xdist workers start, which inherit its name through the environment."""
    if not hasattr(config, "workerinput") and not os.environ.get(ENV):
        where = tempfile.mkdtemp(prefix="flmgen-test-derive-")
        os.environ[ENV] = where
        config._flmgen_derive_cache = where


def pytest_unconfigure(config):
    """Remove the run's derivation cache (only the folder this run made)."""
    where = getattr(config, "_flmgen_derive_cache", None)
    if where:
        shutil.rmtree(where, ignore_errors=True)
