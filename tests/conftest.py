"""Shared fixtures: the committed default models, loaded straight from their files."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
GENERATED = ROOT / "generated"
#: the warnings every test compiles generated C with (embedders build with strict flags)
C_WARNINGS = ("-Wall", "-Wextra", "-Wshadow", "-Werror", "-pedantic")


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
