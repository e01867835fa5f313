"""TEMPORARY adapter: single-link models generated with a scalar torque, presented with the unified API.

Every model the runtime uses takes the torques as ``u`` of shape (NU,) (NumPy) and ``const double
u[NU]`` (C), and returns ``g`` (NS, NU), ``B`` (NS, NU), ``output`` and ``tip_deflection`` (NL,), the
rows ``theta, y, tip_deflection, tip_x, tip_y`` of ``linearize``'s C for one link, ``PARAMS["links"]``
(one dict per link). Single-link models generated before that API (their NumPy module has no
``MODES_PER_LINK``; their ``model.json`` no ``n_inputs``) take a scalar ``u`` and return the scalar
forms. This module is the one place that knows about them, applied when a model is loaded:

* :func:`adapt_module` wraps such a NumPy module (:class:`ScalarInputModule`); called by
  :meth:`flmgen.model.loader.Model.from_module` and :func:`flmgen.model.compiled.c_backend`;
* :func:`c_build` adds, to every build of such a model's C (the compiled backend, the embedded step and
  the compiled loop, the FMU), ``flmgen/csrc/scalar_input.[ch]``: the scalar functions are renamed
  ``NAME_*_scalar`` by function-like macros on the command line and the shim defines the unified
  ``NAME_f(x, u[1], xdot)``, ``NAME_g``, ``NAME_jacobian``, ``NAME_output(x, y[1])``,
  ``NAME_tip_deflection(x, d[1])`` and the filter steps with ``const double u[1]`` over them. Callers
  write the model's functions in parentheses, ``(NAME_f)(x, u, xdot)``, which a function-like macro
  does not expand.

Delete this module, ``flmgen/csrc/scalar_input.[ch]`` and their call sites once every model (the
committed ``generated/`` folders, and the models tests derive) is generated with the unified API.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from flmgen.errors import ModelError

#: the unified OUTPUT_NAMES of one link (the rows of linearize's C)
OUTPUT_NAMES = ("theta", "y", "tip_deflection", "tip_x", "tip_y")
#: legacy PARAMS keys that belong to the link (the rest belong to the arm)
_LINK_KEYS = ("length", "width", "height", "youngs_modulus", "density", "second_moment", "hub_inertia")
#: the legacy C functions whose signature differs from the unified one (renamed NAME_*_scalar)
C_RENAMED = ("f", "jacobian", "output", "tip_deflection", "kf_derivative", "kf_step", "kf_propagate")
#: attributes copied as they are
_KEEP = ("N_MODES", "N_STATES", "N_COORDS", "STATE_NAMES", "STATE_UNITS", "NATURAL_FREQUENCIES_HZ", "SOURCE_HASH",
         "MODE_FAMILY", "PARAMS_HASH", "constants", "EXACT_FREQUENCIES_HZ", "HAS_GRAVITY", "SYMMETRY", "FEATURES",
         "MASS_PIVOT_RTOL", "ModelValidityError", "Linearization", "mass_matrix", "stiffness", "coriolis_vector",
         "coriolis_matrix", "energy", "tip_position", "damping", "resolve_params", "PARAM_KINDS")


def is_scalar_input(module) -> bool:
    """Whether *module* is a single-link NumPy module with the scalar-torque API (no ``MODES_PER_LINK``; a
    module that is no model at all is left to :func:`flmgen.model.contract.check_module`)."""
    return not hasattr(module, "MODES_PER_LINK") and all(hasattr(module, a) for a in ("N_MODES", "PARAMS", "f"))


def adapt_module(module):
    """*module* with the unified API: itself when it has it, else a :class:`ScalarInputModule`."""
    return ScalarInputModule(module) if is_scalar_input(module) else module


def _scalar_u(u) -> float | np.ndarray:
    """The legacy torque argument for *u*: None -> 0, (1,) -> its value, (1, K) -> (K,)."""
    if u is None:
        return 0.0
    u = np.asarray(u, dtype=float)
    if u.ndim == 0:
        return float(u)
    if u.shape[0] != 1 or u.ndim > 2:
        raise ValueError(f"u must have shape (1,) or (1, K), got {u.shape}")
    return float(u[0]) if u.ndim == 1 else u[0]


def _column(b):
    """(NS[, K]) -> (NS, 1[, K])."""
    return np.asarray(b)[:, None]


def link_params(params: dict, n_modes: int) -> dict:
    """Legacy flat PARAMS with the unified ``"links"`` entry added (``({...},)``, the link's own keys); the flat
    keys stay, as the names of a parametric model's run-time parameters (``NAME_params``)."""
    link = {k: params[k] for k in _LINK_KEYS if k in params}
    link["modes"] = int(n_modes)
    if "damping_ratios" in params:
        link["modal_ratios"] = params["damping_ratios"]
    if "kelvin_voigt" in params:
        link["kelvin_voigt"] = params["kelvin_voigt"]
    return {**params, "links": (link,)}


class ScalarInputModule(SimpleNamespace):
    """A legacy single-link NumPy module behind the unified API (see the module docstring)."""

    def __init__(self, legacy):
        super().__init__(**{k: getattr(legacy, k) for k in _KEEP if hasattr(legacy, k)})
        n = int(legacy.N_MODES)
        self._legacy = legacy
        self.N_LINKS = 1
        self.N_INPUTS = 1
        self.MODES_PER_LINK = (n,)
        self.INPUT_NAMES = tuple(getattr(legacy, "INPUT_NAMES", ("tau",)))
        self.JOINT_STATES = (0,)
        self.LINK_MODE_STATES = (tuple(2 + 2 * i for i in range(n)),)
        self.OUTPUT_NAMES = OUTPUT_NAMES
        self.PARAMS = link_params(dict(legacy.PARAMS), n)
        if hasattr(legacy, "MODE_SHAPES"):
            self.LINK_MODE_SHAPES = (tuple(legacy.MODE_SHAPES),)
        if hasattr(legacy, "jacobian"):
            self.jacobian = self._jacobian

    def f(self, x, u=None):
        return self._legacy.f(x, _scalar_u(u))

    def g(self, x):
        return _column(self._legacy.g(x))

    def sdc(self, x, alpha=1.0):
        a, b = self._legacy.sdc(x, alpha)
        return a, _column(b)

    def sdc_about(self, x, x_eq, alpha=1.0):
        if not hasattr(self._legacy, "sdc_about"):
            return self.sdc(x, alpha)
        a, b = self._legacy.sdc_about(x, x_eq, alpha)
        return a, _column(b)

    def _jacobian(self, x, u=None):
        a, b = self._legacy.jacobian(x, _scalar_u(u))
        return a, _column(b)

    def output(self, x):
        return np.asarray(self._legacy.output(x), dtype=float)[None]

    def tip_deflection(self, x):
        return np.asarray(self._legacy.tip_deflection(x), dtype=float)[None]

    def equilibrium(self, theta_ref):
        theta = np.asarray(theta_ref, dtype=float).reshape(-1)
        if theta.shape != (1,):
            raise ValueError(f"theta_ref must be one angle, got {theta_ref!r}")
        if not hasattr(self._legacy, "equilibrium"):
            x_eq = np.zeros(int(self._legacy.N_STATES))
            x_eq[0] = theta[0]
            return x_eq, np.zeros(1)
        x_eq, u_eq = self._legacy.equilibrium(float(theta[0]))
        return x_eq, np.array([float(u_eq)])

    def linearize(self, x0=None, u0=None):
        lin = self._legacy.linearize(x0, _scalar_u(u0))
        A, B = lin[0], np.asarray(lin[1]).reshape(-1, 1)
        C = np.vstack([np.asarray(lin[2], dtype=float), self._tip_rows(x0)])
        return self._legacy.Linearization(A, B, C, np.zeros((C.shape[0], 1)))

    def _tip_rows(self, x0) -> np.ndarray:
        """d(tip_x, tip_y)/dx at *x0*: ``p = Rot(theta) [L - u_f(delta), v(delta)]`` with v linear and the
        foreshortening ``u_f`` quadratic in delta (its derivative by central differences, exact for a quadratic)."""
        legacy = self._legacy
        ns = int(legacy.N_STATES)
        x0 = np.zeros(ns) if x0 is None else np.asarray(x0, dtype=float)
        p = np.asarray(legacy.tip_position(x0), dtype=float)
        c, s = np.cos(x0[0]), np.sin(x0[0])
        rows = np.zeros((2, ns))
        rows[:, 0] = (-p[1], p[0])
        dv = np.asarray(legacy.tip_deflection(np.eye(ns)), dtype=float)
        fore = bool(getattr(legacy, "FEATURES", {}).get("foreshortening"))
        for i in self.LINK_MODE_STATES[0]:
            du = 0.0
            if fore:
                h = np.zeros(ns)
                h[i] = 1e-3
                ax = [float(np.dot((c, s), legacy.tip_position(x0 + sgn * h))) for sgn in (1.0, -1.0)]
                du = -(ax[0] - ax[1]) / 2e-3
            rows[:, i] = (c * -du - s * dv[i], s * -du + c * dv[i])
        return rows

    def mode_shapes(self, s, deriv=0, link=1):
        if link != 1:
            raise ValueError(f"link must be 1 (the model has one link), got {link!r}")
        return self._legacy.mode_shapes(s, deriv)

    def deflection(self, x, s, link=1):
        if link != 1:
            raise ValueError(f"link must be 1 (the model has one link), got {link!r}")
        return self._legacy.deflection(x, s)


# --- the C side --------------------------------------------------------------------------------------------

def c_is_scalar_input(folder: Path) -> bool:
    """Whether the C model in *folder* has the scalar-torque API (its ``model.json`` has no ``n_inputs``)."""
    path = Path(folder) / "model.json"
    try:
        desc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ModelError(f"cannot read {path}: {exc}") from None
    return "n_inputs" not in desc


def c_build(folder: Path, name: str, sources: list, flags: tuple, include_dirs: list, *,
            functions: bool = False, with_step: bool = False) -> tuple[list, tuple, list]:
    """``(sources, flags, include_dirs)`` of a build of the model *name* in *folder*, with the shim of the
    module docstring added for a scalar-torque model (unchanged otherwise): ``NAME_f``; with *functions*
    also ``NAME_g``, ``NAME_jacobian``, ``NAME_output`` and ``NAME_tip_deflection``; with *with_step* (the
    build includes ``NAME_sdre.c``) the filter steps."""
    if not c_is_scalar_input(folder):
        return list(sources), tuple(flags), list(include_dirs)
    csrc = Path(str(resources.files("flmgen.csrc")))
    parametric = "parametric" in json.loads((Path(folder) / "model.json").read_text())
    renames = tuple(f"-D{name}_{fn}(...)={name}_{fn}_scalar(__VA_ARGS__)" for fn in C_RENAMED)
    extra = (f"-DSI_PREFIX={name}", f'-DSI_MODEL_H="{name}.h"', *renames, *(("-DSI_FUNCTIONS",) if functions else ()),
             *((f'-DSI_SDRE_H="{name}_sdre.h"', "-DSI_STEP") if with_step else ()),
             *(("-DSI_PARAMETRIC",) if parametric else ()), "-include", str(csrc / "scalar_input.h"))
    return [*sources, csrc / "scalar_input.c"], (*flags, *extra), [*include_dirs, Path(folder), csrc]
