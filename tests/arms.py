"""Arms for the tests: the paper's Table 1 link as file text in the ``[beam]``/``[hub]`` form and in the
``[[link]]`` form (the same arm, to which a test appends its own sections), and one-link arms from flat
keyword values (the [beam] form's keys in one dict)."""

from __future__ import annotations

import dataclasses

from flmgen.derive.spec.arm import ArmSpec
from flmgen.derive.spec.parse import load_arm

#: Table 1 as a single-link file
TABLE1_BEAM = """[beam]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
[hub]
inertia = 5.8598e-4
"""
#: Table 1 as one [[link]] table (append another for a two-link arm)
TABLE1_LINK = """[[link]]
length = 0.9
width = 0.0032
height = 0.019
youngs_modulus = 71e9
density = 2710.0
second_moment = 5.253e-11
hub_inertia = 5.8598e-4
"""

#: flat key -> LinkSpec field (the rest are ArmSpec fields of the same name)
LINK_KEYS = {"length": "length", "width": "width", "height": "height", "youngs_modulus": "youngs_modulus",
             "density": "density", "second_moment": "second_moment", "hub_inertia": "hub_inertia",
             "damping_ratios": "modal_ratios", "modal_ratios": "modal_ratios", "kelvin_voigt": "kelvin_voigt",
             "modes": "modes"}


def one_link(base: ArmSpec | None = None, **flat) -> ArmSpec:
    """*base* (default: the paper's Table 1, modes unset) with the flat values *flat* replaced
    (``length``, ..., ``damping_ratios``/``modal_ratios``, ``kelvin_voigt``, ``payload_mass``,
    ``payload_inertia``, ``gravity``, ``foreshortening``)."""
    base = base or load_arm()
    link = dataclasses.replace(base.links[0], **{LINK_KEYS[k]: v for k, v in flat.items() if k in LINK_KEYS})
    return dataclasses.replace(base, links=(link,), **{k: v for k, v in flat.items() if k not in LINK_KEYS})
