"""Load a model and wrap it in an immutable :class:`Model` that carries its layout.

A generated model is a folder ``NAME/`` holding ``NAME.py`` (the NumPy module emitted by ``flmgen
derive``, following :mod:`flmgen.model.contract`) and ``model.json``. :func:`load_model` finds it by
path or by name (or takes a preset registered in :mod:`flmgen.model.presets`), imports the module and
returns a :class:`Model`: the contract's functions under snake-case names, the constants, and the
:class:`flmgen.model.layout.Layout` (joints, links, inputs, names) computed once.

Backends plug in through :data:`BACKENDS`: a backend is a callable ``(folder: Path, name: str) ->
module-like`` returning an object that follows :class:`flmgen.model.contract.ModelModule`.

The functions that solve with M(q) (``f``, ``g``, ``sdc``, ``sdc_about``, ``jacobian``,
``linearize``) raise :class:`flmgen.errors.ModelValidityError` (``.state``) where M(q) is not
positive definite (the state left the model's validity region; the test of
:data:`flmgen.model.contract.MASS_PIVOT_RTOL`), on both backends: the NumPy module raises it directly
(its own class is bound to a subclass of flmgen's when :mod:`flmgen.model.numpy_import` imports it), the
C backend turns ``NAME_MODEL_MASS_NOT_PD`` into it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

import flmgen
from flmgen.errors import ModelError, ModelValidityError, ParameterError
from flmgen.model.bound import bind
from flmgen.model.compiled import c_backend
from flmgen.model.contract import check_module
from flmgen.model.layout import Layout, layout_of
from flmgen.model.numpy_import import import_numpy_module
from flmgen.model.presets import preset_module, preset_names

#: Backend registry: name -> loader ``(folder, name) -> module-like object`` following the
#: generated-module contract.
BACKENDS: dict[str, Callable[[Path, str], Any]] = {"numpy": import_numpy_module, "c": c_backend}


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
    dirs.append(Path(flmgen.__file__).resolve().parents[1] / "generated")
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def available_models() -> list[str]:
    """Names of the models found in :func:`search_dirs` (plus the presets)."""
    names = set()
    for d in search_dirs():
        if d.is_dir():
            names.update(p.name for p in d.iterdir() if (p / f"{p.name}.py").is_file())
    return sorted(names) + list(preset_names())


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


def load_model(name_or_path: str | os.PathLike = "flm2", backend: str = "numpy", params: dict | None = None) -> Model:
    """Load a generated model or a preset.

    Parameters
    ----------
    name_or_path : str or path-like
        A generated folder (containing ``NAME.py`` and ``model.json``), a name looked up as
        ``DIR/NAME`` for DIR in :func:`search_dirs`, or the name of a preset
        (:mod:`flmgen.model.presets`; ``"paper"``: the paper's printed model), unless a folder of
        that name with its module is in the working directory.
    backend : str
        A key of :data:`BACKENDS`: ``"numpy"`` (the generated NumPy module) or
        ``"c"`` (the generated C, compiled and cached; :mod:`flmgen.model.compiled`).
    params : dict, optional
        A parametric model's run-time parameters (SI; keys of its ``PARAM_DEFAULTS`` such as
        ``{"link1.length": 1.1, "link1.joint_stiffness": 40.0}``, or their ``PARAM_ALIASES``), validated by
        its ``resolve_params``: every function of either backend runs at them (:func:`flmgen.model.bound.bind`;
        the C constants built by ``NAME_consts_init``), ``PARAMS`` and ``NATURAL_FREQUENCIES_HZ`` are theirs
        and the compiled closed loop takes them. None: the defaults.

    Returns
    -------
    Model

    Raises
    ------
    ModelError
        Unknown name / backend, missing files, or a module that breaks the contract.
    ParameterError
        *params* for a model that is not parametric (or a preset), or parameters it refuses (naming the key).
    """
    if backend not in BACKENDS:
        raise ModelError(f"unknown backend {backend!r}; available: {', '.join(sorted(BACKENDS))}")
    text = str(name_or_path)
    if not _is_path(name_or_path) and not Path(text, f"{text}.py").is_file():
        module = preset_module(text)
        if module is not None:
            if params is not None:
                raise ParameterError(f"the preset {text!r} takes no params (it is not a parametric model)")
            if backend != "numpy":
                raise ModelError(f"the preset {text!r} is only available with the numpy backend")
            return Model.from_module(module, name=text, folder=None, backend=backend)
    folder = _resolve(name_or_path)
    name = folder.name
    module = BACKENDS[backend](folder, name) if params is None else _at_params(folder, name, backend, params)
    return Model.from_module(module, name=name, folder=folder, backend=backend)


def _at_params(folder: Path, name: str, backend: str, params: dict) -> Any:
    """The model in *folder* on *backend* at the run-time parameters *params* (validated by its module)."""
    module = import_numpy_module(folder, name)
    if not hasattr(module, "resolve_params"):
        raise ParameterError(f"model {name!r} is not parametric, so it takes no params: derive it with "
                             "flmgen derive --parametric")
    resolved = module.resolve_params(params)
    if backend == "numpy":
        return bind(module, resolved)
    if backend == "c":
        return c_backend(folder, name, resolved)
    raise ModelError(f"the backend {backend!r} takes no params")  # pragma: no cover (a backend added later)


class Linearization(NamedTuple):
    """``x' = A x + B u``, ``y = C x + D u`` about a point; rows of C and D: ``Model.output_names``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


