"""What each link of an arm carries at its tip: the outboard arm, seen through its free joints (50-digit).

The ``clamped-loaded`` and ``hub-exact`` shapes of a link are the exact modes of that link with
everything outboard of its tip attached there (:mod:`flmgen.derive.modes.bvp`): the outboard
links as rigid bodies in the straight configuration (mass, first moment and rotary inertia of
each about its joint, its joint's hub inertia turning with it), the joint masses and the payload.

The joints carry no stiffness (the linearised arm at rest, torques off), so the outboard arm
meets the tip of link i < n through the free joint i + 1: it puts no moment on that tip, and its
inertia reaches the tip as one effective mass, the Schur complement

    m_eff = M_ww - M_wp M_pp^-1 M_pw

of the outboard arm's rigid mass matrix over (w, phi_{i+1}, ..., phi_n), w the tip's transverse
displacement and phi_j the small absolute rotations of the outboard links, the rotations left free
(for one outboard link of mass m, first moment S and inertia J about its joint, hub included,
and a joint mass m_h: m_eff = m_h + m - S^2 / J). The last link n carries the payload, rigidly
attached and turning with its tip slope: m_p and J_p.
"""

from __future__ import annotations

from dataclasses import dataclass

import mpmath

from flmgen.derive.modes.form import DPS
from flmgen.derive.spec.arm import ArmSpec

__all__ = ["TipLoad", "outboard_loads"]


@dataclass(frozen=True)
class TipLoad:
    """A rigid body at a link's tip, turning with the tip slope (mp numbers or floats, SI).

    Attributes
    ----------
    mass : mp number or float
        m_p (kg).
    first_moment : mp number or float
        S_p = int x dm (kg m), x the distance beyond the tip along the link's axis.
    inertia : mp number or float
        J_p = int x^2 dm plus the bodies' own rotary inertia, about the tip (kg m^2).
    """

    mass: object = 0
    first_moment: object = 0
    inertia: object = 0

    @property
    def empty(self) -> bool:
        """Whether the tip carries nothing."""
        return not (self.mass or self.first_moment or self.inertia)

    def as_dict(self) -> dict:
        """``{"mass": kg, "first_moment": kg m, "inertia": kg m^2}`` as floats."""
        return {"mass": float(self.mass), "first_moment": float(self.first_moment), "inertia": float(self.inertia)}


def outboard_loads(arm: ArmSpec) -> tuple[TipLoad, ...]:
    """The tip load of every link of *arm* (module docstring), 50-digit mp numbers.

    Returns
    -------
    tuple of TipLoad, (n_links,)
        Links 1..n-1: the effective mass of the outboard arm through its free joints (no first
        moment, no inertia); link n: the payload (m_p, J_p).
    """
    with mpmath.workdps(DPS):
        out = [TipLoad(_effective_mass(arm, i), 0, 0) for i in range(arm.n_links - 1)]
        out.append(TipLoad(mpmath.mpf(arm.payload_mass or 0), 0, mpmath.mpf(arm.payload_inertia or 0)))
    return tuple(out)


def _effective_mass(arm: ArmSpec, i: int):
    """m_eff of the rigid straight arm outboard of link *i* (0-based) on its tip (mp; inside workdps).

    Coordinates z = (w, phi_{i+2}, ..., phi_n): the tip's transverse displacement and the small
    absolute rotations of the outboard links (1-based); a point of link j at x beyond its joint
    moves by w + sum_{i+1 < k < j} L_k phi_k + x phi_j.
    """
    outboard = arm.links[i + 1:]
    size = 1 + len(outboard)
    M = mpmath.zeros(size, size)

    def add_point(mass, e):
        for a in range(size):
            for b in range(size):
                M[a, b] += mass * e[a] * e[b]

    e = [mpmath.mpf(1)] + [mpmath.mpf(0)] * len(outboard)   # influence of joint j's position
    for k, link in enumerate(outboard, 1):
        if link.joint_mass is not None:
            add_point(mpmath.mpf(link.joint_mass), e)
        L = mpmath.mpf(link.length)
        rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
        add_point(rho_a * L, e)                       # rho A int (e.z + x phi_k)^2 dx
        for a in range(size):
            M[a, k] += rho_a * L**2 / 2 * e[a]
            M[k, a] += rho_a * L**2 / 2 * e[a]
        M[k, k] += rho_a * L**3 / 3 + mpmath.mpf(link.hub_inertia)
        e = list(e)
        e[k] = L
    if arm.payload_mass is not None:
        add_point(mpmath.mpf(arm.payload_mass), e)
    if arm.payload_inertia is not None:
        M[size - 1, size - 1] += mpmath.mpf(arm.payload_inertia)
    if size == 1:
        return M[0, 0]
    rest = list(range(1, size))
    Mpp = mpmath.matrix([[M[a, b] for b in rest] for a in rest])
    Mwp = mpmath.matrix([[M[0, b] for b in rest]])
    return M[0, 0] - (Mwp * mpmath.inverse(Mpp) * Mwp.T)[0, 0]
