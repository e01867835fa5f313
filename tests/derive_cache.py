"""One derivation per distinct model for the whole test run, shared by the pytest-xdist workers.

:func:`derived_folder` derives a model with :func:`flmgen.derive.api.derive_model` into a cache
folder keyed by what the model depends on: the arm's input hash (arm with its modes resolved, mode
family, parametric flag, the generator's fingerprint; :func:`flmgen.derive.description.build.input_hash`)
and the model's name. A second call with the same key, in this process or in another worker, returns
the same folder without deriving again. The workers agree through the file system: each key has a lock
file (``fcntl.flock``), the first worker derives while holding it, and a folder counts as done only
once its ``.done`` marker is written after the derivation returned. The cache root is one per test run
(made by the controller, handed to the workers; :func:`cache_root`), so a run never sees another run's
models, and an edit of the generator between runs cannot be hidden.

The folders are shared: a test that changes a model's files copies the folder first (``shutil.copytree``).
Tests of the derivation itself (reuse, --force, bad input, freshness of ``generated/``) call
``derive_model`` directly, not this cache.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

from flmgen.derive.api import derive_model, resolve_arm
from flmgen.derive.description.build import generator_fingerprint, input_hash
from flmgen.derive.spec.names import default_name

#: the environment variable naming the run's cache root (set by tests/conftest.py for every worker)
ENV = "FLMGEN_TEST_DERIVE_CACHE"

_memo: dict[str, Path] = {}


def cache_root() -> Path:
    """The run's cache root: ``$FLMGEN_TEST_DERIVE_CACHE`` (one folder per test run), else a temporary
    folder for this process."""
    where = os.environ.get(ENV)
    if not where:
        where = tempfile.mkdtemp(prefix="flmgen-test-derive-")
        os.environ[ENV] = where
    root = Path(where)
    root.mkdir(parents=True, exist_ok=True)
    return root


@contextmanager
def _locked(path: Path):
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def model_key(n_modes: int = 2, params=None, family: str = "clamped-free", name: str | None = None,
              parametric: bool = False) -> str:
    """The cache key of a model: SHA-256 over its input hash and its name."""
    arm = resolve_arm(params, n_modes)
    name = default_name(arm, family, parametric) if name is None else name
    body = f"{input_hash(arm, family, parametric, generator_fingerprint())}\0{name}"
    return hashlib.sha256(body.encode()).hexdigest()[:24]


def derived_folder(n_modes: int = 2, params=None, family: str = "clamped-free", name: str | None = None,
                   parametric: bool = False) -> Path:
    """The folder ``<cache>/<key>/<name>`` of the model :func:`flmgen.derive.api.derive_model` derives from
    these arguments (the same meaning), derived once per test run.

    Parameters
    ----------
    n_modes, params, family, name, parametric
        As :func:`flmgen.derive.api.derive_model` (``params`` an ArmSpec, a TOML path or None).

    Returns
    -------
    Path
        The model's folder (``name.py``, ``name.c``, ``model.json``, ...); shared: do not modify it.
    """
    key = model_key(n_modes, params, family, name, parametric)
    if key in _memo:
        return _memo[key]
    base = cache_root() / key
    base.mkdir(exist_ok=True)
    done = base / ".done"
    with _locked(base / ".lock"):
        if done.is_file():
            folder = Path(done.read_text())
        else:
            folder = derive_model(n_modes, params=params, family=family, name=name, out_dir=base,
                                  parametric=parametric).folder
            done.write_text(str(folder))
    _memo[key] = folder
    return folder


def derived_text(text: str | None, name: str, n_modes: int = 2, **options) -> Path:
    """:func:`derived_folder` of an arm given as TOML text (None: the paper's Table 1), written to the cache
    under its own hash so that the same text is one file."""
    params = None
    if text is not None:
        tomls = cache_root() / "arms"
        tomls.mkdir(exist_ok=True)
        params = tomls / f"{name}-{hashlib.sha256(text.encode()).hexdigest()[:16]}.toml"
        if not params.is_file():
            tmp = params.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, params)
    return derived_folder(n_modes, params, name=name, **options)
