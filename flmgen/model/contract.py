"""The model-module contract, written once.

Every model the runtime uses -- a generated NumPy module ``NAME.py``, the
compiled backend :class:`flmgen.model.compiled.CModule` and the paper's printed model
:mod:`flmgen.paper.model` -- provides what :class:`ModelModule` lists. The
templates emit exactly this, :func:`check_module` checks it when a model is
loaded, and the tests check every backend and the paper preset against it.

State ``x = [theta, theta_dot, delta_1, delta_1_dot, ...]`` (rad, rad/s, m,
m/s), coordinates ``q = [theta, delta_1, ...]``, input ``u`` = hub torque
(N m). Every function takes one state ``(N_STATES,)`` or a batch
``(N_STATES, K)``, vectorised over the trailing axis.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from flmgen.errors import ModelError

#: Relative pivot tolerance of every factorisation of the mass matrix M(q) (the NumPy modules'
#: ``MASS_PIVOT_RTOL``, the C models' ``NAME_MASS_PIVOT_RTOL``, written from this value). M(q) is
#: accepted when every pivot ``d_j = M_jj - sum_{k<j} L_jk^2`` of its Cholesky factorisation (before
#: the square root, j in the order of q) is finite and ``d_j > MASS_PIVOT_RTOL * M_jj``. With
#: ``C = D^-1/2 M D^-1/2`` (D = diag M), ``d_j / M_jj = 1 / (C_{1:j,1:j}^-1)_jj`` lies between
#: ``lambda_min(C)`` and 1, so every M with ``cond(C) < 1e10`` passes and every rejected M has
#: ``cond(C) >= 1e10`` (a solve with it keeps fewer than 6 of the 16 digits); the rounding of the pivots,
#: about ``n eps M_jj`` (< 3e-15 M_jj for n <= 13), is five orders below the threshold, so the verdict
#: does not depend on the platform. Outside, the state has left the model's validity region
#: (:class:`flmgen.errors.ModelValidityError`).
MASS_PIVOT_RTOL = 1e-10

#: Constants every model module defines, with their types.
CONSTANTS: dict[str, type] = {
    "N_MODES": int,
    "N_STATES": int,
    "N_COORDS": int,
    "STATE_NAMES": tuple,
    "STATE_UNITS": tuple,
    "PARAMS": dict,
    "NATURAL_FREQUENCIES_HZ": tuple,
    "SOURCE_HASH": str,
    "MODE_FAMILY": str,
}

#: Functions every model module defines (see :class:`ModelModule`).
FUNCTIONS: tuple[str, ...] = (
    "f", "g", "sdc", "mass_matrix", "stiffness", "coriolis_vector", "coriolis_matrix",
    "output", "tip_deflection", "energy", "linearize",
)

#: What generated modules add (the paper's printed model has no mode shapes). Since issue 10:
#: ``N_INPUTS`` (1), ``HAS_GRAVITY``, ``SYMMETRY`` ("rotation" or "none"), ``FEATURES`` (dict),
#: ``jacobian(x, u=0.0) -> (df/dx, df/du)``, ``linearize(x0=None, u0=0.0)`` (the Jacobians at any
#: state and input), ``equilibrium(theta_ref) -> (x_eq, u_eq)``, ``sdc_about(x, x_eq, alpha=1.0)
#: -> (A, B)`` with ``f(x) + g(x)(u_eq + v) == A (x - x_eq) + B v``, ``tip_position(x) -> (2[, K])``
#: and ``damping() -> D (N_COORDS, N_COORDS)``. Since issues 11/12: ``N_LINKS``, ``INPUT_NAMES``,
#: ``JOINT_STATES``, ``LINK_MODE_STATES`` (so one runtime treats single links and chains alike) and
#: ``linearize(x0=None, u0=...) -> Linearization(A, B (N_STATES, N_INPUTS), C, D)`` with the rows
#: ``OUTPUT_NAMES`` of C and D (``output_matrix(x)`` gives C).
GENERATED_EXTRAS: tuple[str, ...] = (
    "PARAMS_HASH", "EXACT_FREQUENCIES_HZ", "MODE_SHAPES", "mode_shapes", "deflection",
    "N_INPUTS", "HAS_GRAVITY", "SYMMETRY", "FEATURES",
    "jacobian", "equilibrium", "sdc_about", "tip_position", "damping",
    "N_LINKS", "INPUT_NAMES", "JOINT_STATES", "LINK_MODE_STATES",
    "OUTPUT_NAMES", "Linearization", "output_matrix",
)

#: What a serial chain's module (issue 11) adds: u is a vector (N_INPUTS,) = the joint torques,
#: g(x) and B are (N_STATES, N_INPUTS), output / tip_deflection are (N_LINKS,), linearize returns
#: Linearization(A, B, C, D) with the rows OUTPUT_NAMES.
CHAIN_EXTRAS: tuple[str, ...] = (
    "MODES_PER_LINK", "LINK_MODE_SHAPES",
)

#: Generated extras that the compiled backend runs in C (the rest it binds from the NumPy module).
C_EXTRAS: tuple[str, ...] = ("jacobian", "equilibrium", "sdc_about", "tip_position", "damping")


@runtime_checkable
class ModelModule(Protocol):
    """What a model module provides (shapes for one state; batches add a trailing K axis)."""

    N_MODES: int  #: number of assumed modes N
    N_STATES: int  #: 2 N + 2
    N_COORDS: int  #: N + 1
    STATE_NAMES: tuple  #: ("theta", "theta_dot", "delta1", "delta1_dot", ...)
    STATE_UNITS: tuple  #: ("rad", "rad/s", "m", "m/s", ...)
    PARAMS: dict  #: physical parameters (SI)
    NATURAL_FREQUENCIES_HZ: tuple  #: flexible frequencies of the model linearised at rest (Hz)
    SOURCE_HASH: str  #: hash of what the model was made from
    MODE_FAMILY: str  #: "clamped-free", "hub-exact" or "paper-printed"

    def f(self, x: Any, u: Any = 0.0) -> Any:
        """``f(x) + g(x) u``, (N_STATES,) (paper eq. 11)."""

    def g(self, x: Any) -> Any:
        """Input vector ``g(x)``, (N_STATES,)."""

    def sdc(self, x: Any, alpha: float = 1.0) -> tuple:
        """``(A (N_STATES, N_STATES), B (N_STATES,))`` with ``A x + B u == f(x, u)`` exactly."""

    def mass_matrix(self, q: Any) -> Any:
        """``M(q)``, (N_COORDS, N_COORDS), symmetric positive definite."""

    def stiffness(self) -> Any:
        """``K``, (N_COORDS, N_COORDS)."""

    def coriolis_vector(self, x: Any) -> Any:
        """``h(q, q')``, (N_COORDS,)."""

    def coriolis_matrix(self, x: Any) -> Any:
        """``C(q, q')`` with ``C q' = h``, (N_COORDS, N_COORDS)."""

    def output(self, x: Any) -> Any:
        """``y = theta + v(L)/L`` (rad), paper eq. (9)."""

    def tip_deflection(self, x: Any) -> Any:
        """``v(L)`` in the hub frame (m)."""

    def energy(self, x: Any) -> Any:
        """``T + V`` (J)."""

    def linearize(self) -> tuple:
        """``(A0, B0)``, the Jacobians at the origin (generated modules: ``linearize(x0=None, u0=0.0)``,
        the Jacobians at any state and input)."""


def check_module(module: Any, name: str) -> None:
    """Raise :class:`ModelError` unless *module* follows :class:`ModelModule`.

    Checks presence, the constants' types and the dimensions' consistency
    (``N_STATES = 2 N_MODES + 2``, ``N_COORDS = N_MODES + 1``, one name and one
    unit per state).
    """
    missing = [a for a in (*CONSTANTS, *FUNCTIONS) if not hasattr(module, a)]
    if missing:
        raise ModelError(f"model {name!r} lacks {', '.join(missing)} (not a flmgen model module?)")
    wrong = [a for a, t in CONSTANTS.items() if not isinstance(getattr(module, a), t)]
    wrong += [a for a in FUNCTIONS if not callable(getattr(module, a))]
    if wrong:
        raise ModelError(f"model {name!r} has attributes of the wrong type: {', '.join(wrong)}")
    n, ns, nq = int(module.N_MODES), int(module.N_STATES), int(module.N_COORDS)
    nl = int(getattr(module, "N_LINKS", 1))  # a chain: one joint angle per link
    if ns != 2 * n + 2 * nl or nq != n + nl or len(module.STATE_NAMES) != ns or len(module.STATE_UNITS) != ns:
        raise ModelError(
            f"model {name!r} is inconsistent: N_MODES={n}, N_STATES={ns}, N_COORDS={nq}, "
            f"{len(module.STATE_NAMES)} state names, {len(module.STATE_UNITS)} units"
        )
