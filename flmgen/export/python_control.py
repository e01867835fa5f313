"""The generated dynamics in other tools: python-control state-space models.

``statespace(model, x0=None, u0=None, outputs=None)`` linearises a model
(:meth:`flmgen.model.loader.Model.linearize`, the emitted Jacobians) about a state and
input and returns a ``control.StateSpace`` with named states (``STATE_NAMES``),
the inputs ``INPUT_NAMES`` (``tau``; ``tau1..tauN``, the joint torques, N m) and the requested outputs.
python-control is an optional dependency (``pip install flmgen[control]``); it is imported only here.

Outputs: the rows of the model's ``linearize`` C, ``OUTPUT_NAMES`` (the default, every row: one link
``theta, y, tip_deflection, tip_x, tip_y``; several ``theta1.., y1.., tip_deflection1.., tip_x,
tip_y``; y_i = alpha_i + v_i(L_i)/L_i, rad, paper eq. (9), v_i(L_i) m, the tip position m), and any
state by name (e.g. ``delta1``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flmgen.errors import FlmgenError, ParameterError


def _u0(model, u0) -> np.ndarray:
    """*u0* as (NU,): None is zero torques, a number every joint's."""
    nu = model.n_inputs
    u = np.zeros(nu) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
    if u.size == 1:
        u = np.full(nu, float(u[0]))
    if u.shape != (nu,) or not np.all(np.isfinite(u)):
        raise ParameterError(f"u0 must be {nu} finite torque(s) ({', '.join(model.input_names)}), got {u0!r}")
    return u


def linear_model(model, x0: np.ndarray | None = None, u0=None,
                 outputs: Sequence[str] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A (ns, ns), B (ns, nu), C (p, ns), D (p, nu))`` of the model linearised at ``(x0, u0)``.

    *u0*: None (zero torques), a number (every joint's) or ``N_INPUTS`` torques; *outputs*: names of
    ``OUTPUT_NAMES`` rows or states (None: every ``OUTPUT_NAMES`` row).

    Raises
    ------
    ParameterError
        An unknown output, or a non-finite or wrongly shaped linearisation point.
    """
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (model.n_states,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0 must be a finite state of shape ({model.n_states},), got {x0!r}")
    u = _u0(model, u0)
    own, states = list(model.output_names), list(model.state_names)
    outputs = tuple(own if outputs is None else outputs)
    for name in outputs:
        if name not in own and name not in states:
            raise ParameterError(f"unknown output {name!r}; use {', '.join(own)} or a state name ({', '.join(states)})")
    lin = model.linearize(x0, u)
    A = np.asarray(lin.A, dtype=float)
    B = np.asarray(lin.B, dtype=float).reshape(model.n_states, -1)
    lc, ld, eye = np.asarray(lin.C, dtype=float), np.asarray(lin.D, dtype=float), np.eye(model.n_states)
    C = np.array([lc[own.index(n)] if n in own else eye[states.index(n)] for n in outputs]).reshape(-1, model.n_states)
    D = np.array([ld[own.index(n)] if n in own else np.zeros(B.shape[1]) for n in outputs]).reshape(-1, B.shape[1])
    return A, B, C, D


def statespace(model, x0: np.ndarray | None = None, u0=None, outputs: Sequence[str] | None = None):
    """A ``control.StateSpace`` of *model* linearised at ``(x0, u0)`` (default: the origin, zero torques).

    States are named as ``model.state_names``, the inputs ``INPUT_NAMES`` and the outputs as requested
    (default ``OUTPUT_NAMES``; see the module docstring).

    Raises
    ------
    FlmgenError
        python-control is not installed (``pip install flmgen[control]``).
    ParameterError
        An unknown output, or a non-finite or wrongly shaped linearisation point.
    """
    try:
        import control
    except ImportError:
        raise FlmgenError("python-control is not installed: pip install 'flmgen[control]' "
                          "(or pip install control)") from None
    A, B, C, D = linear_model(model, x0, u0, outputs)
    labels = list(model.output_names) if outputs is None else list(outputs)
    return control.ss(A, B, C, D, states=list(model.state_names), inputs=list(model.input_names), outputs=labels,
                      name=model.name)
