"""What the derivation supports for an arm, decided in one place.

Every arm of 1 to 6 links may have a payload, joint masses, modal or Kelvin-Voigt damping per
link, rigid links, any mode family per link, gravity and foreshortening, and may be parametric
(run-time physical parameters), and each joint friction and a DC motor. The combinations refused: a
parametric model needs clamped-free shapes on every link, and takes no joint friction or motor (their
constants are not run-time parameters), and an elastic joint takes no gravity.
"""

from __future__ import annotations

from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import ParameterError


def supported(arm: ArmSpec, family: str = "clamped-free", parametric: bool = False, source: str | None = None) -> None:
    """Refuse what the derivation cannot do for *arm*.

    Parameters
    ----------
    arm : ArmSpec
    family : {"clamped-free", "hub-exact", "clamped-loaded"}
        The derivation's assumed-mode family (each link's own: :meth:`ArmSpec.link_shapes`).
    parametric : bool
        Whether a parametric model (run-time physical parameters) is asked for.
    source : str, optional
        Where the arm was read from (a file name): the message starts with ``SOURCE: ``.

    Raises
    ------
    ParameterError
        A parametric model with a link whose shapes are not clamped-free (their wave numbers depend
        on the parameters, no closed form exists), naming the family and what to do instead; a
        parametric model with a joint's drive (elastic joint, friction, motor); an elastic joint with gravity.
    """
    drive = [f for f in ("joint_stiffness", "viscous_friction", "coulomb_friction", "torque_constant")
             if any(getattr(link, f) is not None for link in arm.links)]
    if parametric and drive:
        message = (f"--parametric does not take the joints' drive ({drive[0]} is given): friction and motor "
                   "constants are not run-time parameters; derive a fixed model, or remove the [joint] and [motor] keys")
        raise ParameterError(f"{source}: {message}" if source else message)
    if arm.gravity is not None and any(link.joint_stiffness is not None for link in arm.links):
        message = ("an elastic joint (joint_stiffness) in a vertical plane ([gravity]) is not derived: its static "
                   "equilibrium would need the rotor angles theta_m = theta + tau/k; remove [gravity] or the stiffness")
        raise ParameterError(f"{source}: {message}" if source else message)
    shapes = arm.link_shapes(family)
    if parametric and any(fam != "clamped-free" for fam in shapes):
        other = next(fam for fam in shapes if fam != "clamped-free")
        message = (
            f"--parametric needs clamped-free shapes, got {other!r}: {other} shapes are the roots of a "
            "hub-beam or clamped-beam frequency equation with the tip load, which depend on eta = I_H/(rho A L^3) "
            "and the payload ratios, so the shapes and their modal integrals do not scale in closed form with "
            f"the parameters (derive one {other} model per parameter set instead)")
        raise ParameterError(f"{source}: {message}" if source else message)
