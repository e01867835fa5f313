"""What the derivation supports for an arm, decided in one place.

Every arm may have a payload, joint masses, modal or Kelvin-Voigt damping per link, rigid
links and any mode family per link, and may be parametric (run-time physical parameters).
Gravity and foreshortening are derived for a single link only: :func:`supported` refuses them
for an arm of more links, naming the feature and what to do instead. A parametric model needs
clamped-free shapes on every link.
"""

from __future__ import annotations

from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import ParameterError

#: features that need a single link: (name, how a user asks for it, what to do instead)
SINGLE_LINK_ONLY: tuple[tuple[str, str, str], ...] = (
    ("gravity", "[gravity] g", "remove [gravity] (a horizontal plane), or describe one link"),
    ("foreshortening", "[options] foreshortening = true", "remove it, or describe one link"),
)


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
        on the parameters, no closed form exists); for an arm of more than one link gravity or
        foreshortening: naming the first such feature, how it was asked for and
        what to do.
    """
    shapes = arm.link_shapes(family)
    if parametric and any(fam != "clamped-free" for fam in shapes):
        other = next(fam for fam in shapes if fam != "clamped-free")
        raise ParameterError(
            f"--parametric needs clamped-free shapes, got {other!r}: {other} shapes are the roots of a "
            "hub-beam or clamped-beam frequency equation with the tip load, which depend on eta = I_H/(rho A L^3) "
            "and the payload ratios, so the shapes and their modal integrals do not scale in closed form with "
            f"the parameters (derive one {other} model per parameter set instead)")
    if arm.n_links == 1:
        return
    wanted = {"gravity": arm.gravity is not None, "foreshortening": arm.foreshortening}
    for feature, asked, instead in SINGLE_LINK_ONLY:
        if wanted[feature]:
            message = (f"{feature} ({asked}) needs a single link: it is not supported for chains yet "
                       f"(this arm has {arm.n_links} links); {instead}")
            raise ParameterError(f"{source}: {message}" if source else message)
