"""Load a generated model and wrap it in an immutable :class:`Model`.

A generated model is a folder ``NAME/`` holding ``NAME.py`` (the NumPy module
emitted by ``flmgen derive``, following :mod:`flmgen.model.contract`) and
``model.json``. :func:`load_model` finds it by path or by name, imports the
module from its file, and returns a :class:`Model` exposing the contract's
attributes and functions under snake-case names.

Backends plug in through :data:`BACKENDS`: a backend is a callable
``(folder: Path, name: str) -> module-like`` returning an object that follows
:class:`flmgen.model.contract.ModelModule`.

The functions that solve with M(q) (``f``, ``g``, ``sdc``, ``sdc_about``, ``jacobian``,
``linearize``) raise :class:`flmgen.errors.ModelValidityError` (``.state``) where M(q) is not
positive definite (the state left the model's validity region; the test of
:data:`flmgen.model.contract.MASS_PIVOT_RTOL`), on both backends: the NumPy module raises it directly
(its own class is bound to a subclass of flmgen's when :mod:`flmgen.model.numpy_import` imports it), the
C backend turns ``NAME_MODEL_MASS_NOT_PD`` into it.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from flmgen.errors import ModelError, ModelValidityError
from flmgen.model.contract import check_module
from flmgen.model.numpy_import import import_numpy_module

#: The special name that loads the paper's printed model (``flmgen.paper.model``).
PAPER_NAME = "paper"


def _c_backend(folder: Path, name: str) -> Any:
    """The compiled backend (:mod:`flmgen.model.compiled`), imported on first use."""
    try:
        from flmgen.model.compiled import c_backend
    except ImportError as exc:
        raise ModelError(f"the C backend is not available: {exc}") from exc
    return c_backend(folder, name)


#: Backend registry: name -> loader ``(folder, name) -> module-like object``
#: following the generated-module contract.
BACKENDS: dict[str, Callable[[Path, str], Any]] = {"numpy": import_numpy_module, "c": _c_backend}


def search_dirs() -> list[Path]:
    """Folders searched for a model given by name, in order.

    ``$FLMGEN_GENERATED`` (if set), ``./generated`` and the source checkout's
    ``generated/`` folder.
    """
    dirs: list[Path] = []
    env = os.environ.get("FLMGEN_GENERATED")
    if env:
        dirs.append(Path(env))
    dirs.append(Path.cwd() / "generated")
    import flmgen

    dirs.append(Path(flmgen.__file__).resolve().parents[1] / "generated")
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def available_models() -> list[str]:
    """Names of the models found in :func:`search_dirs` (plus ``"paper"``)."""
    names = set()
    for d in search_dirs():
        if d.is_dir():
            names.update(p.name for p in d.iterdir() if (p / f"{p.name}.py").is_file())
    return sorted(names) + [PAPER_NAME]


def _is_path(name_or_path: str | os.PathLike) -> bool:
    text = str(name_or_path)
    return isinstance(name_or_path, os.PathLike) or os.sep in text or "/" in text or text in (".", "..")


def _resolve(name_or_path: str | os.PathLike) -> Path:
    """The generated folder for a path (PathLike or containing a separator) or a bare name."""
    p = Path(name_or_path)
    text = str(name_or_path)
    if p.suffix == ".py" and p.is_file():
        return p.parent
    if _is_path(name_or_path):
        if p.is_dir():
            return p
        raise ModelError(f"model folder {text} does not exist")
    if (p / f"{text}.py").is_file():  # a bare name that is a generated folder in the cwd
        return p
    tried = []
    for d in search_dirs():
        cand = d / text
        tried.append(str(cand))
        if (cand / f"{text}.py").is_file():
            return cand
    raise ModelError(
        f"no model named {text!r}; looked in: {', '.join(tried)}; "
        f"available: {', '.join(available_models())} "
        "(generate one with `flmgen derive`, or pass a folder path)"
    )


def load_model(name_or_path: str | os.PathLike = "flm2", backend: str = "numpy") -> Model:
    """Load a generated model.

    Parameters
    ----------
    name_or_path : str or path-like
        A generated folder (containing ``NAME.py`` and ``model.json``), or a
        name looked up as ``DIR/NAME`` for DIR in :func:`search_dirs`. The name
        ``"paper"`` loads the paper's printed model (``flmgen.paper.model``).
    backend : str
        A key of :data:`BACKENDS`: ``"numpy"`` (the generated NumPy module) or
        ``"c"`` (the generated C, compiled and cached; :mod:`flmgen.model.compiled`).

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        Unknown name / backend, missing files, or a module that breaks the contract.
    """
    if backend not in BACKENDS:
        raise ModelError(f"unknown backend {backend!r}; available: {', '.join(sorted(BACKENDS))}")
    if str(name_or_path) == PAPER_NAME and not _is_path(name_or_path) and not Path(PAPER_NAME, "paper.py").is_file():
        if backend != "numpy":
            raise ModelError("the paper model is only available with the numpy backend")
        try:
            module = importlib.import_module("flmgen.paper.model")
        except ImportError as exc:
            raise ModelError(f"the paper's printed model (flmgen.paper.model) is not available: {exc}") from exc
        return Model.from_module(module, name=PAPER_NAME, folder=None, backend=backend)
    folder = _resolve(name_or_path)
    name = folder.name
    module = BACKENDS[backend](folder, name)
    return Model.from_module(module, name=name, folder=folder, backend=backend)


class Linearization(NamedTuple):
    """``x' = A x + B u``, ``y = C x + D u`` about a point; rows of C and D: ``Model.output_names``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


