"""A parametric model's NumPy module bound to one set of run-time parameters.

A parametric module (``flmgen derive --parametric``) takes ``params`` in every function; :func:`bind`
returns a module-like object following :mod:`flmgen.model.contract` whose functions run at one parameter
set, with ``PARAMS``, ``LINK_MODE_SHAPES`` and ``NATURAL_FREQUENCIES_HZ`` at those values and
``PARAM_VALUES`` the parameters themselves (what the compiled step of :mod:`flmgen.sim.compiled_loop`
takes). ``load_model(..., params=...)`` (:mod:`flmgen.model.loader`), the C backend at other values
(:mod:`flmgen.model.compiled`) and the sweeps' loop (:mod:`flmgen.sim.parametric_loop`) use it.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np

from flmgen.model.contract import CONSTANTS, FUNCTIONS, GENERATED_EXTRAS

#: functions of the parametric NumPy module bound to one parameter set
BOUND_FUNCTIONS = tuple(dict.fromkeys((*FUNCTIONS, "jacobian", "tip_position", "damping", "mode_shapes", "deflection")))


def bind(module, params: dict) -> SimpleNamespace:
    """*module* (a parametric NumPy module) at the run-time parameters *params* (keys of its
    ``PARAM_DEFAULTS``, as :func:`resolve_params` returns them), a module-like object of the contract."""
    ns = SimpleNamespace()
    for item in (*CONSTANTS, *GENERATED_EXTRAS, "ModelValidityError", "ROTOR_STATES"):
        if hasattr(module, item) and item not in BOUND_FUNCTIONS:
            setattr(ns, item, getattr(module, item))
    for fn in BOUND_FUNCTIONS:
        setattr(ns, fn, functools.partial(getattr(module, fn), params=params))
    ns.PARAMS = module.params_at(params)
    ns.PARAM_VALUES = dict(params)  # the run-time parameters (keys of PARAM_DEFAULTS) the compiled step takes
    ns.LINK_MODE_SHAPES = tuple(module.link_shapes(i + 1, params)[0] for i in range(int(module.N_LINKS)))
    ns.NATURAL_FREQUENCIES_HZ = natural_frequencies_hz(ns)
    return ns


def natural_frequencies_hz(bound) -> tuple[float, ...]:
    """Flexible natural frequencies (Hz) of a bound model linearised at rest (hanging, with gravity), as the
    derivation's ``NATURAL_FREQUENCIES_HZ`` (``derive/description/build.py``, ``rest_frequencies_hz``).

    The undamped frequencies ``sqrt(eig(M0^-1 K_eff))`` at the equilibrium of zero joint angles, where
    ``-M0^-1 K_eff`` is the Jacobian of the accelerations by the coordinates there (``K_eff = K + dF/dq``
    with gravity, ``K`` without); the N_INPUTS lowest (the free joints' modes: 0 Hz with free joints, the
    pendulum modes with gravity) are left out, so N_MODES remain, and one more per elastic joint (its
    rotor on the spring). NaN where a mode is missing.
    """
    nj = int(bound.N_INPUTS)
    n = int(bound.N_MODES) + len(getattr(bound, "ROTOR_STATES", ()))
    x_eq, u_eq = bound.equilibrium(np.zeros(nj))
    A = np.asarray(bound.linearize(x_eq, u_eq)[0], dtype=float)
    w2 = np.sort(np.linalg.eigvals(-A[1::2, ::2]).real)[nj:]  # x interleaves q and q_dot
    out = [float(np.sqrt(max(v, 0.0)) / (2 * np.pi)) for v in w2[:n]]
    return tuple(out + [math.nan] * (n - len(out)))
