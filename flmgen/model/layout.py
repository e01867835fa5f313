"""Where the joints, the inputs and each link's modes sit in a model's state, computed once per model.

Every model is an arm of ``N_LINKS`` links with one joint torque per free joint (``N_INPUTS = N_LINKS``
unless a joint is locked, one input for one link) and the state ``[theta_1, theta_1_dot, ..., theta_n, theta_n_dot, delta_1_1,
delta_1_1_dot, ...]`` (one link: ``[theta, theta_dot, delta1, delta1_dot, ...]``). :func:`layout_of`
reads it from a model module (``N_INPUTS``, ``JOINT_STATES``, ``LINK_MODE_STATES``, ``PARAMS["links"]``,
``STATE_NAMES``, ``INPUT_NAMES``, ``OUTPUT_NAMES``) when :class:`flmgen.model.loader.Model` is built;
the runtime reads ``model.layout`` and nothing else.

The runtime's naming rules that depend on the number of inputs live here, and only here:
:func:`torque_columns` (the CSV torque columns ``u``, or ``u1..uNU``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flmgen.errors import ModelError


def torque_columns(n_inputs: int) -> tuple[str, ...]:
    """The CSV columns of *n_inputs* torques: ``("u",)`` for one input, ``("u1", ..., "uNU")`` for several."""
    if n_inputs == 1:
        return ("u",)
    return tuple(f"u{j + 1}" for j in range(n_inputs))


@dataclass(frozen=True)
class Layout:
    """Inputs, joints, links and names of a model's state.

    Parameters
    ----------
    n_inputs : int
        Number of inputs NU (joint torques, N m), one per joint.
    joint_states : tuple of int, length NU
        Index of each joint angle theta_i in x (its rate is the next index).
    link_mode_states : tuple of tuple of int, one per link
        Indices in x of each link's modal displacements delta_ik (the rate of each is the next index).
    link_lengths : tuple of float, one per link
        L_i (m).
    state_names, input_names, output_names : tuple of str
        ``STATE_NAMES`` (NS), ``INPUT_NAMES`` (NU) and ``OUTPUT_NAMES`` (the rows of ``linearize``'s C).
    locked_angles : tuple of (float or None), one per link
        The fixed angle of each locked joint (rad), None for a free one (empty: every joint free).
    hub_radii : tuple of float, one per link
        Each link's hub radius r0 (m; empty: all 0).
    rotor_states : tuple of int
        Index in x of each elastic joint's rotor angle theta_m (``ROTOR_STATES``; its rate is the next
        index); the input and the drive of that joint act on it.
    """

    n_inputs: int
    joint_states: tuple[int, ...]
    link_mode_states: tuple[tuple[int, ...], ...]
    link_lengths: tuple[float, ...]
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    locked_angles: tuple[float | None, ...] = ()
    hub_radii: tuple[float, ...] = ()
    rotor_states: tuple[int, ...] = ()

    def joint_angles(self, x: np.ndarray) -> np.ndarray:
        """theta_i of every joint (NL,) at the state *x* (NS,): the free joints' states, the locked angles."""
        free = iter(self.joint_states)
        locks = self.locked_angles or (None,) * self.n_links
        return np.array([float(x[next(free)]) if a is None else a for a in locks])

    def radius(self, link: int) -> float:
        """Hub radius of *link* (0-based), m."""
        return self.hub_radii[link] if self.hub_radii else 0.0

    @property
    def encoder_states(self) -> tuple[int, ...]:
        """The joint angle each free joint's encoder reads (NU,): the rotor angle of an elastic joint (the
        encoder sits on the motor side, ``theta_m``), else the joint angle."""
        rotors = dict(zip(self._elastic_joints, self.rotor_states))
        return tuple(rotors.get(j, i) for j, i in enumerate(self.joint_states))

    @property
    def _elastic_joints(self) -> tuple[int, ...]:
        """0-based free joints with a rotor angle: the rotor of the j-th free joint is state 2 j (the driven
        coordinates come first), its joint angle elsewhere."""
        return tuple(r // 2 for r in self.rotor_states)

    @property
    def n_links(self) -> int:
        """Number of links NL."""
        return len(self.link_mode_states)

    @property
    def n_states(self) -> int:
        """Number of states NS."""
        return len(self.state_names)

    @property
    def mode_states(self) -> tuple[int, ...]:
        """Every modal displacement's index, link by link."""
        return tuple(i for link in self.link_mode_states for i in link)

    @property
    def joint_rate_states(self) -> tuple[int, ...]:
        """Index of each joint rate theta_i_dot in x."""
        return tuple(i + 1 for i in self.joint_states)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The joint angles' state names (``theta``; ``theta1``, ``theta2``, ...)."""
        return tuple(self.state_names[i] for i in self.joint_states)

    @property
    def input_units(self) -> tuple[str, ...]:
        """The unit of each input: ``V`` for a motor's armature voltage (``voltage``, ``voltage{i}``), else
        ``N m`` (a joint torque)."""
        return tuple("V" if n.startswith("voltage") else "N m" for n in self.input_names)

    @property
    def torque_columns(self) -> tuple[str, ...]:
        """The CSV columns of the torques (:func:`torque_columns`)."""
        return torque_columns(self.n_inputs)

    @property
    def shortest_link(self) -> float:
        """The shortest link length (m): the scale of the loops' divergence envelope."""
        return float(min(self.link_lengths))

    def link_of_mode(self, i: int) -> int:
        """The link (0-based) whose modal displacement is state *i*."""
        for k, link in enumerate(self.link_mode_states):
            if i in link:
                return k
        raise ModelError(f"state {i} is not a modal displacement")


def layout_of(module) -> Layout:
    """The :class:`Layout` of a model module (generated, compiled or a preset).

    Raises
    ------
    ModelError
        When the declared layout does not fit the state (wrong counts, indices outside the state,
        repeated indices, a joint count other than ``N_INPUTS``) or the links have no lengths.
    """
    ns = int(module.N_STATES)
    nu = int(module.N_INPUTS)
    n_modes = int(module.N_MODES)
    joints = tuple(int(i) for i in module.JOINT_STATES)
    links = tuple(tuple(int(i) for i in link) for link in module.LINK_MODE_STATES)
    try:
        lengths = tuple(float(lp["length"]) for lp in module.PARAMS["links"])
        locks = tuple(float(lp["angle"]) if lp.get("locked") else None for lp in module.PARAMS["links"])
        radii = tuple(float(lp.get("hub_radius") or 0.0) for lp in module.PARAMS["links"])
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ModelError(f"model PARAMS must list the links with their lengths (PARAMS['links'][i]['length']): "
                         f"{exc}") from None
    rotors = tuple(int(i) for i in getattr(module, "ROTOR_STATES", ()))
    lay = Layout(nu, joints, links, lengths, tuple(module.STATE_NAMES), tuple(module.INPUT_NAMES),
                 tuple(module.OUTPUT_NAMES), locks if any(a is not None for a in locks) else (),
                 radii if any(radii) else (), rotors)
    used = [*lay.joint_states, *lay.joint_rate_states, *lay.mode_states, *(i + 1 for i in lay.mode_states),
            *rotors, *(i + 1 for i in rotors)]
    n_free = sum(a is None for a in locks)
    if (len(joints) != nu or nu < 0 or len(links) != len(lengths) or n_free != nu or len(lay.mode_states) != n_modes
            or sorted(used) != list(range(ns)) or len(lay.input_names) != nu or not all(v > 0 for v in lengths)):
        raise ModelError(f"model layout does not fit its {ns} states: N_INPUTS = {nu}, JOINT_STATES = {joints}, "
                         f"LINK_MODE_STATES = {links}, N_MODES = {n_modes}, link lengths {lengths}, "
                         f"INPUT_NAMES = {lay.input_names}")
    return lay


def closed_loop_matrix(a: np.ndarray, b: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``A - B K`` for *b* (NS, NU) and a gain *k* (NU, NS)."""
    return a - np.asarray(b, dtype=float) @ np.asarray(k, dtype=float)
