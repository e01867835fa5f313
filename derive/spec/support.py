"""What the derivation supports for an arm, decided in one place.

Every arm may have a payload, joint masses, modal or Kelvin-Voigt damping per link, rigid
links, gravity and foreshortening. Hub-exact shapes and parametric models are derived for a single
link only: :func:`supported` refuses them for an arm of more links, naming the feature and what
to do instead. A parametric model needs clamped-free shapes (for any number of links).
"""

from __future__ import annotations

from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import ParameterError

#: features that need a single link: (name, how a user asks for it, what to do instead)
SINGLE_LINK_ONLY: tuple[tuple[str, str, str], ...] = (
    ("hub-exact shapes", "--shapes hub-exact", "use clamped-free shapes (the default), which every link has"),
    ("a parametric model", "--parametric", "derive one model per parameter set instead"),
)


def supported(arm: ArmSpec, family: str = "clamped-free", parametric: bool = False, source: str | None = None) -> None:
    """Refuse what the derivation cannot do for *arm*.

    Parameters
    ----------
    arm : ArmSpec
    family : {"clamped-free", "hub-exact"}
        The assumed-mode family.
    parametric : bool
        Whether a parametric model (run-time physical parameters) is asked for.
    source : str, optional
        Where the arm was read from (a file name): the message starts with ``SOURCE: ``.

    Raises
    ------
    ParameterError
        A parametric model with hub-exact shapes (their wave numbers depend on the parameters, no
        closed form exists); for an arm of more than one link hub-exact shapes or ``parametric``:
        naming the first such feature, how it was asked for and what to do.
    """
    if parametric and family != "clamped-free":
        raise ParameterError(
            f"--parametric needs clamped-free shapes, got {family!r}: hub-exact shapes are the roots of the "
            "hub-beam(-payload) frequency equation, which depend on eta = I_H/(rho A L^3) and the payload ratios, "
            "so the shapes and their modal integrals do not scale in closed form with the parameters "
            "(derive one hub-exact model per parameter set instead)")
    if arm.n_links == 1:
        return
    wanted = {"hub-exact shapes": family == "hub-exact", "a parametric model": bool(parametric)}
    for feature, asked, instead in SINGLE_LINK_ONLY:
        if wanted[feature]:
            message = (f"{feature} ({asked}) needs a single link: it is not supported for chains yet "
                       f"(this arm has {arm.n_links} links); {instead}")
            raise ParameterError(f"{source}: {message}" if source else message)