@dataclass(frozen=True)
class Model:
    """Immutable view of a model module (the contract of :mod:`flmgen.model.contract`).

    State ``x = [theta, theta_dot, delta_1, delta_1_dot, ...]`` (rad, rad/s, m,
    m/s); input ``u`` = hub torque (N m). Every function accepts one state
    ``(n_states,)`` or a batch ``(n_states, K)``.
    """

    name: str
    n_modes: int
    n_states: int
    state_names: tuple[str, ...]
    params: dict
    natural_frequencies_hz: tuple[float, ...]
    source_hash: str
    mode_family: str
    backend: str
    folder: Path | None
    module: Any = field(repr=False, compare=False)

    @classmethod
    def from_module(cls, module: Any, name: str, folder: Path | None, backend: str) -> Model:
        """Wrap *module* after checking it follows the contract."""
        check_module(module, name)
        n_modes, n_states = int(module.N_MODES), int(module.N_STATES)
        names = tuple(module.STATE_NAMES)
        return cls(
            name=name,
            n_modes=n_modes,
            n_states=n_states,
            state_names=names,
            params=dict(module.PARAMS),
            natural_frequencies_hz=tuple(float(v) for v in module.NATURAL_FREQUENCIES_HZ),
            source_hash=module.SOURCE_HASH,
            mode_family=module.MODE_FAMILY,
            backend=backend,
            folder=folder,
            module=module,
        )

    # --- the contract's functions -----------------------------------------
    def f(self, x: np.ndarray, u: float | np.ndarray) -> np.ndarray:
        """State derivative ``f(x) + g(x) u`` (eq. 11), shape like *x*."""
        return self.module.f(x, u)

    def g(self, x: np.ndarray) -> np.ndarray:
        """Input vector ``g(x)`` (eq. 11), shape like *x*."""
        return self.module.g(x)

    def sdc(self, x: np.ndarray, alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """SDC pair ``(A(x), B(x))`` with ``A x + B u = f(x, u)`` (eq. 14)."""
        return self.module.sdc(x, alpha)

    def output(self, x: np.ndarray) -> np.ndarray:
        """Normalised tip output ``theta + v(L)/L`` (eq. 9), rad."""
        return self.module.output(x)

    def tip_deflection(self, x: np.ndarray) -> np.ndarray:
        """Tip deflection ``v(L)`` (m)."""
        return self.module.tip_deflection(x)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """Total energy ``T + V`` (J)."""
        return self.module.energy(x)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix ``M(q)`` (eq. 8), ``q = [theta, delta_1..N]``."""
        return self.module.mass_matrix(q)

    def linearize(self, x0: np.ndarray | None = None, u0=0.0) -> Linearization:
        """``Linearization(A, B (n_states, n_inputs), C, D)``: the Jacobians of ``f + g u`` at
        ``(x0, u0)`` (``x0 = None`` is the origin) and the output matrices, rows
        ``output_names``.

        Models without emitted Jacobians (the paper preset, older generated modules) only
        linearise at the origin; their C is read off their linear outputs (theta, y, v(L)).
        """
        if x0 is None and (u0 is None or np.all(np.asarray(u0) == 0.0)):
            lin = self.module.linearize()
        elif not self.has_jacobian:
            raise ModelError(f"model {self.name!r} linearises only at the origin (no emitted Jacobians)")
        else:
            if self.n_inputs > 1 and np.ndim(u0) == 0 and float(u0) == 0.0:
                u0 = None  # a chain: zero torques
            lin = self.module.linearize(x0, u0)
        if len(lin) == 4:
            return Linearization(*lin)
        A, B = lin
        ns = self.n_states
        eye = np.eye(ns)
        C = np.vstack([eye[0], np.asarray(self.module.output(eye), dtype=float).reshape(ns),
                       np.asarray(self.module.tip_deflection(eye), dtype=float).reshape(ns)])
        return Linearization(np.asarray(A), np.asarray(B).reshape(ns, -1), C, np.zeros((3, 1)))

    @property
    def output_names(self) -> tuple[str, ...]:
        """Rows of :meth:`linearize`'s C and D."""
        return tuple(getattr(self.module, "OUTPUT_NAMES", ("theta", "output", "tip_deflection")))

    @property
    def n_inputs(self) -> int:
        """Number of inputs (1, or N_LINKS joint torques for a serial chain)."""
        return int(getattr(self.module, "N_INPUTS", 1))

    @property
    def n_links(self) -> int:
        """Number of links (1 for a single-link model)."""
        return int(getattr(self.module, "N_LINKS", 1))

    @property
    def has_jacobian(self) -> bool:
        """Whether the module emits the Jacobians (``jacobian``, ``linearize(x0, u0)``)."""
        return hasattr(self.module, "jacobian")

    @property
    def symmetry(self) -> str:
        """``"rotation"`` (theta does not enter the dynamics) or ``"none"`` (gravity)."""
        return str(getattr(self.module, "SYMMETRY", "rotation"))

    @property
    def has_gravity(self) -> bool:
        """Whether the link moves in a vertical plane."""
        return bool(getattr(self.module, "HAS_GRAVITY", False))

    @property
    def tracks_equilibrium(self) -> bool:
        """Whether the model provides ``equilibrium`` and ``sdc_about`` (tracking about the equilibrium)."""
        return hasattr(self.module, "equilibrium") and hasattr(self.module, "sdc_about")

    def jacobian(self, x: np.ndarray, u: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """``(df/dx (n_states, n_states), df/du (n_states,))`` at ``(x, u)``."""
        if not self.has_jacobian:
            raise ModelError(f"model {self.name!r} has no emitted Jacobians")
        return self.module.jacobian(x, u)

    def equilibrium(self, theta_ref: float) -> tuple[np.ndarray, float]:
        """Static equilibrium at hub angle *theta_ref* (rad): ``(x_eq, u_eq)`` (holding torque, N m).

        Without gravity (or for models without it) ``([theta_ref, 0, ...], 0.0)``.
        """
        if hasattr(self.module, "equilibrium"):
            return self.module.equilibrium(theta_ref)
        x_eq = np.zeros(self.n_states)
        x_eq[0] = float(theta_ref)
        return x_eq, 0.0

    def sdc_about(self, x: np.ndarray, x_eq: np.ndarray, alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """SDC of the error dynamics: ``f(x) + g(x)(u_eq + v) == A (x - x_eq) + B v``."""
        if hasattr(self.module, "sdc_about"):
            return self.module.sdc_about(x, x_eq, alpha)
        return self.module.sdc(x, alpha)

    # --- checks -------------------------------------------------------------
    def theta_enters_dynamics(self, samples: int = 8, seed: int = 0, rtol: float = 1e-9) -> bool:
        """Whether ``f`` or ``sdc`` depend on ``x[0]`` (checked numerically).

        Evaluates ``f`` and ``A, B = sdc(x)`` at *samples* seeded random states
        and again with ``theta`` shifted by several values (skipping a state where ``f`` is
        not finite or raises ModelValidityError, outside the model's validity); any relative change
        above *rtol* means theta enters the dynamics, in which case regulating
        ``x - x_ref`` (the SDRE tracking law) is not exact.
        """
        rng = np.random.default_rng(seed)
        scale = np.ones(self.n_states)
        scale[0], scale[1] = np.pi, 3.0
        scale[2::2], scale[3::2] = 0.02, 1.0
        for _ in range(samples):
            x = rng.uniform(-1.0, 1.0, self.n_states) * scale
            u = float(rng.uniform(-1.0, 1.0)) if self.n_inputs == 1 else rng.uniform(-1.0, 1.0, self.n_inputs)
            try:
                f0 = self.f(x, u)
                a0, b0 = self.sdc(x)
                shifted = []
                for shift in (0.7, -2.3, 10.0):
                    xs = x.copy()
                    xs[0] += shift
                    shifted.append((self.f(xs, u), *self.sdc(xs)))
            except ModelValidityError:
                # outside the model's validity (with foreshortening the second-order kinetic energy
                # is positive definite only for moderate deflections): no evidence either way
                continue
            if not np.all(np.isfinite(f0)):
                continue
            for fs, as_, bs in shifted:
                for ref, new in ((f0, fs), (a0, as_), (b0, bs)):
                    tol = rtol * (1.0 + np.max(np.abs(ref)))
                    if not np.all(np.abs(np.asarray(new) - ref) <= tol):
                        return True
        return False

    def require_theta_free(self) -> None:
        """Check the model against its declared ``SYMMETRY``; raise :class:`ModelError` if it is false.

        ``"rotation"``: theta must not enter ``f`` / ``sdc`` (checked numerically, as the tracking
        law regulates ``x - x_ref``). ``"none"``: the model must provide ``equilibrium`` and
        ``sdc_about`` and theta must indeed enter the dynamics (a model declaring no symmetry
        that has one is mislabelled).
        """
        enters = self.theta_enters_dynamics()
        if self.symmetry == "rotation":
            if enters:
                raise ModelError(
                    f"model {self.name!r}: f or sdc depend on theta (x[0]), so regulating x - x_ref "
                    "is not exact; the SDRE tracking law here requires a theta-free model "
                    "(or one declaring SYMMETRY = 'none' with equilibrium and sdc_about)"
                )
        elif self.symmetry == "none":
            if not self.tracks_equilibrium:
                raise ModelError(f"model {self.name!r} declares SYMMETRY = 'none' but provides no "
                                 "equilibrium / sdc_about to track about")
            if not enters:
                raise ModelError(f"model {self.name!r} declares SYMMETRY = 'none' but theta does not "
                                 "enter its dynamics: the declaration is false")
        else:
            raise ModelError(f"model {self.name!r}: unknown SYMMETRY {self.symmetry!r}")
