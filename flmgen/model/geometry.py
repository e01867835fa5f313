"""Where the arm is: the inertial polylines of the deformed links for one state.

Every drawing of the arm (``flmgen animate``, figures) goes through :func:`arm_geometry`, for every
model: absolute frame angles ``alpha_1 = theta_1``, ``alpha_i = alpha_{i-1} + v'_{i-1}(L_{i-1}) +
theta_i`` (a locked joint's theta_i its angle); link i's root ``P_1 = 0``,
``P_{i+1} = P_i + Rot(alpha_i) [r0_i + L_i, v_i(L_i)]``; a point of link i at
``P_i + Rot(alpha_i) [r0_i + s, v_i(s)]``, ``0 <= s <= L_i`` (r0_i the hub radius), with ``v_i(s) = sum_k phi_ik(s)
delta_ik`` (``mode_shapes(s, deriv, link)``). One link: a beam point at ``Rot(theta) [s, v(s)]``.
The exaggeration multiplies every modal coordinate ``delta_ik`` by ``K``, so the drawn arm is the
arm's own kinematics at ``K delta`` (each link's deflection and the tip slopes that turn the links
after it are scaled alike; ``K = 1`` is the true arm, whose last point is ``tip_position(x)``).

A model module may also define ``arm_geometry(x, n_points, exaggerate)`` returning a mapping with the
keys ``links`` (list of ``(n_points, 2)`` arrays, m), ``hub`` ``(2,)``, ``joints`` ``(n_joints, 2)`` and
optionally ``payload`` ``(2,)``; :func:`arm_geometry` then uses it as is.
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
    angles : ndarray (n_links,) or None
        The drawn links' absolute frame angles ``alpha_i`` (rad) (None from a module's own geometry).
    """

    links: list
    hub: np.ndarray
    joints: np.ndarray
    payload: np.ndarray | None
    angles: np.ndarray | None = None

    @property
    def tip(self) -> np.ndarray:
        """The end point of the last link, (2,) m."""
        return self.links[-1][-1]


def require_drawable(model) -> None:
    """Raise :class:`ModelError` unless *model* carries mode shapes for its flexible links (or its own geometry).

    The paper's printed model (``paper``) has only the printed tip coefficients, no shapes along the beam,
    so it cannot be drawn.
    """
    module = model.module
    if hasattr(module, "arm_geometry") or hasattr(module, "mode_shapes") or model.n_modes == 0:
        return
    raise ModelError(
        f"model {model.name!r} has no mode shapes (mode_shapes(s, deriv, link)), so its links cannot be drawn"
        + (" (the paper prints only the tip coefficients)" if model.name == "paper" else "")
        + "; use a derived model such as flm2 or flm2_hub (--model)"
    )


def _rotate(theta: float, pts: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack((c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]))


def _stations(n_points: int, length: float) -> np.ndarray:
    if int(n_points) != n_points or n_points < 2:
        raise ParameterError(f"points per link (--points) must be an integer >= 2, got {n_points}")
    return np.linspace(0.0, float(length), int(n_points))


def _links_geometry(model, x: np.ndarray, n_points: int, exaggerate: float) -> ArmGeometry:
    """Forward kinematics of *model* at state *x* with ``delta -> exaggerate * delta`` (module docstring)."""
    module = model.module
    lay = model.layout
    root = np.zeros(2)
    alpha = 0.0
    slope_prev = 0.0
    links, joints, angles = [], [], []
    thetas = lay.joint_angles(x)
    for i, length in enumerate(lay.link_lengths):
        s = _stations(n_points, length)
        idx = list(lay.link_mode_states[i])
        delta = exaggerate * x[idx]
        if idx:
            v = np.tensordot(delta, np.asarray(module.mode_shapes(s, 0, i + 1), dtype=float), axes=(0, 0))
            slope = float(np.tensordot(delta, np.asarray(module.mode_shapes(np.array([length]), 1, i + 1),
                                                         dtype=float), axes=(0, 0))[0])
        else:  # a rigid link
            v, slope = np.zeros_like(s), 0.0
        alpha = alpha + slope_prev + float(thetas[i])
        pts = root + _rotate(alpha, np.column_stack((lay.radius(i) + s, v)))
        angles.append(alpha)
        if i > 0:
            joints.append(root.copy())
        links.append(pts)
        root, slope_prev = pts[-1].copy(), slope
    has_payload = any(float(model.params.get(k, 0.0) or 0.0) > 0.0 for k in PAYLOAD_PARAMS)
    return ArmGeometry(links=links, hub=np.zeros(2), joints=np.array(joints, dtype=float).reshape(-1, 2),
                       payload=links[-1][-1].copy() if has_payload else None, angles=np.array(angles))


def rigid_chain(model, angles) -> np.ndarray:
    """Joint and tip positions of the undeformed arm at the free joint angles *angles* (rad, locked joints at
    their angles), ``(n_links + 1, 2)`` m.

    ``alpha_i = theta_1 + ... + theta_i``, ``P_{i+1} = P_i + (r0_i + L_i) [cos alpha_i, sin alpha_i]``,
    ``P_1 = 0`` (one link: ``[[0, 0], L [cos theta, sin theta]]``).
    """
    lay = model.layout
    free = np.broadcast_to(np.asarray(angles, dtype=float), (lay.n_inputs,))
    x = np.zeros(lay.n_states)
    x[list(lay.joint_states)] = free
    alpha = np.cumsum(lay.joint_angles(x))
    reach = np.array(lay.link_lengths) + np.array([lay.radius(i) for i in range(lay.n_links)])
    steps = np.column_stack((reach * np.cos(alpha), reach * np.sin(alpha)))
    return np.vstack((np.zeros(2), np.cumsum(steps, axis=0)))


def arm_geometry(model, x, n_points: int = 101, exaggerate: float = 1.0) -> ArmGeometry:
    """The arm at state *x*: polylines of the links, hub, joints and payload.

    Parameters
    ----------
    model : flmgen.model.loader.Model
        A model with mode shapes (``module.mode_shapes``) or its own ``module.arm_geometry``.
    x : array_like, (n_states,)
        One state, in the model's ``STATE_NAMES`` order (rad, rad/s, m, m/s).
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
    return _links_geometry(model, x, n_points, float(exaggerate))


def arm_polylines(model, x, n_points: int = 101, exaggerate: float = 1.0) -> list:
    """The links' inertial polylines at state *x*: a list of ``(n_points, 2)`` arrays (m).

    Shorthand for ``arm_geometry(model, x, n_points, exaggerate).links``.
    """
    return arm_geometry(model, x, n_points, exaggerate).links
