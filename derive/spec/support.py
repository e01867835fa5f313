"""What the derivation supports for an arm, decided in one place.

Every arm may have a payload, joint masses, modal or Kelvin-Voigt damping per link and rigid
links. Gravity, foreshortening, hub-exact shapes and parametric models are derived for a single
link only: :func:`supported` refuses them for an arm of more links, naming the feature and what
to do instead.
"""

from __future__ import annotations

from flmgen.derive.spec.arm import ArmSpec
from flmgen.errors import ParameterError

#: features that need a single link: (name, how a user asks for it, what to do instead)
SINGLE_LINK_ONLY: tuple[tuple[str, str, str], ...] = (
    ("gravity", "[gravity] g", "remove [gravity] (a horizontal plane), or describe one link"),
    ("foreshortening", "[options] foreshortening = true", "remove it, or describe one link"),
    ("hub-exact shapes", "--shapes hub-exact", "use clamped-free shapes (the default), which every link has"),
    ("a parametric model", "--parametric", "derive one model per parameter set instead"),
)


def supported(arm: ArmSpec, family: str = "clamped-free", parametric: bool = False) -> None:
    """Refuse what the derivation cannot do for *arm* yet.

    Parameters
    ----------
    arm : ArmSpec
    family : {"clamped-free", "hub-exact"}
        The assumed-mode family.
    parametric : bool
        Whether a parametric model (run-time physical parameters) is asked for.

    Raises
    ------
    ParameterError
        For an arm of more than one link with gravity, foreshortening, hub-exact shapes or
        ``parametric``: naming the first such feature, how it was asked for and what to do.
    """
    if arm.n_links == 1:
        return
    wanted = {"gravity": arm.gravity is not None, "foreshortening": arm.foreshortening,
              "hub-exact shapes": family == "hub-exact", "a parametric model": bool(parametric)}
    for feature, asked, instead in SINGLE_LINK_ONLY:
        if wanted[feature]:
            raise ParameterError(f"{feature} ({asked}) needs a single link: it is not supported for chains yet "
                                 f"(this arm has {arm.n_links} links); {instead}")
