"""The generated dynamics in other tools: python-control state-space models.

``statespace(model, x0=None, u0=0.0, outputs=...)`` linearises a model
(:meth:`flmgen.model.Model.linearize`, the emitted Jacobians) about a state and
input and returns a ``control.StateSpace`` with named states (``STATE_NAMES``),
the input ``tau`` and the requested outputs. python-control is an optional
dependency (``pip install flmgen[control]``); it is imported only here.

Outputs (all linear maps of the state, read off the model at unit states, so
they are exact for the model's output functions, which are linear):

``theta``          the hub angle (rad);
``output``         the normalised tip output y = theta + v(L)/L (rad), paper eq. (9);
``tip_deflection`` v(L) in the hub frame (m);
``delta<i>``       every modal coordinate (m), e.g. ``delta1``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flmgen.errors import FlmgenError, ParameterError

DEFAULT_OUTPUTS = ("theta", "output", "tip_deflection")


def output_matrix(model, outputs: Sequence[str] = DEFAULT_OUTPUTS) -> np.ndarray:
    """``C`` (len(outputs), n_states) of the named outputs (see the module docstring)."""
    ns = model.n_states
    names = list(model.state_names)
    eye = np.eye(ns)
    rows = []
    for name in outputs:
        if name == "output":
            rows.append(np.asarray(model.output(eye), dtype=float).reshape(ns))
        elif name == "tip_deflection":
            rows.append(np.asarray(model.tip_deflection(eye), dtype=float).reshape(ns))
        elif name in names:
            rows.append(eye[names.index(name)])
        else:
            raise ParameterError(f"unknown output {name!r}; use output, tip_deflection or a state name "
                                 f"({', '.join(names)})")
    return np.array(rows).reshape(len(rows), ns)


def linear_model(model, x0: np.ndarray | None = None, u0: float = 0.0,
                 outputs: Sequence[str] = DEFAULT_OUTPUTS) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A (ns, ns), B (ns, 1), C (p, ns), D (p, 1))`` of the model linearised at ``(x0, u0)``."""
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (model.n_states,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"x0 must be a finite state of shape ({model.n_states},), got {x0!r}")
    if not np.isfinite(u0):
        raise ParameterError(f"u0 must be finite, got {u0!r}")
    lin = model.linearize(x0, float(u0))
    A = np.asarray(lin.A, dtype=float)
    B = np.asarray(lin.B, dtype=float).reshape(model.n_states, -1)
    if tuple(outputs) == model.output_names:  # the module's own C, D (issue 12)
        return A, B, np.asarray(lin.C, dtype=float), np.asarray(lin.D, dtype=float)
    C = output_matrix(model, outputs)
    return A, B, C, np.zeros((C.shape[0], B.shape[1]))


def statespace(model, x0: np.ndarray | None = None, u0: float = 0.0, outputs: Sequence[str] = DEFAULT_OUTPUTS):
    """A ``control.StateSpace`` of *model* linearised at ``(x0, u0)`` (default: the origin).

    States are named as ``model.state_names``, the input ``tau`` (N m) and the
    outputs as requested.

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
    return control.ss(A, B, C, D, states=list(model.state_names), inputs=["tau"], outputs=list(outputs),
                      name=model.name)
