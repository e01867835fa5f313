"""What each link of an arm carries at its tip: the outboard arm, seen through its free joints (50-digit).

The ``clamped-loaded`` and ``hub-exact`` shapes of a link are the exact modes of that link with
everything outboard of its tip attached there (:mod:`flmgen.derive.modes.bvp`): the outboard
links as rigid bodies in their rest configuration (free joints straight, locked joints at their
angle; each beam at its hub radius beyond its joint, its joint's hub inertia turning with it), the
joint masses and the payload (its centre of mass at its offset [a, b] in the last tip frame).

The joints carry no stiffness (the linearised arm at rest, torques off), so the outboard arm
meets the tip of link i < n through the free joint i + 1: it puts no moment on that tip, and its
inertia reaches the tip as one effective mass, the Schur complement

    m_eff = M_ww - M_wp M_pp^-1 M_pw

of the outboard arm's rigid mass matrix over (w, phi_{i+1}, ..., phi_n), w the tip's transverse
displacement and phi_j the small absolute rotations of the outboard links, the rotations left free
(for one outboard link of mass m, first moment S and inertia J about its joint, hub included,
and a joint mass m_h: m_eff = m_h + m - S^2 / J). Through a locked joint i + 1 the outboard link
turns with the tip, and the tip carries a rigid body with a first moment and an inertia too: the
same condensation over (w, psi, the free joints' phi), psi the tip's rotation. The last link n
carries the payload, rigidly attached and turning with its tip slope: m_p, S_p = m_p a and
J_p + m_p (a^2 + b^2) about the tip.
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
        Link i: the rigid outboard arm in its rest configuration, condensed onto the tip's transverse
        displacement and rotation through its free joints (:func:`_tip_load`).
    """
    with mpmath.workdps(DPS):
        return tuple(_tip_load(arm, i) for i in range(arm.n_links))


def _tip_load(arm: ArmSpec, i: int) -> TipLoad:
    """The rigid body at the tip of link *i* (0-based) equivalent to the outboard arm (mp; inside workdps).

    Coordinates z = (w, psi, phi_j for every free joint j > i + 1): the tip's transverse displacement and
    rotation and the small absolute rotations of the links after the free joints. The outboard arm is
    rigid in its rest configuration (free joints at 0, locked ones at their angle), drawn in the tip frame
    of link *i* (x along the tip tangent); every body b turns by omega_b (psi, or its free joint's phi,
    or its parent's through a locked joint) and a point x of it moves by d_b + omega_b k x (x - p_b),
    d_b the displacement of its joint point p_b as a point of the parent body (small motions, first
    order: the tip does not move along the link). M_zz = sum over the bodies of
    int (d + omega k x r) . (d + omega k x r) dm; the rotations of the free joints are condensed out
    (M_ab - M_ap M_pp^-1 M_pb, a, b in (w, psi)), leaving m_eff, S_eff and J_eff.
    """
    zero = mpmath.mpf(0)
    outboard = arm.links[i + 1:]
    free = [k for k, link in enumerate(outboard) if not link.locked]
    size = 2 + len(free)
    M = mpmath.zeros(size, size)

    def unit(k):
        e = [zero] * size
        e[k] = mpmath.mpf(1)
        return e

    def add_body(d, omega, mass, first, inertia):
        """A rigid body of *mass*, first moment *first* (2-vector, about its reference point) and
        *inertia* about it, whose reference point moves by d (two rows over z) and which turns by omega."""
        kx, ky = -first[1], first[0]          # k x first
        for a in range(size):
            for b in range(size):
                M[a, b] += (mass * (d[0][a] * d[0][b] + d[1][a] * d[1][b])
                            + kx * (d[0][a] * omega[b] + omega[a] * d[0][b])
                            + ky * (d[1][a] * omega[b] + omega[a] * d[1][b]) + inertia * omega[a] * omega[b])

    def moved(d, omega, r):
        """The displacement rows of the point r (relative to the reference point of d) of a body."""
        return [[d[0][a] - omega[a] * r[1] for a in range(size)], [d[1][a] + omega[a] * r[0] for a in range(size)]]

    d, omega = [[zero] * size, unit(0)], unit(1)     # the tip: across by w, turning by psi
    gamma = zero                                      # the direction of the current body in the tip frame
    for k, link in enumerate(outboard):
        if link.locked:
            gamma += mpmath.mpf(link.angle)
        else:
            omega = unit(2 + free.index(k))
        e = (mpmath.cos(gamma), mpmath.sin(gamma))
        if link.joint_mass is not None:
            add_body(d, omega, mpmath.mpf(link.joint_mass), (zero, zero), zero)
        L, r0 = mpmath.mpf(link.length), mpmath.mpf(link.hub_radius or 0)
        rho_a = mpmath.mpf(link.density) * mpmath.mpf(link.width) * mpmath.mpf(link.height)
        mass = rho_a * L
        along = rho_a * ((r0 + L) ** 2 - r0**2) / 2      # rho A int_r0^{r0+L} x dx
        second = rho_a * ((r0 + L) ** 3 - r0**3) / 3
        add_body(d, omega, mass, (along * e[0], along * e[1]), second + mpmath.mpf(link.hub_inertia))
        d = moved(d, omega, ((r0 + L) * e[0], (r0 + L) * e[1]))   # the next joint, or the last tip
    m_p, j_p = mpmath.mpf(arm.payload_mass or 0), mpmath.mpf(arm.payload_inertia or 0)
    if m_p or j_p:   # at the last tip, turning with the last link (rigid here; for link n its tip slope)
        a, b = (mpmath.mpf(v) for v in (arm.payload_offset or (0, 0)))
        c = (a * mpmath.cos(gamma) - b * mpmath.sin(gamma), a * mpmath.sin(gamma) + b * mpmath.cos(gamma))
        add_body(d, omega, m_p, (m_p * c[0], m_p * c[1]), j_p + m_p * (a * a + b * b))
    if size == 2:
        return TipLoad(M[0, 0], M[0, 1], M[1, 1])
    keep, rest = [0, 1], list(range(2, size))
    Mpp = mpmath.matrix([[M[a, b] for b in rest] for a in rest])
    Mkp = mpmath.matrix([[M[a, b] for b in rest] for a in keep])
    eff = Mkp * mpmath.inverse(Mpp) * Mkp.T
    return TipLoad(M[0, 0] - eff[0, 0], M[0, 1] - eff[0, 1], M[1, 1] - eff[1, 1])
