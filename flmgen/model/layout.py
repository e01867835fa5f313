"""Where the joints, the inputs and each link's modes sit in a model's state (issue 11).

A single-link model has one input (the hub torque) and the state
``[theta, theta_dot, delta_1, delta_1_dot, ...]``; a chain of ``N_LINKS``
links (CHAIN_SPEC) has ``N_INPUTS = N_LINKS`` joint torques and the state
``[theta_1, theta_1_dot, ..., theta_n, theta_n_dot, delta_1_1, delta_1_1_dot, ...]``.
The runtime reads the layout from the model module's ``N_INPUTS``,
``JOINT_STATES`` (index of each theta_i in x) and ``LINK_MODE_STATES`` (per
link, the indices of its delta_ik) through :func:`model_layout`, the one place
that also supplies the single-link defaults for modules generated before those
constants existed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flmgen.errors import ModelError


@dataclass(frozen=True)
class Layout:
    """Inputs, joints and modes of a model's state.

    Parameters
    ----------
    n_inputs : int
        Number of inputs NU (joint torques, N m), one per joint.
    joint_states : tuple of int, length NU
        Index of each joint angle theta_i in x (its rate is the next index).
    link_mode_states : tuple of tuple of int, one per link
        Indices in x of each link's modal displacements delta_ik (the rate of
        each is the next index).
    """

    n_inputs: int
    joint_states: tuple[int, ...]
    link_mode_states: tuple[tuple[int, ...], ...]

    @property
    def n_links(self) -> int:
        return len(self.link_mode_states)

    @property
    def mode_states(self) -> tuple[int, ...]:
        """Every modal displacement's index, link by link."""
        return tuple(i for link in self.link_mode_states for i in link)

    @property
    def joint_rate_states(self) -> tuple[int, ...]:
        return tuple(i + 1 for i in self.joint_states)

    @property
    def multi(self) -> bool:
        """Whether there is more than one input (the vector-input paths)."""
        return self.n_inputs > 1


def model_layout(model) -> Layout:
    """The :class:`Layout` of *model* (a :class:`flmgen.model.loader.Model` or a model module).

    Reads ``N_INPUTS``, ``JOINT_STATES`` and ``LINK_MODE_STATES``; a module
    without the last two (single-link modules generated before issue 11) gets
    ``JOINT_STATES = (0,)`` and ``LINK_MODE_STATES = ((2, 4, ..., 2 N),)``.

    Raises
    ------
    ModelError
        When the declared layout does not fit the state (wrong counts, indices
        outside the state, repeated indices, a joint count other than N_INPUTS).
    """
    module = getattr(model, "module", model)
    ns = int(module.N_STATES)
    nu = int(getattr(module, "N_INPUTS", 1))
    n_modes = int(module.N_MODES)
    # --- fallback for single-link modules without the chain constants (drop once all are regenerated)
    joints = tuple(int(i) for i in getattr(module, "JOINT_STATES", (0,)))
    links = getattr(module, "LINK_MODE_STATES", None)
    if links is None:
        links = (tuple(2 + 2 * i for i in range(n_modes)),)
    links = tuple(tuple(int(i) for i in link) for link in links)
    lay = Layout(nu, joints, links)
    used = list(lay.joint_states) + list(lay.joint_rate_states) + list(lay.mode_states) + \
        [i + 1 for i in lay.mode_states]
    if (len(joints) != nu or nu < 1 or len(lay.mode_states) != n_modes or sorted(used) != list(range(ns))):
        raise ModelError(f"model layout does not fit its {ns} states: N_INPUTS = {nu}, JOINT_STATES = {joints}, "
                         f"LINK_MODE_STATES = {links}, N_MODES = {n_modes}")
    return lay


def closed_loop_matrix(a: np.ndarray, b: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``A - B K`` for a gain *k* of shape (NS,) (one input, *b* (NS,) or (NS, 1)) or (NU, NS)."""
    k = np.asarray(k, dtype=float)
    if k.ndim == 1:
        return a - np.outer(b, k)
    return a - np.asarray(b, dtype=float).reshape(a.shape[0], -1) @ k
