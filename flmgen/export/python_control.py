"""The generated dynamics in other tools: python-control state-space models.

``statespace(model, x0=None, u0=0.0, outputs=...)`` linearises a model
(:meth:`flmgen.model.loader.Model.linearize`, the emitted Jacobians) about a state and
input and returns a ``control.StateSpace`` with named states (``STATE_NAMES``),
the input ``tau`` and the requested outputs. python-control is an optional
dependency (``pip install flmgen[control]``); it is imported only here.

Outputs (all linear maps of the state, read off the model at unit states, so
they are exact for the model's output functions, which are linear):

``theta``          the hub angle (rad);
``output``         the normalised tip output y = theta + v(L)/L (rad), paper eq. (9);
``tip_deflection`` v(L) in the hub frame (m);
``delta<i>``       every modal coordinate (m), e.g. ``delta1``.

A chain of links (``N_LINKS > 1``) has its own rows, ``OUTPUT_NAMES`` of its module
(``theta1..n``, ``y1..n``, ``tip_deflection1..n``, ``tip_x``, ``tip_y``; the default
there), any of them or a state name; its inputs are ``INPUT_NAMES`` (``tau1..n``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flmgen.errors import FlmgenError, ParameterError

DEFAULT_OUTPUTS = ("theta", "output", "tip_deflection")


def _input_names(model) -> list[str]:
    return list(getattr(model.module, "INPUT_NAMES", ("tau",)))


def _default_outputs(model, outputs):
    """The chain's own rows when the single-link default is asked of a chain."""
    if outputs is None or (tuple(outputs) == DEFAULT_OUTPUTS and model.n_links > 1):
        return tuple(model.output_names) if model.n_links > 1 else DEFAULT_OUTPUTS
    return tuple(outputs)


def _u0(model, u0) -> np.ndarray:
    nu = model.n_inputs
    u = np.zeros(nu) if u0 is None else np.asarray(u0, dtype=float).reshape(-1)
    if u.size == 1 and nu > 1:
        u = np.full(nu, float(u[0]))
    if u.shape != (nu,) or not np.all(np.isfinite(u)):
        raise ParameterError(f"u0 must be {nu} finite torque(s) ({', '.join(_input_names(model))}), got {u0!r}")
    return u


def output_matrix(model, outputs: Sequence[str] = DEFAULT_OUTPUTS) -> np.ndarray:
    """``C`` (len(outputs), n_states) of the named outputs (see the module docstring)."""
    ns = model.n_states
    names = list(model.state_names)
    eye = np.eye(ns)
    rows = []
    own = list(getattr(model, "output_names", ()) or ())
    lin_c = None
    for name in outputs:
        if model.n_links > 1 and name in own:  # a chain's own rows (linear maps, from its linearize)
            if lin_c is None:
                lin_c = np.asarray(model.linearize().C, dtype=float)
            rows.append(lin_c[own.index(name)])
        elif name == "output" and model.n_links == 1:
            rows.append(np.asarray(model.output(eye), dtype=float).reshape(ns))
        elif name == "tip_deflection" and model.n_links == 1:
            rows.append(np.asarray(model.tip_deflection(eye), dtype=float).reshape(ns))
        elif name in names:
            rows.append(eye[names.index(name)])
        else:
            choices = ", ".join(own) if model.n_links > 1 else "output, tip_deflection"
            raise ParameterError(f"unknown output {name!r}; use {choices} or a state name ({', '.join(names)})")
    return np.array(rows).reshape(len(rows), ns)


def linear_model(model, x0: np.ndarray | None = None, u0=0.0,
                 outputs: Sequence[str] = DEFAULT_OUTPUTS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A (ns, ns), B (ns, nu), C (p, ns), D (p, nu))`` of the model linearised at ``(x0, u0)``.

    *u0*: the torque (one input) or ``N_INPUTS`` torques (a scalar is used for every joint)."""
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (model.n_states,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0 must be a finite state of shape ({model.n_states},), got {x0!r}")
    u = _u0(model, u0)
    outputs = _default_outputs(model, outputs)
    lin = model.linearize(x0, float(u[0]) if model.n_inputs == 1 else u)
    A = np.asarray(lin.A, dtype=float)
    B = np.asarray(lin.B, dtype=float).reshape(model.n_states, -1)
    if tuple(outputs) == tuple(model.output_names):  # the module's own C, D (issue 12)
        return A, B, np.asarray(lin.C, dtype=float), np.asarray(lin.D, dtype=float)
    C = output_matrix(model, outputs)
    return A, B, C, np.zeros((C.shape[0], B.shape[1]))


def statespace(model, x0: np.ndarray | None = None, u0=0.0, outputs: Sequence[str] = DEFAULT_OUTPUTS):
    """A ``control.StateSpace`` of *model* linearised at ``(x0, u0)`` (default: the origin).

    States are named as ``model.state_names``, the inputs ``INPUT_NAMES`` (``tau``; a chain's
    ``tau1..n``, N m) and the outputs as requested (a chain's default: its ``OUTPUT_NAMES``).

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
    outputs = _default_outputs(model, outputs)
    A, B, C, D = linear_model(model, x0, u0, outputs)
    return control.ss(A, B, C, D, states=list(model.state_names), inputs=_input_names(model), outputs=list(outputs),
                      name=model.name)
