"""Where the arm is: the inertial polyline(s) of the deformed link(s) for one state.

Every drawing of the arm (``flmgen animate``, figures) goes through
:func:`arm_geometry`, so a model of a chain of links only has to provide its
own geometry to be drawn by the same code.

Kinematics (single link): a beam point at distance ``s`` from the hub axis,
``0 <= s <= L``, deflected by ``v(s)`` in the rotating hub frame
(``model.module.deflection(x, s)``), sits at ``Rot(theta) [s, v(s)]`` in the
inertial frame, the hub axis at the origin. With an exaggeration factor ``K``
the drawn point is ``Rot(theta) [s, K v(s)]`` (``K = 1`` is true scale).

Chains of links: a model module may define ``arm_geometry(x, n_points,
exaggerate)`` returning a mapping with the keys ``links`` (list of
``(n_points, 2)`` arrays, m), ``hub`` ``(2,)``, ``joints`` ``(n_joints, 2)``
and optionally ``payload`` ``(2,)``; :func:`arm_geometry` then uses it as is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flmgen.errors import ModelError, ParameterError

#: Parameters that, when present and positive, put a payload mass at the tip.
PAYLOAD_PARAMS = ("payload_mass", "tip_mass")


@dataclass(frozen=True)
class ArmGeometry:
    """The arm drawn at one state, inertial frame, metres.

    Attributes
    ----------
    links : list of ndarray
        One ``(n_points, 2)`` polyline per link, from its root to its tip.
    hub : ndarray, (2,)
        The hub axis.
    joints : ndarray, (n_joints, 2)
        Joints between links (empty, shape ``(0, 2)``, for one link).
    payload : ndarray (2,) or None
        The payload at the last tip, if the model has one.
    """

    links: list
    hub: np.ndarray
    joints: np.ndarray
    payload: np.ndarray | None

    @property
    def tip(self) -> np.ndarray:
        """The end point of the last link, (2,) m."""
        return self.links[-1][-1]


def require_drawable(model) -> None:
    """Raise :class:`ModelError` unless *model* carries mode shapes (or its own geometry).

    The paper's printed model (``paper``) has only the printed tip
    coefficients, no shapes along the beam, so it cannot be drawn.
    """
    module = model.module
    if hasattr(module, "arm_geometry"):
        return
    if not (hasattr(module, "deflection") and hasattr(module, "mode_shapes")):
        raise ModelError(
            f"model {model.name!r} has no mode shapes (deflection(x, s)), so the beam cannot be drawn"
            + (" (the paper prints only the tip coefficients)" if model.name == "paper" else "")
            + "; use a derived model such as flm2 or flm2_hub (--model)"
        )
    if "length" not in model.params:
        raise ModelError(f"model {model.name!r} has no 'length' parameter; cannot draw the beam")


def beam_stations(model, n_points: int) -> np.ndarray:
    """``n_points`` equally spaced stations ``s`` along the beam, 0..L (m), shape (n_points,)."""
    if int(n_points) != n_points or n_points < 2:
        raise ParameterError(f"points per link (--points) must be an integer >= 2, got {n_points}")
    return np.linspace(0.0, float(model.params["length"]), int(n_points))


def _rotate(theta: float, pts: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack((c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]))


def arm_geometry(model, x, n_points: int = 101, exaggerate: float = 1.0) -> ArmGeometry:
    """The arm at state *x*: polylines of the links, hub, joints and payload.

    Parameters
    ----------
    model : flmgen.model.Model
        A model with mode shapes (``module.deflection``) or its own ``module.arm_geometry``.
    x : array_like, (n_states,)
        One state, ``[theta, theta_dot, delta_1, delta_1_dot, ...]`` (rad, rad/s, m, m/s).
    n_points : int
        Stations per link (>= 2).
    exaggerate : float
        Factor applied to the elastic deflection (> 0; 1 = true scale).

    Returns
    -------
    ArmGeometry

    Raises
    ------
    ModelError
        The model cannot be drawn (see :func:`require_drawable`).
    ParameterError
        Bad *x*, *n_points* or *exaggerate*.
    """
    require_drawable(model)
    x = np.asarray(x, dtype=float)
    if x.shape != (model.n_states,):
        raise ParameterError(f"state must have shape ({model.n_states},), got {x.shape}")
    if not (np.isfinite(exaggerate) and exaggerate > 0):
        raise ParameterError(f"exaggeration must be a positive number, got {exaggerate}")
    module = model.module
    if hasattr(module, "arm_geometry"):
        g = module.arm_geometry(x, n_points, exaggerate)
        payload = g.get("payload")
        return ArmGeometry(
            links=[np.asarray(p, dtype=float) for p in g["links"]],
            hub=np.asarray(g["hub"], dtype=float),
            joints=np.asarray(g.get("joints", np.zeros((0, 2))), dtype=float).reshape(-1, 2),
            payload=None if payload is None else np.asarray(payload, dtype=float),
        )
    s = beam_stations(model, n_points)
    v = np.asarray(module.deflection(x, s), dtype=float)
    local = np.column_stack((s, exaggerate * v))
    beam = _rotate(float(x[0]), local)
    has_payload = any(float(model.params.get(k, 0.0) or 0.0) > 0.0 for k in PAYLOAD_PARAMS)
    return ArmGeometry(
        links=[beam],
        hub=np.zeros(2),
        joints=np.zeros((0, 2)),
        payload=beam[-1].copy() if has_payload else None,
    )


def arm_polylines(model, x, n_points: int = 101, exaggerate: float = 1.0) -> list:
    """The links' inertial polylines at state *x*: a list of ``(n_points, 2)`` arrays (m).

    Shorthand for ``arm_geometry(model, x, n_points, exaggerate).links``.
    """
    return arm_geometry(model, x, n_points, exaggerate).links