@dataclass(frozen=True)
class Model:
    """Immutable view of a model module (the contract of :mod:`flmgen.model.contract`) and its layout.

    State ``x``: the joint angles, their rates, then every link's modal displacements and their rates
    (``layout``; one link: ``[theta, theta_dot, delta_1, delta_1_dot, ...]``, rad, rad/s, m, m/s); input
    ``u`` (NU,) = the joint torques (N m; a Python number is accepted where NU = 1). Every function
    accepts one state ``(n_states,)`` or a batch ``(n_states, K)`` and returns what the module returns.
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
    layout: Layout
    module: Any = field(repr=False, compare=False)

    @classmethod
    def from_module(cls, module: Any, name: str, folder: Path | None, backend: str) -> Model:
        """Wrap *module* after checking it follows the contract; its layout is computed here, once."""
        check_module(module, name)
        return cls(
            name=name,
            n_modes=int(module.N_MODES),
            n_states=int(module.N_STATES),
            state_names=tuple(module.STATE_NAMES),
            params=dict(module.PARAMS),
            natural_frequencies_hz=tuple(float(v) for v in module.NATURAL_FREQUENCIES_HZ),
            source_hash=module.SOURCE_HASH,
            mode_family=module.MODE_FAMILY,
            backend=backend,
            folder=folder,
            layout=layout_of(module),
            module=module,
        )

    # --- the contract's functions -----------------------------------------
    def f(self, x: np.ndarray, u: np.ndarray | float | None = None) -> np.ndarray:
        """State derivative ``f(x) + g(x) u``, shape like *x*; *u* (NU[, K]) (None: zero torques)."""
        return self.module.f(x, u)

    def g(self, x: np.ndarray) -> np.ndarray:
        """Input matrix ``g(x)``, (NS, NU[, K])."""
        return self.module.g(x)

    def sdc(self, x: np.ndarray, alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """SDC pair ``(A (NS, NS[, K]), B (NS, NU[, K]))`` with ``A x + B u = f(x, u)``."""
        return self.module.sdc(x, alpha)

    def output(self, x: np.ndarray) -> np.ndarray:
        """Normalised tip outputs ``y_i = alpha_i + v_i(L_i)/L_i`` (rad), (NL[, K])."""
        return self.module.output(x)

    def tip_deflection(self, x: np.ndarray) -> np.ndarray:
        """Tip deflections ``v_i(L_i)`` in the link frames (m), (NL[, K])."""
        return self.module.tip_deflection(x)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """Total energy ``T + V`` (J)."""
        return self.module.energy(x)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix ``M(q)`` (N_COORDS, N_COORDS[, K]), ``q = x[0::2]``."""
        return self.module.mass_matrix(q)

    def stiffness(self) -> np.ndarray:
        """Stiffness matrix ``K`` (N_COORDS, N_COORDS)."""
        return self.module.stiffness()

    def linearize(self, x0: np.ndarray | None = None, u0: np.ndarray | float | None = None) -> Linearization:
        """``Linearization(A, B (NS, NU), C, D)``: the Jacobians of ``f`` at ``(x0, u0)`` (None: the origin,
        zero torques) and the output matrices, rows :attr:`output_names`.

        A model without emitted Jacobians (a preset) linearises only at the origin.
        """
        at_origin = x0 is None and (u0 is None or np.all(np.asarray(u0) == 0.0))
        if not at_origin and not self.has_jacobian:
            raise ModelError(f"model {self.name!r} linearises only at the origin (no emitted Jacobians)")
        return Linearization(*self.module.linearize(x0, u0))

    def jacobian(self, x: np.ndarray, u: np.ndarray | float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(df/dx (NS, NS), df/du (NS, NU))`` at ``(x, u)``."""
        if not self.has_jacobian:
            raise ModelError(f"model {self.name!r} has no emitted Jacobians")
        return self.module.jacobian(x, u)

    def equilibrium(self, theta_ref) -> tuple[np.ndarray, np.ndarray]:
        """Static equilibrium at the free joints' angles *theta_ref* (rad, (NU,)): ``(x_eq (NS,), u_eq (NU,))``
        (the holding inputs, N m or V for a motor; an elastic joint's rotor angle in ``x_eq`` is theta + tau/k).
        Without gravity ``x_eq`` sets the joint angles (and the rotors with them), ``u_eq = 0``.

        Raises
        ------
        ModelError
            There is no static equilibrium at *theta_ref* (the static stiffness is singular or the model's
            Newton iteration on the static residual does not converge; the same for both backends)."""
        try:
            x_eq, u_eq = self.module.equilibrium(np.asarray(theta_ref, dtype=float))
        except np.linalg.LinAlgError as exc:
            raise ModelError(f"model {self.name!r}: {exc}") from None
        return np.asarray(x_eq, dtype=float), np.asarray(u_eq, dtype=float).reshape(self.n_inputs)

    def sdc_about(self, x: np.ndarray, x_eq: np.ndarray, alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """SDC of the error dynamics: ``f(x, u_eq + v) == A (x - x_eq) + B v``."""
        return self.module.sdc_about(x, x_eq, alpha)

    # --- what the model has -----------------------------------------------
    @property
    def n_inputs(self) -> int:
        """Number of inputs NU (joint torques)."""
        return self.layout.n_inputs

    @property
    def n_links(self) -> int:
        """Number of links NL."""
        return self.layout.n_links

    @property
    def input_names(self) -> tuple[str, ...]:
        """``INPUT_NAMES`` (``tau``; ``tau1..tauNU``)."""
        return self.layout.input_names

    @property
    def output_names(self) -> tuple[str, ...]:
        """Rows of :meth:`linearize`'s C and D."""
        return self.layout.output_names

    @property
    def has_jacobian(self) -> bool:
        """Whether the module emits the Jacobians (``jacobian``, ``linearize(x0, u0)``)."""
        return hasattr(self.module, "jacobian")

    @property
    def symmetry(self) -> str:
        """``"rotation"`` (theta_1 does not enter the dynamics) or ``"none"`` (gravity)."""
        return str(getattr(self.module, "SYMMETRY", "rotation"))

    @property
    def has_gravity(self) -> bool:
        """Whether the arm moves in a vertical plane."""
        return bool(getattr(self.module, "HAS_GRAVITY", False))

    # --- checks -------------------------------------------------------------
    def theta_enters_dynamics(self, samples: int = 8, seed: int = 0, rtol: float = 1e-9) -> bool:
        """Whether ``f`` or ``sdc`` depend on theta_1 (checked numerically; an elastic joint 1 turns its rotor
        angle with it: the spring sees only their difference).

        Evaluates ``f`` and ``A, B = sdc(x)`` at *samples* seeded random states
        and again with ``theta`` shifted by several values (skipping a state where ``f`` is
        not finite or raises ModelValidityError, outside the model's validity); any relative change
        above *rtol* means theta enters the dynamics, in which case regulating
        ``x - x_ref`` (the SDRE tracking law) is not exact.
        """
        rng = np.random.default_rng(seed)
        lay = self.layout
        scale = np.ones(self.n_states)
        scale[list(lay.joint_states)], scale[list(lay.joint_rate_states)] = np.pi, 3.0
        scale[list(lay.mode_states)] = 0.02
        # the arm turned as a whole: theta_1 and, for an elastic joint 1, its rotor angle with it
        turn = sorted({lay.joint_states[0], lay.encoder_states[0]})
        for _ in range(samples):
            x = rng.uniform(-1.0, 1.0, self.n_states) * scale
            u = rng.uniform(-1.0, 1.0, self.n_inputs)
            try:
                f0 = self.f(x, u)
                a0, b0 = self.sdc(x)
                shifted = []
                for shift in (0.7, -2.3, 10.0):
                    xs = x.copy()
                    xs[turn] += shift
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

    def require_inputs(self, what: str) -> None:
        """Raise :class:`ModelError` naming the missing input when the model has none.

        An arm whose joints are all locked (one link clamped at joint 1) has ``N_INPUTS = 0``: its free
        vibration is ``f(x)`` (``u`` None), and *what* (the control loop, a filter, the FMU, ...) has
        nothing to act with.
        """
        if self.n_inputs == 0:
            raise ModelError(f"model {self.name!r} has no input (every joint is locked, 'link[1].locked'): {what} "
                             "needs a joint torque; free a joint, or integrate its free vibration with model.f(x)")

    def require_free_base(self, what: str) -> None:
        """Raise :class:`ModelError` when joint 1 is locked (a chain clamped at its base).

        The tracking law regulates ``x - x_ref``, exact for an arm that turns as a whole about a free
        joint 1 (``SYMMETRY = "rotation"``); with joint 1 held the outer joint angles enter the dynamics.
        """
        locks = self.layout.locked_angles
        if locks and locks[0] is not None:
            raise ModelError(f"model {self.name!r} has joint 1 locked ('link[1].locked'): {what} needs joint 1 free "
                             "(the tracking law regulates x - x_ref, exact only for an arm turning about joint 1)")

    def require_theta_free(self) -> None:
        """Check the model against its declared ``SYMMETRY``; raise :class:`ModelError` if it is false.

        ``"rotation"``: theta must not enter ``f`` / ``sdc`` (checked numerically, as the tracking
        law regulates ``x - x_ref``). ``"none"`` (tracking about ``equilibrium`` with ``sdc_about``):
        theta must indeed enter the dynamics (a model declaring no symmetry that has one is mislabelled).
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
            if not enters:
                raise ModelError(f"model {self.name!r} declares SYMMETRY = 'none' but theta does not "
                                 "enter its dynamics: the declaration is false")
        else:
            raise ModelError(f"model {self.name!r}: unknown SYMMETRY {self.symmetry!r}")
