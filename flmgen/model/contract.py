"""The model-module contract, written once.

Every model the runtime uses -- a generated NumPy module ``NAME.py``, the compiled backend
:class:`flmgen.model.compiled.CompiledModel` and a preset such as the paper's printed model
:mod:`flmgen.paper.model` -- provides what :class:`ModelModule` lists. The templates emit exactly
this, :func:`check_module` checks it when a model is loaded, and the tests check every backend and
the paper preset against it.

An arm of ``N_LINKS`` links with one joint torque per link: state ``x = [theta_1, theta_1_dot, ...,
delta_1_1, delta_1_1_dot, ...]`` (rad, rad/s, m, m/s; ``JOINT_STATES``, ``LINK_MODE_STATES``), input
``u`` of shape (N_INPUTS,) (N m; a Python number is accepted where N_INPUTS = 1). Every function
takes one state ``(N_STATES,)`` or a batch ``(N_STATES, K)``, vectorised over the trailing axis.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from flmgen.errors import ModelError

#: Status codes of the C model functions that solve with M(q) (``NAME_MODEL_*`` in NAME.h): (code, name, meaning).
MODEL_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "the outputs are written"),
    (1, "MASS_NOT_PD", "M(q) is not positive definite at this state (the pivot test below fails): the state left "
        "the model's validity region"),
    (2, "NAN_INPUT", "a non-finite input (x, u, alpha or x_eq)"),
    (3, "NONFINITE_RESULT", "an output overflowed"),
)
#: Status codes of the embedded steps (``NAME_STEP_*`` in NAME_sdre.h): (code, name, meaning).
STEP_STATUS: tuple[tuple[int, str, str], ...] = (
    (0, "OK", "gain solved at this state (possibly by the retry hook or a regularised Q; counted)"),
    (1, "HELD", "the CARE failed; the last accepted gain was used"),
    (2, "INITIAL", "the CARE failed at the first step; the origin linearisation's gain was used (then held)"),
    (3, "NO_GAIN", "the CARE failed, no gain exists (origin CARE failed too): u = 0 / xhat_dot = 0"),
    (4, "FAILED", "the CARE failed and cfg->fallback is NONE: u = 0 / xhat_dot = 0"),
    (5, "NAN_INPUT", "a non-finite x, x_ref, xhat, u or y[0..p-1]: safe values written"),
    (6, "BAD_CONFIG", "a config field out of range (see the structs): safe values written"),
    (7, "BAD_ARGUMENT", "dt not finite and > 0: safe values written"),
    (8, "NULL_ARGUMENT", "a NULL pointer: outputs written only where not NULL"),
    (9, "UNINITIALISED", "workspace not initialised by _sdre_init / _kf_init: safe values written"),
    (10, "NONFINITE_RESULT", "the computed output overflowed: safe value written"),
    (11, "MASS_NOT_PD", "a model call of the step (NAME_sdc / NAME_sdc_about at x or xhat, NAME_f in the filter's "
         "RK4 stages, NAME_linearize at the equilibrium) reported M(q) not positive definite (MODEL_MASS_NOT_PD "
         "of NAME.h): the state left the model's validity region; safe values written"),
)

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
    "N_LINKS": int,
    "N_INPUTS": int,
    "N_MODES": int,
    "N_STATES": int,
    "N_COORDS": int,
    "MODES_PER_LINK": tuple,
    "STATE_NAMES": tuple,
    "STATE_UNITS": tuple,
    "INPUT_NAMES": tuple,
    "OUTPUT_NAMES": tuple,
    "JOINT_STATES": tuple,
    "LINK_MODE_STATES": tuple,
    "PARAMS": dict,
    "NATURAL_FREQUENCIES_HZ": tuple,
    "SOURCE_HASH": str,
    "MODE_FAMILY": str,
}

#: Functions every model module defines (see :class:`ModelModule`).
FUNCTIONS: tuple[str, ...] = (
    "f", "g", "sdc", "mass_matrix", "stiffness", "coriolis_vector", "coriolis_matrix",
    "output", "tip_deflection", "energy", "linearize", "equilibrium", "sdc_about",
)

#: What generated modules add (a preset may lack them): ``PARAMS_HASH``, ``EXACT_FREQUENCIES_HZ``,
#: ``HAS_GRAVITY``, ``SYMMETRY`` ("rotation" or "none"), ``FEATURES`` (dict), ``LINK_MODE_SHAPES``,
#: ``jacobian(x, u) -> (df/dx, df/du (N_STATES, N_INPUTS))`` (and with it ``linearize`` at any
#: state and input), ``tip_position(x) -> (2[, K])``, ``damping() -> D (N_COORDS, N_COORDS)``,
#: ``mode_shapes(s, deriv=0, link=1)``, ``deflection(x, s, link=1)`` and ``Linearization``.
GENERATED_EXTRAS: tuple[str, ...] = (
    "PARAMS_HASH", "EXACT_FREQUENCIES_HZ", "HAS_GRAVITY", "SYMMETRY", "FEATURES", "LINK_MODE_SHAPES",
    "MASS_PIVOT_RTOL", "jacobian", "tip_position", "damping", "mode_shapes", "deflection", "Linearization",
)


@runtime_checkable
class ModelModule(Protocol):
    """What a model module provides (shapes for one state; batches add a trailing K axis)."""

    N_LINKS: int  #: number of links NL
    N_INPUTS: int  #: number of joint torques NU (one per free joint; 0 with every joint locked)
    N_MODES: int  #: number of assumed modes, every link's
    N_STATES: int  #: 2 N_MODES + 2 N_INPUTS
    N_COORDS: int  #: N_MODES + N_INPUTS (the free joints and the modal coordinates)
    MODES_PER_LINK: tuple  #: modes of each link
    STATE_NAMES: tuple  #: ("theta", "theta_dot", "delta1", "delta1_dot", ...) for one link
    STATE_UNITS: tuple  #: ("rad", "rad/s", "m", "m/s", ...)
    INPUT_NAMES: tuple  #: ("tau",) for one link, ("tau1", ..., "tauN") for several
    OUTPUT_NAMES: tuple  #: the rows of linearize's C: theta.., y.., tip_deflection.., tip_x, tip_y
    JOINT_STATES: tuple  #: index of each joint angle in x
    LINK_MODE_STATES: tuple  #: per link, the indices of its modal displacements in x
    PARAMS: dict  #: physical parameters (SI), the links under "links"
    NATURAL_FREQUENCIES_HZ: tuple  #: flexible frequencies of the model linearised at rest (Hz)
    SOURCE_HASH: str  #: hash of what the model was made from
    MODE_FAMILY: str  #: "clamped-free", "hub-exact" or "paper-printed"

    def f(self, x: Any, u: Any = None) -> Any:
        """``f(x) + g(x) u``, (N_STATES,)."""

    def g(self, x: Any) -> Any:
        """Input matrix ``g(x)``, (N_STATES, N_INPUTS)."""

    def sdc(self, x: Any, alpha: float = 1.0) -> tuple:
        """``(A (N_STATES, N_STATES), B (N_STATES, N_INPUTS))`` with ``A x + B u == f(x, u)`` exactly."""

    def mass_matrix(self, q: Any) -> Any:
        """``M(q)``, (N_COORDS, N_COORDS), symmetric positive definite."""

    def stiffness(self) -> Any:
        """``K``, (N_COORDS, N_COORDS)."""

    def coriolis_vector(self, x: Any) -> Any:
        """``h(q, q')``, (N_COORDS,)."""

    def coriolis_matrix(self, x: Any) -> Any:
        """``C(q, q')`` with ``C q' = h``, (N_COORDS, N_COORDS)."""

    def output(self, x: Any) -> Any:
        """``y_i = alpha_i + v_i(L_i)/L_i`` (rad), (N_LINKS,)."""

    def tip_deflection(self, x: Any) -> Any:
        """``v_i(L_i)`` in the link frames (m), (N_LINKS,)."""

    def energy(self, x: Any) -> Any:
        """``T + V`` (J)."""

    def linearize(self, x0: Any = None, u0: Any = None) -> tuple:
        """``Linearization(A, B (N_STATES, N_INPUTS), C, D)`` at ``(x0, u0)`` (None: the origin, zero
        torques), the rows of C and D ``OUTPUT_NAMES``."""

    def equilibrium(self, theta_ref: Any) -> tuple:
        """``(x_eq (N_STATES,), u_eq (N_INPUTS,))`` at the free joints' angles *theta_ref* (N_INPUTS,)."""

    def sdc_about(self, x: Any, x_eq: Any, alpha: float = 1.0) -> tuple:
        """``(A, B)`` with ``f(x, u_eq + v) == A (x - x_eq) + B v``."""


def check_module(module: Any, name: str) -> None:
    """Raise :class:`ModelError` unless *module* follows :class:`ModelModule`.

    Checks presence, the constants' types and the dimensions' consistency
    (``N_STATES = 2 N_COORDS``, ``N_COORDS = N_MODES + N_INPUTS`` plus one per rotor angle of an elastic
    joint (``ROTOR_STATES`` where the model has any), ``N_INPUTS <= N_LINKS`` (locked joints have no
    coordinate), one name and one unit per state).
    """
    missing = [a for a in (*CONSTANTS, *FUNCTIONS) if not hasattr(module, a)]
    if missing:
        raise ModelError(f"model {name!r} lacks {', '.join(missing)} (not a flmgen model module?)")
    wrong = [a for a, t in CONSTANTS.items() if not isinstance(getattr(module, a), t)]
    wrong += [a for a in FUNCTIONS if not callable(getattr(module, a))]
    if wrong:
        raise ModelError(f"model {name!r} has attributes of the wrong type: {', '.join(wrong)}")
    n, ns, nq, nl = int(module.N_MODES), int(module.N_STATES), int(module.N_COORDS), int(module.N_LINKS)
    nj = int(module.N_INPUTS)   # the free joints (N_LINKS unless a joint is locked)
    nr = len(getattr(module, "ROTOR_STATES", ()))
    if (ns != 2 * n + 2 * nj + 2 * nr or nq != n + nj + nr or nj > nl or len(module.STATE_NAMES) != ns
            or len(module.STATE_UNITS) != ns
            or sum(module.MODES_PER_LINK) != n or len(module.MODES_PER_LINK) != nl):
        raise ModelError(
            f"model {name!r} is inconsistent: N_LINKS={nl}, N_MODES={n}, MODES_PER_LINK={module.MODES_PER_LINK}, "
            f"N_STATES={ns}, N_COORDS={nq}, {len(module.STATE_NAMES)} state names, {len(module.STATE_UNITS)} units"
        )
