"""What the derivation supports for an arm, decided in one place.

Every arm of 1 to 6 links may have a payload, joint masses, modal or Kelvin-Voigt damping per
link, rigid links, any mode family per link, gravity and foreshortening, and may be parametric
(run-time physical parameters, the geometry and the joints' drive among them: hub radii, the payload
offset, a locked joint's angle, elastic joints, friction and motors), a hub radius per link, a payload
offset, locked joints and, per joint, friction, a DC motor and an elastic joint. Hub radii, the payload
offset and locked joints work with every mode family (the hub-exact and clamped-loaded shapes carry them:
:mod:`flmgen.derive.modes.bvp`, :mod:`flmgen.derive.modes.loads`). Any joint may be locked: joint 1 clamps
the arm at its base, and an arm with every joint locked has no input (its folder holds the NumPy module
only; control, the C backend and the FMU refuse it at run time, naming the lock: ``Model.require_inputs``).
Gravity combines with every other feature (elastic joints, payload offsets, locked joints, hub radii).

Refused: a parametric model needs clamped-free shapes on every link (their wave numbers would depend on
the parameters); a locked joint has no drive (no elastic joint, friction or motor: it does not turn).
"""

from __future__ import annotations

from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.schema import key_name
from flmgen.errors import ParameterError

#: the keys of a joint's drive (its elastic joint, friction and motor)
_DRIVE_FIELDS = ("joint_stiffness", "joint_damping", "rotor_inertia", "viscous_friction", "coulomb_friction",
                 "coulomb_smoothing", "torque_constant", "back_emf", "resistance", "gear_ratio")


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
        on the parameters, no closed form exists), naming the family and what to do instead; a locked
        joint with an elastic joint, friction or a motor.
    """

    def refuse(message: str) -> None:
        raise ParameterError(f"{source}: {message}" if source else message)

    shapes = arm.link_shapes(family)
    for i, link in enumerate(arm.links, 1):
        driven = [f for f in _DRIVE_FIELDS if link.locked and getattr(link, f) is not None]
        if driven:
            keys = ", ".join(f"'{key_name(f, 'link', i)}'" for f in driven)
            what = "an elastic joint" if link.joint_stiffness is not None else "a joint drive"
            refuse(f"{keys} on the locked joint {i} ('{key_name('locked', 'link', i)}') is not supported: {what} "
                   "needs the joint to turn, a locked joint has no coordinate and no input (remove the lock or "
                   "those keys)")
    if parametric and any(fam != "clamped-free" for fam in shapes):
        other = next(fam for fam in shapes if fam != "clamped-free")
        message = (
            f"--parametric needs clamped-free shapes, got {other!r}: {other} shapes are the roots of a "
            "hub-beam or clamped-beam frequency equation with the tip load, which depend on eta = I_H/(rho A L^3) "
            "and the payload ratios, so the shapes and their modal integrals do not scale in closed form with "
            f"the parameters (derive one {other} model per parameter set instead)")
        refuse(message)
